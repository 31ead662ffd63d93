#include "diffustereo/coarse/rig_refinement.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/coarse/patch_alignment.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

std::vector<CameraChange> CameraChanges(const Rig& given, const Rig& refined) {
  DS_CHECK(given.cameras.size() == refined.cameras.size());
  std::vector<CameraChange> out;
  for (size_t i = 0; i < given.cameras.size(); ++i) {
    const Camera &a = given.cameras[i], &b = refined.cameras[i];
    out.push_back(
        {Eigen::AngleAxisd(b.R * a.R.transpose()).angle() * 180 / M_PI,
         (b.Center() - a.Center()).norm(), b.K(0, 0) / a.K(0, 0) - 1});
  }
  return out;
}

void SetLargestChanges(const Rig& given, const Rig& refined,
                       RigRefinementReport* report) {
  report->max_rotation_deg = report->max_center_m = 0;
  report->max_focal_change = 0;
  for (const CameraChange& c : CameraChanges(given, refined)) {
    report->max_rotation_deg =
        std::max(report->max_rotation_deg, c.rotation_deg);
    report->max_center_m = std::max(report->max_center_m, c.center_m);
    report->max_focal_change =
        std::max(report->max_focal_change, std::abs(c.focal));
  }
}

void RigRefinementOptions::Check() const {
  if (max_features < 100) Fail("rig refinement: max_features must be >= 100");
  if (!(ratio > 0 && ratio <= 1))
    Fail("rig refinement: ratio must be in (0, 1]");
  if (!(max_epipolar_px > 0) || !(huber_px > 0))
    Fail("rig refinement: pixel thresholds must be positive");
  if (neighbours < 1) Fail("rig refinement: neighbours must be >= 1");
  if (!(prior_rotation_deg > 0) || !(prior_center_m > 0) ||
      !(prior_focal > 0) || !(prior_principal_px > 0))
    Fail("rig refinement: prior scales must be positive");
  if (dense_step_px < 1 || dense_check_sparser < 1 || dense_neighbours < 1 ||
      patch_px < 5 || patch_px % 2 == 0 ||
      !(min_correlation > 0 && min_correlation < 1) || !(max_shift_px > 0) ||
      !(visibility_m > 0))
    Fail("rig refinement: bad dense correspondence settings");
  if (!(relief_smoothing_px > 0 && relief_smoothing_px <= 10))
    Fail("rig refinement: relief smoothing must be within (0, 10] px, got {}",
         relief_smoothing_px);
}

namespace {

struct Features {
  std::vector<Eigen::Vector2d> points;
  cv::Mat descriptors;  // #points x 128, CV_32F
};

Features Detect(const cv::Mat& image, const cv::Mat& mask, int max_features) {
  cv::Mat gray, inner;
  cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  // Away from the silhouette: keypoints on the outline mix in background.
  cv::erode(mask, inner, cv::Mat(), cv::Point(-1, -1), 4);
  std::vector<cv::KeyPoint> keypoints;
  Features f;
  // A low contrast threshold: fabric and skin texture is faint.
  cv::SIFT::create(max_features, 3, 0.01)
      ->detectAndCompute(gray, inner, keypoints, f.descriptors);
  for (const cv::KeyPoint& k : keypoints) f.points.push_back({k.pt.x, k.pt.y});
  return f;
}

struct Match {
  Eigen::Vector2d pa, pb;
};

// Descriptor matches of a -> b among the keypoints near a's epipolar line
// in b (the calibration is nearly right), Lowe's ratio test, one a per b.
std::vector<Match> GuidedMatches(const Features& fa, const Features& fb,
                                 const Eigen::Matrix3d& F,
                                 const RigRefinementOptions& o) {
  const int nb = static_cast<int>(fb.points.size());
  std::vector<int> best_a(nb, -1);
  std::vector<float> best_a_dist(nb, 1e30f);
  std::vector<int> chosen(fa.points.size(), -1);
  for (size_t i = 0; i < fa.points.size(); ++i) {
    Eigen::Vector3d l = F * fa.points[i].homogeneous();
    const double norm = l.head<2>().norm();
    if (!(norm > 0)) continue;
    l /= norm;
    float d1 = 1e30f, d2 = 1e30f;
    int j1 = -1;
    const float* da = fa.descriptors.ptr<float>(static_cast<int>(i));
    for (int j = 0; j < nb; ++j) {
      if (std::abs(l.dot(fb.points[j].homogeneous())) > o.max_epipolar_px)
        continue;
      const float* db = fb.descriptors.ptr<float>(j);
      float d = 0;
      for (int k = 0; k < 128; ++k) d += (da[k] - db[k]) * (da[k] - db[k]);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        j1 = j;
      } else if (d < d2) {
        d2 = d;
      }
    }
    if (j1 < 0 || d1 > o.ratio * o.ratio * d2) continue;
    chosen[i] = j1;
    if (d1 < best_a_dist[j1]) {
      best_a_dist[j1] = d1;
      best_a[j1] = static_cast<int>(i);
    }
  }
  std::vector<Match> out;
  for (size_t i = 0; i < chosen.size(); ++i)
    if (chosen[i] >= 0 && best_a[chosen[i]] == static_cast<int>(i))
      out.push_back({fa.points[i], fb.points[chosen[i]]});
  return out;
}

