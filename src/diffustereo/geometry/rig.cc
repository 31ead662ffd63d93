#include "diffustereo/geometry/rig.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

#include "diffustereo/util/error.h"

namespace diffustereo {

int Rig::Find(const std::string& name) const {
  for (size_t i = 0; i < cameras.size(); ++i)
    if (cameras[i].name == name) return static_cast<int>(i);
  return -1;
}

void Rig::Check() const {
  if (cameras.empty()) Fail("rig has no cameras");
  std::set<std::string> names;
  for (const Camera& camera : cameras) {
    if (camera.name.empty()) Fail("rig: a camera has an empty name");
    if (!names.insert(camera.name).second)
      Fail("rig: camera name '{}' appears twice", camera.name);
    camera.Check();
  }
}

RingLayout ComputeRingLayout(const Rig& rig) {
  DS_CHECK(!rig.cameras.empty());
  const int n = static_cast<int>(rig.cameras.size());
  RingLayout layout;

  // Subject: minimise sum of squared distances to the optical axes,
  // sum (I - d d^T) (x - c) = 0.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_up = Eigen::Vector3d::Zero();
  for (const Camera& camera : rig.cameras) {
    const Eigen::Vector3d d = camera.ViewDirection();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * camera.Center();
    centroid += camera.Center() / n;
    mean_up += camera.UpDirection();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd_a(A);
  const bool axes_meet =
      n >= 2 && svd_a.singularValues()(2) > 1e-6 * svd_a.singularValues()(0);
  layout.subject_center =
      axes_meet ? Eigen::Vector3d(A.ldlt().solve(b)) : centroid;

  // Up: normal of the best-fit plane of the centres when they span one,
  // else the mean image-up.
  mean_up =
      mean_up.norm() > 1e-9 ? mean_up.normalized() : Eigen::Vector3d::UnitY();
  layout.up = mean_up;
  if (n >= 3) {
    Eigen::MatrixXd centred(n, 3);
    for (int i = 0; i < n; ++i)
      centred.row(i) = (rig.cameras[i].Center() - centroid).transpose();
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeThinV);
    const Eigen::Vector3d s = svd.singularValues();
    if (s(1) > 1e-3 * s(0)) {
      Eigen::Vector3d normal = svd.matrixV().col(2);
      if (normal.dot(mean_up) < 0) normal = -normal;
      // A ring seen from a tilted plane: trust the plane only if it roughly
      // agrees with the cameras' up.
      if (normal.dot(mean_up) > 0.5) layout.up = normal;
    }
  }

  // Azimuth around `up`, measured from camera 0.
  const Eigen::Vector3d& up = layout.up;
  auto flat = [&](const Camera& camera) {
    Eigen::Vector3d v = camera.Center() - layout.subject_center;
    return Eigen::Vector3d(v - up * up.dot(v));
  };
  Eigen::Vector3d e0 = flat(rig.cameras[0]);
  if (e0.norm() < 1e-12) e0 = up.unitOrthogonal();
  e0.normalize();
  const Eigen::Vector3d e1 = up.cross(e0);
  layout.azimuth_deg.resize(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d v = flat(rig.cameras[i]);
    double az = std::atan2(v.dot(e1), v.dot(e0)) * 180.0 / M_PI;
    if (az < 0) az += 360.0;
    if (i == 0 || az >= 360.0) az = 0.0;
    layout.azimuth_deg[i] = az;
  }
  layout.order.resize(n);
  std::iota(layout.order.begin(), layout.order.end(), 0);
  std::stable_sort(layout.order.begin(), layout.order.end(), [&](int a, int b) {
    return layout.azimuth_deg[a] < layout.azimuth_deg[b];
  });
  return layout;
}

double AngleBetweenDeg(const Camera& a, const Camera& b,
                       const Eigen::Vector3d& subject) {
  const Eigen::Vector3d va = (a.Center() - subject).normalized();
  const Eigen::Vector3d vb = (b.Center() - subject).normalized();
  return std::atan2(va.cross(vb).norm(), va.dot(vb)) * 180.0 / M_PI;
}

double BaselineM(const Camera& a, const Camera& b) {
  return (a.Center() - b.Center()).norm();
}

std::vector<CameraPair> NeighbourPairs(const Rig& rig,
                                       const RingLayout& layout) {
  const int n = static_cast<int>(layout.order.size());
  std::vector<CameraPair> pairs;
  if (n < 2) return pairs;
  for (int k = 0; k < n; ++k) {
    const int m = layout.order[k];
    const int left = layout.order[(k + n - 1) % n];
    const int right = layout.order[(k + 1) % n];
    for (int neighbour : {left, right}) {
      if (neighbour == m) continue;
      CameraPair pair;
      pair.m = m;
      pair.n = neighbour;
      pair.angle_deg = AngleBetweenDeg(rig.cameras[m], rig.cameras[neighbour],
                                       layout.subject_center);
      pair.baseline_m = BaselineM(rig.cameras[m], rig.cameras[neighbour]);
      pairs.push_back(pair);
      if (left == right) break;  // two cameras: one neighbour
    }
  }
  return pairs;
}

StereoPartners ChooseStereoPartners(const Rig& rig, const RingLayout& layout,
                                    double min_deg, double max_deg) {
  DS_CHECK(min_deg >= 0 && max_deg >= min_deg);
  const int n = static_cast<int>(layout.order.size());
  StereoPartners out;
  auto make = [&](int m, int k) {
    CameraPair p;
    p.m = m;
    p.n = k;
    p.angle_deg =
        AngleBetweenDeg(rig.cameras[m], rig.cameras[k], layout.subject_center);
    p.baseline_m = BaselineM(rig.cameras[m], rig.cameras[k]);
    return p;
  };
  for (int i = 0; i < n; ++i) {
    const int m = layout.order[i];
    std::vector<int> chosen;
    // Walk around the ring in each direction; take the first in range.
    for (int step : {-1, +1}) {
      for (int d = 1; d < n; ++d) {
        const int k = layout.order[((i + step * d) % n + n) % n];
        if (k == m) break;
        // 1 degree of slack: the subject centre (and so the angle) is an
        // estimate.
        const double angle = make(m, k).angle_deg;
        if (angle > max_deg + 1) break;  // further round is further away
        if (angle >= min_deg - 1) {
          if (std::find(chosen.begin(), chosen.end(), k) == chosen.end())
            chosen.push_back(k);
          break;
        }
      }
    }
    for (int k : chosen) out.used.push_back(make(m, k));
    if (chosen.empty()) out.without_partner.push_back(m);
  }
  for (const CameraPair& p : NeighbourPairs(rig, layout)) {
    bool used = false;
    for (const CameraPair& u : out.used) used |= u.m == p.m && u.n == p.n;
    if (!used) out.rejected.push_back(p);
  }
  return out;
}

int ThirdView(const Rig& rig, const RingLayout& layout, int m, int n,
              const std::vector<int>& candidates, double min_deg) {
  const int count = static_cast<int>(rig.cameras.size());
  DS_CHECK(m >= 0 && m < count && n >= 0 && n < count);
  DS_CHECK(static_cast<int>(layout.azimuth_deg.size()) == count);
  // Signed azimuth from m, in (-180, 180].
  auto side = [&](int k) {
    double d = std::fmod(layout.azimuth_deg[k] - layout.azimuth_deg[m], 360.0);
    if (d > 180) d -= 360;
    if (d <= -180) d += 360;
    return d;
  };
  const double side_n = side(n);
  int best = -1;
  double best_angle = 0;
  for (int k = 0; k < count; ++k) {
    if (k == m || k == n) continue;
    if (!candidates.empty() &&
        std::find(candidates.begin(), candidates.end(), k) == candidates.end())
      continue;
    if (side(k) * side_n >= 0) continue;  // n's side (or straight behind)
    const double angle =
        AngleBetweenDeg(rig.cameras[m], rig.cameras[k], layout.subject_center);
    if (angle < min_deg) continue;
    if (best < 0 || angle < best_angle) {
      best = k;
      best_angle = angle;
    }
  }
  return best;
}

}  // namespace diffustereo