// Camera i's pose as (omega, dc): x_cam = exp(omega) R0 (X - C0 - dc); its
// intrinsics as (df, dcx, dcy): focal lengths K0 * (1 + df), principal point
// K0's + (dcx, dcy).
struct ReprojectionError {
  Eigen::Vector2d pixel;
  Eigen::Matrix3d K, R0;
  Eigen::Vector3d C0;
  template <typename T>
  bool operator()(const T* pose, const T* intrinsics, const T* X,
                  T* residual) const {
    T d[3], y[3], z[3];
    for (int k = 0; k < 3; ++k) d[k] = X[k] - T(C0[k]) - pose[3 + k];
    for (int r = 0; r < 3; ++r)
      y[r] = T(R0(r, 0)) * d[0] + T(R0(r, 1)) * d[1] + T(R0(r, 2)) * d[2];
    ceres::AngleAxisRotatePoint(pose, y, z);
    const T f = T(1) + intrinsics[0];
    residual[0] = f * (T(K(0, 0)) * z[0] / z[2] + T(K(0, 1)) * z[1] / z[2]) +
                  T(K(0, 2)) + intrinsics[1] - T(pixel.x());
    residual[1] = f * T(K(1, 1)) * z[1] / z[2] + T(K(1, 2)) + intrinsics[2] -
                  T(pixel.y());
    return true;
  }
};

// Both priors hold a camera near a reference (its calibration, or the
// camera the adjustment starts from): `pose` and `intrinsics` are
// increments on the starting camera, which is already `offset` from the
// reference (small angles and shifts add).
struct PosePrior {
  double rotation_rad, center_m;
  std::array<double, 6> offset{};
  template <typename T>
  bool operator()(const T* pose, T* residual) const {
    for (int k = 0; k < 3; ++k)
      residual[k] = (pose[k] + T(offset[k])) / T(rotation_rad);
    for (int k = 0; k < 3; ++k)
      residual[3 + k] = (pose[3 + k] + T(offset[3 + k])) / T(center_m);
    return true;
  }
};

struct IntrinsicsPrior {
  double focal, principal_px;
  std::array<double, 3> offset{};
  template <typename T>
  bool operator()(const T* intrinsics, T* residual) const {
    residual[0] = (intrinsics[0] + T(offset[0])) / T(focal);
    residual[1] = (intrinsics[1] + T(offset[1])) / T(principal_px);
    residual[2] = (intrinsics[2] + T(offset[2])) / T(principal_px);
    return true;
  }
};

// How far `current` is from `calibration` in the increments' terms.
void PriorOffsets(const Camera& current, const Camera& calibration,
                  std::array<double, 6>* pose, std::array<double, 3>* k) {
  const Eigen::AngleAxisd turn(current.R * calibration.R.transpose());
  const Eigen::Vector3d omega = turn.angle() * turn.axis();
  const Eigen::Vector3d dc = current.Center() - calibration.Center();
  *pose = {omega.x(), omega.y(), omega.z(), dc.x(), dc.y(), dc.z()};
  *k = {current.K(0, 0) / calibration.K(0, 0) - 1,
        current.K(0, 2) - calibration.K(0, 2),
        current.K(1, 2) - calibration.K(1, 2)};
}

struct Observation {
  int camera, point;
  Eigen::Vector2d pixel;
};

double ReprojectionRms(const Rig& rig, const std::vector<Eigen::Vector3d>& X,
                       const std::vector<Observation>& obs) {
  double sum = 0;
  for (const Observation& o : obs)
    sum += (rig.cameras[o.camera].Project(X[o.point]) - o.pixel).squaredNorm();
  return obs.empty() ? 0 : std::sqrt(sum / obs.size());
}

// Per-camera observation counts, RMS and the suspects among them (see
// RigRefinementReport).
void AssessCameras(const Rig& rig, const std::vector<Eigen::Vector3d>& X,
                   const std::vector<Observation>& obs,
                   RigRefinementReport* rep) {
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<double> sum(n, 0);
  rep->camera_observations.assign(n, 0);
  for (const Observation& o : obs) {
    ++rep->camera_observations[o.camera];
    sum[o.camera] +=
        (rig.cameras[o.camera].Project(X[o.point]) - o.pixel).squaredNorm();
  }
  rep->camera_rms_px.assign(n, 0);
  std::vector<double> counts, rms;
  for (int i = 0; i < n; ++i) {
    const int k = rep->camera_observations[i];
    if (k > 0) rep->camera_rms_px[i] = std::sqrt(sum[i] / k);
    counts.push_back(k);
    if (k > 0) rms.push_back(rep->camera_rms_px[i]);
  }
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const double median_count = median(counts), median_rms = median(rms);
  rep->suspect_cameras.clear();
  if (median_count == 0) return;
  for (int i = 0; i < n; ++i) {
    const int k = rep->camera_observations[i];
    if (k < 0.25 * median_count ||
        (k > 0 && rep->camera_rms_px[i] > std::max(3 * median_rms, 1.5)))
      rep->suspect_cameras.push_back(rig.cameras[i].name);
  }
}

// Whether the given rig is kept: enough connected pairs, and the report's
// `measure` (reprojection RMS, or the median epipolar distance) below
// `below`.
using KeepMeasure = double RigRefinementReport::*;
bool KeepsGivenRig(const RigRefinementReport& r, int cameras,
                   KeepMeasure measure, double below) {
  return r.pairs >= cameras && r.*measure < below;
}

// The bundle adjustment of every camera's pose on 2-view points `points`
// (triangulated under `rig`) and their observations; keeps `rig` when there
// are too few pairs or it is already consistent by `measure` < `below`.
Rig AdjustRig(const Rig& rig, std::vector<Eigen::Vector3d> points,
              const std::vector<Observation>& obs,
              const RigRefinementOptions& options, KeepMeasure measure,
              double below, RigRefinementReport rep,
              RigRefinementReport* report, const Rig* calibration) {
  const int n = static_cast<int>(rig.cameras.size());
  if (calibration) {
    DS_CHECK(static_cast<int>(calibration->cameras.size()) == n);
    for (int i = 0; i < n; ++i)
      DS_CHECK(calibration->cameras[i].width == rig.cameras[i].width &&
               calibration->cameras[i].height == rig.cameras[i].height);
  }
  rep.observations = static_cast<int>(obs.size());
  rep.rms_before_px = ReprojectionRms(rig, points, obs);
  rep.rms_after_px = rep.rms_before_px;
  AssessCameras(rig, points, obs, &rep);
  if (report) *report = rep;
  if (rep.pairs < n || KeepsGivenRig(rep, n, measure, below)) return rig;

  // Two rounds: the second without the observations the first left more
  // than 3 Huber widths off (false matches on repeated texture), started
  // where the first ended.
  std::vector<std::array<double, 6>> pose(n, std::array<double, 6>{});
  std::vector<std::array<double, 3>> intrinsics(n, std::array<double, 3>{});
  std::vector<bool> keep(points.size(), true);
  for (int round = 0; round < 2; ++round) {
    ceres::Problem problem;
    for (const Observation& o : obs) {
      if (!keep[o.point]) continue;
      const Camera& c = rig.cameras[o.camera];
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<ReprojectionError, 2, 6, 3, 3>(
              new ReprojectionError{o.pixel, c.K, c.R, c.Center()}),
          new ceres::HuberLoss(options.huber_px), pose[o.camera].data(),
          intrinsics[o.camera].data(), points[o.point].data());
    }
    for (int i = 0; i < n; ++i) {
      PosePrior prior{options.prior_rotation_deg * M_PI / 180,
                      options.prior_center_m};
      IntrinsicsPrior intrinsics_prior{options.prior_focal,
                                       options.prior_principal_px};
      if (calibration)
        PriorOffsets(rig.cameras[i], calibration->cameras[i], &prior.offset,
                     &intrinsics_prior.offset);
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PosePrior, 6, 6>(
                                   new PosePrior(prior)),
                               nullptr, pose[i].data());
      if (!problem.HasParameterBlock(intrinsics[i].data())) continue;
      if (options.refine_intrinsics)
        problem.AddResidualBlock(
            new ceres::AutoDiffCostFunction<IntrinsicsPrior, 3, 3>(
                new IntrinsicsPrior(intrinsics_prior)),
            nullptr, intrinsics[i].data());
      else
        problem.SetParameterBlockConstant(intrinsics[i].data());
    }
    ceres::Solver::Options solver;
    solver.linear_solver_type = ceres::DENSE_SCHUR;
    solver.max_num_iterations = 100;
    solver.num_threads = NumThreads(options.num_threads);
    solver.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, &problem, &summary);
    if (round == 1) break;
    for (const Observation& o : obs) {
      const Camera& c = rig.cameras[o.camera];
      double r[2];
      ReprojectionError{o.pixel, c.K, c.R, c.Center()}(
          pose[o.camera].data(), intrinsics[o.camera].data(),
          points[o.point].data(), r);
      if (std::hypot(r[0], r[1]) > 3 * options.huber_px) keep[o.point] = false;
    }
    // A camera left without observations starts the second solve from its
    // calibration, not from a fit to what were outliers.
    std::vector<bool> seen(n, false);
    for (const Observation& o : obs)
      if (keep[o.point]) seen[o.camera] = true;
    for (int i = 0; i < n; ++i)
      if (!seen[i]) {
        pose[i] = {};
        intrinsics[i] = {};
      }
  }
  // New poses, then the rigid motion that brings their centres back onto the
  // given ones (Kabsch): the images cannot tell where the whole rig is, so it
  // stays where the calibration put it.
  Rig out = rig;
  std::vector<Eigen::Vector3d> old_centers, new_centers;
  for (int i = 0; i < n; ++i) {
    Camera& c = out.cameras[i];
    const Eigen::Vector3d omega(pose[i][0], pose[i][1], pose[i][2]);
    const double angle = omega.norm();
    const Eigen::Matrix3d dR =
        angle > 0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                  : Eigen::Matrix3d::Identity();
    old_centers.push_back(rig.cameras[i].Center());
    new_centers.push_back(old_centers.back() +
                          Eigen::Vector3d(pose[i][3], pose[i][4], pose[i][5]));
    c.R = dR * rig.cameras[i].R;
    const double f = 1 + intrinsics[i][0];
    c.K(0, 0) *= f;
    c.K(0, 1) *= f;
    c.K(1, 1) *= f;
    c.K(0, 2) += intrinsics[i][1];
    c.K(1, 2) += intrinsics[i][2];
  }
  Eigen::Vector3d mean_old = Eigen::Vector3d::Zero(),
                  mean_new = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    mean_old += old_centers[i] / n;
    mean_new += new_centers[i] / n;
  }
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i)
    H += (new_centers[i] - mean_new) * (old_centers[i] - mean_old).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) =
      (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d A = svd.matrixV() * D * svd.matrixU().transpose();
  for (int i = 0; i < n; ++i) {
    Camera& c = out.cameras[i];
    const Eigen::Vector3d center = A * (new_centers[i] - mean_new) + mean_old;
    c.R = c.R * A.transpose();
    c.t = -c.R * center;
  }
  SetLargestChanges(rig, out, &rep);
  for (Eigen::Vector3d& X : points) X = A * (X - mean_new) + mean_old;
  std::vector<Observation> inliers;
  for (const Observation& o : obs)
    if (keep[o.point]) inliers.push_back(o);
  rep.rms_after_px = ReprojectionRms(out, points, inliers);
  rep.inliers = static_cast<int>(inliers.size());
  // The counts stay those of every observation: a camera whose
  // observations were all rejected as outliers is still a suspect.
  const std::vector<int> observed = rep.camera_observations;
  const std::vector<std::string> suspects = rep.suspect_cameras;
  AssessCameras(out, points, inliers, &rep);
  rep.camera_observations = observed;
  for (const std::string& name : suspects)
    if (std::find(rep.suspect_cameras.begin(), rep.suspect_cameras.end(),
                  name) == rep.suspect_cameras.end())
      rep.suspect_cameras.push_back(name);
  rep.refined = true;
  if (report) *report = rep;
  return out;
}

}  // namespace

Rig RefineRig(const Rig& rig, const std::vector<cv::Mat>& images,
              const std::vector<cv::Mat>& masks,
              const RigRefinementOptions& options, RigRefinementReport* report,
              const Rig* calibration) {
  options.Check();
  const int n = static_cast<int>(rig.cameras.size());
  DS_CHECK(static_cast<int>(images.size()) == n &&
           static_cast<int>(masks.size()) == n);
  RigRefinementReport rep;
  if (report) *report = rep;
  if (n < 3) return rig;
  std::vector<Features> features(n);
  ParallelFor(
      n,
      [&](int64_t i) {
        features[i] = Detect(images[i], masks[i], options.max_features);
      },
      options.num_threads);
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < n; ++i)
    for (int k = 1; k <= options.neighbours && k < n; ++k)
      if (!(2 * k == n && i >= n / 2)) pairs.push_back({i, (i + k) % n});
  std::vector<std::vector<Match>> matches(pairs.size());
  ParallelFor(
      static_cast<int64_t>(pairs.size()),
      [&](int64_t p) {
        const auto [a, b] = pairs[p];
        if (features[a].points.empty() || features[b].points.empty()) return;
        matches[p] = GuidedMatches(
            features[a], features[b],
            FundamentalMatrix(rig.cameras[a], rig.cameras[b]), options);
      },
      options.num_threads);
  std::vector<Eigen::Vector3d> points;
  std::vector<Observation> obs;
  for (size_t p = 0; p < pairs.size(); ++p) {
    if (static_cast<int>(matches[p].size()) < options.min_matches) continue;
    const auto [a, b] = pairs[p];
    ++rep.pairs;
    for (const Match& m : matches[p]) {
      const double depth =
          DepthFromCorrespondence(rig.cameras[a], rig.cameras[b], m.pa, m.pb);
      if (!(depth > 0)) continue;
      const Eigen::Vector3d X = rig.cameras[a].Unproject(m.pa, depth);
      if (!(rig.cameras[a].CamFromWorld(X).z() > 0.1 &&
            rig.cameras[b].CamFromWorld(X).z() > 0.1))
        continue;
      const int id = static_cast<int>(points.size());
      points.push_back(X);
      obs.push_back({a, id, m.pa});
      obs.push_back({b, id, m.pb});
    }
  }
  return AdjustRig(rig, std::move(points), obs, options,
                   &RigRefinementReport::rms_before_px, options.keep_below_px,
                   rep, report, calibration);
}

namespace {

// Where a view's pixels are seen by the others, through the coarse depth: a
// local affine warp predicted by the depth, refined by patch alignment.
class DepthGuidedAligner {
 public:
  DepthGuidedAligner(const Rig& rig, const std::vector<cv::Mat>& images,
                     const std::vector<cv::Mat>& masks,
                     const std::vector<cv::Mat>& depth_m,
                     const RigRefinementOptions& options)
      : rig_(rig),
        depth_m_(depth_m),
        options_(options),
        gray_(rig.cameras.size()),
        inner_(rig.cameras.size()),
        smooth_m_(rig.cameras.size()),
        h_(options.patch_px / 2),
        margin_(h_ + static_cast<int>(std::ceil(options.max_shift_px)) + 2) {
    ParallelFor(
        static_cast<int64_t>(rig.cameras.size()),
        [&](int64_t i) {
          cv::cvtColor(images[i], gray_[i], cv::COLOR_BGR2GRAY);
          cv::erode(masks[i], inner_[i], cv::Mat(), cv::Point(-1, -1), 4);
          if (options.relief_warp && !options.refine_intrinsics)
            smooth_m_[i] = SmoothDepth(depth_m[i]);
        },
        options.num_threads);
  }

  // Pixels from a sample to the image border that sampling must keep.
  int border() const { return h_ + kReach; }
  bool Inside(int i, int x, int y) const {
    return inner_[i].at<uint8_t>(y, x) != 0;
  }

  // Depth of camera i at full-size pixel p (0: none).
  double DepthAt(int i, const Eigen::Vector2d& p) const {
    const cv::Mat& d = depth_m_[i];
    const double s = static_cast<double>(d.cols) / rig_.cameras[i].width;
    const int x = static_cast<int>(std::lround((p.x() + 0.5) * s - 0.5));
    const int y = static_cast<int>(std::lround((p.y() + 0.5) * s - 0.5));
    if (x < 0 || y < 0 || x >= d.cols || y >= d.rows) return 0;
    return d.at<float>(y, x);
  }

  // Where b sees a's pixel pa at depth d: predicted by the depth, aligned by
  // patch alignment; false when b cannot see it or the patches do not
  // correlate.
  bool Align(int a, int b, const Eigen::Vector2d& pa, double d,
             Eigen::Vector2d* found) const {
    const Camera &ca = rig_.cameras[a], &cb = rig_.cameras[b];
    const Eigen::Vector3d X = ca.Unproject(pa, d);
    const double zb = cb.CamFromWorld(X).z();
    if (!(zb > 0.1)) return false;
    const Eigen::Vector2d pb = cb.Project(X);
    // The reach of the alignment (margin_ around the rounded pixel) in the
    // image.
    if (!(pb.allFinite() && pb.x() >= margin_ && pb.y() >= margin_ &&
          std::lround(pb.x()) + margin_ < cb.width &&
          std::lround(pb.y()) + margin_ < cb.height))
      return false;
    if (!Inside(b, static_cast<int>(pb.x()), static_cast<int>(pb.y())))
      return false;
    // b matched another surface there (where b matched nothing, the
    // alignment decides).
    const double db = DepthAt(b, pb);
    if (db > 0 && std::abs(db - zb) > options_.visibility_m) return false;
    Eigen::Matrix2d J;
    if (!PredictedWarp(a, b, pa, d, &J)) return false;
    // A wrong focal length scales the depth's predictions, which one
    // translation cannot follow: refining intrinsics, the affine warp.
    if (options_.relief_warp && !options_.refine_intrinsics)
      return RefineByRelief(a, b, pa, pb, d, J, found);
    return RefineByAlignment(a, b, pa, pb, J, found);
  }

 private:
  static constexpr int kReach = 6;  // pixels to the depth samples of the warp

  // The warp a -> b that the depth predicts (its local plane, from depth
  // samples kReach pixels away; the same depth where one is missing or
  // across an edge); false where it is grazing in one view.
  bool PredictedWarp(int a, int b, const Eigen::Vector2d& pa, double d,
                     Eigen::Matrix2d* J) const {
    const Camera &ca = rig_.cameras[a], &cb = rig_.cameras[b];
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d off =
          k == 0 ? Eigen::Vector2d(kReach, 0) : Eigen::Vector2d(0, kReach);
      double d1 = DepthAt(a, pa + off), d0 = DepthAt(a, pa - off);
      if (!(d1 > 0) || std::abs(d1 - d) > 0.02) d1 = d;
      if (!(d0 > 0) || std::abs(d0 - d) > 0.02) d0 = d;
      J->col(k) = (cb.Project(ca.Unproject(pa + off, d1)) -
                   cb.Project(ca.Unproject(pa - off, d0))) /
                  (2.0 * kReach);
    }
    const double det = std::abs(J->determinant());
    return det > 0.25 && det < 4;
  }

  // An alignment that correlates, within max_shift_px of the prediction pb.
  bool Accept(const PatchAlignment& r, const Eigen::Vector2d& pb,
              Eigen::Vector2d* found) const {
    if (!(r.ok && r.correlation >= options_.min_correlation)) return false;
    *found = r.pixel;
    return (*found - pb).norm() <= options_.max_shift_px;
  }

  // a's patch around pa aligned in b around pb, from the warp J.
  bool RefineByAlignment(int a, int b, const Eigen::Vector2d& pa,
                         const Eigen::Vector2d& pb, const Eigen::Matrix2d& J,
                         Eigen::Vector2d* found) const {
    PatchAlignmentOptions align;
    align.half_size = h_;
    const PatchAlignment r = AlignPatch(
        gray_[a],
        Eigen::Vector2i(static_cast<int>(pa.x()), static_cast<int>(pa.y())),
        gray_[b], pb, J, align);
    return Accept(r, pb, found);
  }

  // Normalised Gaussian smoothing of a depth map (0 = none stays none).
  cv::Mat SmoothDepth(const cv::Mat& depth) const {
    const cv::Mat valid = depth > 0;
    cv::Mat weight, sum, out;
    valid.convertTo(weight, CV_32F, 1.0 / 255);
    const double s = options_.relief_smoothing_px;
    cv::GaussianBlur(depth, sum, cv::Size(0, 0), s);
    cv::GaussianBlur(weight, weight, cv::Size(0, 0), s);
    cv::divide(sum, cv::max(weight, 1e-6f), out);
    out.setTo(0, ~valid);
    return out;
  }

  // Smoothed depth of camera i at full-size pixel p, bilinear (0: a tap
  // without depth).
  double SmoothDepthAt(int i, const Eigen::Vector2d& p) const {
    const cv::Mat& d = smooth_m_[i];
    const double s = static_cast<double>(d.cols) / rig_.cameras[i].width;
    const double x = (p.x() + 0.5) * s - 0.5, y = (p.y() + 0.5) * s - 0.5;
    if (!(x >= 0 && y >= 0 && x < d.cols - 1 && y < d.rows - 1)) return 0;
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const double fx = x - x0, fy = y - y0;
    const float* r0 = d.ptr<float>(y0) + x0;
    const float* r1 = d.ptr<float>(y0 + 1) + x0;
    if (!(r0[0] > 0 && r0[1] > 0 && r1[0] > 0 && r1[1] > 0)) return 0;
    return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) +
           fy * ((1 - fx) * r1[0] + fx * r1[1]);
  }

  // Each pixel of a's patch carried into b by the smoothed depth (the
  // affine prediction pb + J offset where it has none, or jumps), aligned
  // by one translation.
  bool RefineByRelief(int a, int b, const Eigen::Vector2d& pa,
                      const Eigen::Vector2d& pb, double d,
                      const Eigen::Matrix2d& J, Eigen::Vector2d* found) const {
    const Camera &ca = rig_.cameras[a], &cb = rig_.cameras[b];
    const int h = h_;
    std::vector<Eigen::Vector2d> predicted;
    predicted.reserve((2 * h + 1) * (2 * h + 1));
    for (int v = -h; v <= h; ++v)
      for (int u = -h; u <= h; ++u) {
        const Eigen::Vector2d off(u, v);
        const double dq = SmoothDepthAt(a, pa + off);
        predicted.push_back(dq > 0 && std::abs(dq - d) <= 0.02
                                ? cb.Project(ca.Unproject(pa + off, dq))
                                : Eigen::Vector2d(pb + J * off));
      }
    PatchAlignmentOptions align;
    align.half_size = h;
    const PatchAlignment r = AlignPatchPredicted(
        gray_[a],
        Eigen::Vector2i(static_cast<int>(pa.x()), static_cast<int>(pa.y())),
        gray_[b], predicted, align);
    return Accept(r, pb, found);
  }

  const Rig& rig_;
  const std::vector<cv::Mat>& depth_m_;
  const RigRefinementOptions& options_;
  std::vector<cv::Mat> gray_, inner_;  // grey images; eroded masks
  std::vector<cv::Mat> smooth_m_;      // smoothed depths (relief_warp)
  const int h_;                        // patch half-size
  const int margin_;  // from the predicted pixel to the search window's edge
};

// A surface sample of one view with its aligned pixels in other views
// (seen[0] is the sample itself).
struct Track {
  Eigen::Vector3d X;
  std::vector<std::pair<int, Eigen::Vector2d>> seen;
};

// Tracks: each sample of view a with its aligned pixels in a's ring
// neighbours on both sides (a point seen by 3-5 views pins the poses far
// better than independent 2-view points). Per view.
std::vector<std::vector<Track>> DenseTracks(const Rig& rig,
                                            const DepthGuidedAligner& aligner,
                                            const RigRefinementOptions& options,
                                            int step) {
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<std::vector<Track>> tracks(n);
  const int border = aligner.border();
  ParallelFor(
      n,
      [&](int64_t a64) {
        const int a = static_cast<int>(a64);
        const Camera& ca = rig.cameras[a];
        for (int y = step / 2 + border; y < ca.height - border; y += step)
          for (int x = step / 2 + border; x < ca.width - border; x += step) {
            if (!aligner.Inside(a, x, y)) continue;
            const Eigen::Vector2d pa(x, y);
            const double d = aligner.DepthAt(a, pa);
            if (!(d > 0)) continue;
            Track t{ca.Unproject(pa, d), {{a, pa}}};
            for (int k = 1; k <= options.dense_neighbours && 2 * k <= n; ++k)
              for (int b : {(a + k) % n, (a - k + n) % n}) {
                Eigen::Vector2d pb;
                if (aligner.Align(a, b, pa, d, &pb)) t.seen.push_back({b, pb});
                if (2 * k == n) break;  // the opposite camera, once
              }
            if (t.seen.size() >= 2) tracks[a].push_back(std::move(t));
          }
      },
      options.num_threads);
  return tracks;
}

// View pairs that share at least min_matches tracks.
int ConnectedPairs(const std::vector<std::vector<Track>>& tracks,
                   int min_matches) {
  std::map<std::pair<int, int>, int> pair_count;
  for (const std::vector<Track>& view : tracks)
    for (const Track& t : view)
      for (size_t k = 1; k < t.seen.size(); ++k)
        ++pair_count[{t.seen[0].first, t.seen[k].first}];
  int pairs = 0;
  for (const auto& [pair, count] : pair_count) pairs += count >= min_matches;
  return pairs;
}

// Tracks as points and their observations for the bundle adjustment.
struct TrackObservations {
  std::vector<Eigen::Vector3d> points;
  std::vector<Observation> obs;
  int pairs = 0;  // view pairs sharing at least min_matches tracks
  double epipolar_median_px = 0;  // see RigRefinementReport
};

// The median distance of the aligned pixels to the epipolar lines of their
// sample under `rig`.
double EpipolarMedian(const Rig& rig,
                      const std::vector<std::vector<Track>>& tracks) {
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<Eigen::Matrix3d> F(n * n);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b)
      if (a != b)
        F[a * n + b] = FundamentalMatrix(rig.cameras[a], rig.cameras[b]);
  std::vector<double> d;
  for (const std::vector<Track>& view : tracks)
    for (const Track& t : view)
      for (size_t k = 1; k < t.seen.size(); ++k) {
        const auto& [a, pa] = t.seen[0];
        const auto& [b, pb] = t.seen[k];
        const Eigen::Vector3d l = F[a * n + b] * pa.homogeneous();
        const double norm = l.head<2>().norm();
        if (norm > 0) d.push_back(std::abs(l.dot(pb.homogeneous())) / norm);
      }
  if (d.empty()) return 0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

TrackObservations Flatten(const Rig& rig,
                          const std::vector<std::vector<Track>>& tracks,
                          int min_matches) {
  TrackObservations out;
  out.pairs = ConnectedPairs(tracks, min_matches);
  out.epipolar_median_px = EpipolarMedian(rig, tracks);
  for (const std::vector<Track>& view : tracks)
    for (const Track& t : view) {
      const int id = static_cast<int>(out.points.size());
      out.points.push_back(t.X);
      for (const auto& [camera, pixel] : t.seen)
        out.obs.push_back({camera, id, pixel});
    }
  return out;
}

}  // namespace

Rig RefineRigFromDepths(const Rig& rig, const std::vector<cv::Mat>& images,
                        const std::vector<cv::Mat>& masks,
                        const std::vector<cv::Mat>& depth_m,
                        const RigRefinementOptions& options,
                        RigRefinementReport* report, const Rig* calibration) {
  options.Check();
  const int n = static_cast<int>(rig.cameras.size());
  DS_CHECK(static_cast<int>(images.size()) == n &&
           static_cast<int>(masks.size()) == n &&
           static_cast<int>(depth_m.size()) == n);
  RigRefinementReport rep;
  if (report) *report = rep;
  if (n < 3) return rig;
  auto start = std::chrono::steady_clock::now();
  auto seconds = [&start] {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - start).count();
    start = now;
    return s;
  };
  const DepthGuidedAligner aligner(rig, images, masks, depth_m, options);
  // A good rig is kept after the sparse check; otherwise the full tracks.
  if (options.dense_check_sparser > 1 && options.dense_keep_below_px > 0) {
    const TrackObservations sparse = Flatten(
        rig,
        DenseTracks(rig, aligner, options,
                    options.dense_step_px * options.dense_check_sparser),
        options.min_matches / options.dense_check_sparser);
    rep.tracks_s += seconds();
    RigRefinementReport check = rep;
    check.pairs = sparse.pairs;
    check.observations = static_cast<int>(sparse.obs.size());
    check.rms_before_px = check.rms_after_px =
        ReprojectionRms(rig, sparse.points, sparse.obs);
    check.epipolar_median_px = sparse.epipolar_median_px;
    if (KeepsGivenRig(check, n, &RigRefinementReport::epipolar_median_px,
                      options.dense_keep_below_px)) {
      AssessCameras(rig, sparse.points, sparse.obs, &check);
      if (report) *report = check;
      return rig;
    }
  }
  TrackObservations all =
      Flatten(rig, DenseTracks(rig, aligner, options, options.dense_step_px),
              options.min_matches);
  rep.pairs += all.pairs;
  rep.epipolar_median_px = all.epipolar_median_px;
  rep.tracks_s += seconds();
  const Rig out =
      AdjustRig(rig, std::move(all.points), all.obs, options,
                &RigRefinementReport::epipolar_median_px,
                options.dense_keep_below_px, rep, report, calibration);
  if (report) report->adjust_s = seconds();
  return out;
}

}  // namespace diffustereo
