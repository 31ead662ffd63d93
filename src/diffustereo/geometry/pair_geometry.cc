#include "diffustereo/geometry/pair_geometry.h"

#include <Eigen/Dense>
#include <cmath>

#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

Eigen::Vector2d FlowAt(const Camera& m, const Camera& n,
                       const Eigen::Vector2d& o, double depth_m) {
  return n.Project(m.Unproject(o, depth_m)) - o;
}

Eigen::Vector2d EpipolarDirectionAt(const Camera& m, const Camera& n,
                                    const Eigen::Vector2d& o, double depth_m,
                                    double beta_m) {
  return (FlowAt(m, n, o, depth_m + beta_m) - FlowAt(m, n, o, depth_m))
      .normalized();
}

double DepthFromCorrespondence(const Camera& m, const Camera& n,
                               const Eigen::Vector2d& o,
                               const Eigen::Vector2d& q) {
  const Eigen::Vector3d cm = m.Center(), cn = n.Center();
  const Eigen::Vector3d dm = m.PixelRay(o), dn = n.PixelRay(q);
  // Minimise |cm + s dm - (cn + t dn)|^2 over s, t.
  const Eigen::Vector3d w = cm - cn;
  const double b = dm.dot(dn), d = dm.dot(w), e = dn.dot(w);
  const double denom = 1.0 - b * b;
  if (denom < 1e-12) return 0.0;
  const double s = (b * e - d) / denom;
  const double t = (e - b * d) / denom;
  if (s <= 0 || t <= 0) return 0.0;
  return s * dm.dot(m.ViewDirection());
}

Eigen::Matrix3d FundamentalMatrix(const Camera& m, const Camera& n) {
  // Relative pose n_from_m: R = Rn Rm^T, t = tn - R tm.
  const Eigen::Matrix3d R = n.R * m.R.transpose();
  const Eigen::Vector3d t = n.t - R * m.t;
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return n.K.inverse().transpose() * tx * R * m.K.inverse();
}

PairMaps ComputePairMaps(const Camera& m, const Camera& n,
                         const cv::Mat& depth_m, double beta_m) {
  DS_CHECK(depth_m.type() == CV_32F && depth_m.cols == m.width &&
           depth_m.rows == m.height);
  DS_CHECK(!m.HasDistortion() && !n.HasDistortion());
  PairMaps maps;
  maps.flow = cv::Mat::zeros(depth_m.size(), CV_32FC2);
  maps.epipolar = cv::Mat::zeros(depth_m.size(), CV_32FC2);
  maps.valid = cv::Mat::zeros(depth_m.size(), CV_8U);
  // Projections done in closed form: point = Cm + z * ray_m(o) / ray_z.
  const Eigen::Matrix3d Kinv = m.K.inverse();
  const Eigen::Matrix3d M = n.K * n.R * m.R.transpose();  // pixel_m -> n
  const Eigen::Vector3d cn = n.K * (n.R * m.Center() + n.t);
  ParallelFor(depth_m.rows, [&](int64_t y) {
    const float* depth = depth_m.ptr<float>(y);
    for (int x = 0; x < depth_m.cols; ++x) {
      const double z = depth[x];
      if (!(z > 0)) continue;
      // Point in n's homogeneous pixels: M * Kinv * (x, y, 1) * z + cn.
      const Eigen::Vector3d ray = M * (Kinv * Eigen::Vector3d(x, y, 1.0));
      const Eigen::Vector3d h0 = ray * z + cn;
      const Eigen::Vector3d h1 = ray * (z + beta_m) + cn;
      if (!(h0.z() > 0 && h1.z() > 0)) continue;
      const Eigen::Vector2d q0 = h0.head<2>() / h0.z();
      const Eigen::Vector2d q1 = h1.head<2>() / h1.z();
      const Eigen::Vector2d e = q1 - q0;
      const double len = e.norm();
      if (!(len > 0)) continue;
      maps.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(q0.x() - x, q0.y() - y);
      maps.epipolar.at<cv::Vec2f>(y, x) = cv::Vec2f(e.x() / len, e.y() / len);
      maps.valid.at<uint8_t>(y, x) = 255;
    }
  });
  return maps;
}

cv::Mat DepthFromFlow(const Camera& m, const Camera& n, const cv::Mat& flow,
                      const cv::Mat& valid) {
  DS_CHECK(flow.type() == CV_32FC2 && valid.type() == CV_8U);
  cv::Mat depth = cv::Mat::zeros(flow.size(), CV_32F);
  ParallelFor(flow.rows, [&](int64_t y) {
    for (int x = 0; x < flow.cols; ++x) {
      if (!valid.at<uint8_t>(y, x)) continue;
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      const Eigen::Vector2d o(x, static_cast<double>(y));
      depth.at<float>(y, x) = static_cast<float>(
          DepthFromCorrespondence(m, n, o, o + Eigen::Vector2d(f[0], f[1])));
    }
  });
  return depth;
}

double SampleDepth(const cv::Mat& depth, const Eigen::Vector2d& q) {
  if (!(q.x() >= -0.5 && q.y() >= -0.5 && q.x() < depth.cols - 0.5 &&
        q.y() < depth.rows - 0.5))
    return 0.0;
  const int x0 = static_cast<int>(std::floor(q.x()));
  const int y0 = static_cast<int>(std::floor(q.y()));
  if (x0 >= 0 && y0 >= 0 && x0 + 1 < depth.cols && y0 + 1 < depth.rows) {
    const float a = depth.at<float>(y0, x0), b = depth.at<float>(y0, x0 + 1),
                c = depth.at<float>(y0 + 1, x0),
                d = depth.at<float>(y0 + 1, x0 + 1);
    if (a > 0 && b > 0 && c > 0 && d > 0) {
      const double fx = q.x() - x0, fy = q.y() - y0;
      return (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
    }
  }
  const int xn = static_cast<int>(std::lround(q.x()));
  const int yn = static_cast<int>(std::lround(q.y()));
  return depth.at<float>(yn, xn);
}

cv::Mat VisibilityMask(const Camera& m, const cv::Mat& depth_m, const Camera& n,
                       const cv::Mat& depth_n, double tolerance_m) {
  DS_CHECK(depth_m.type() == CV_32F && depth_n.type() == CV_32F);
  cv::Mat visible = cv::Mat::zeros(depth_m.size(), CV_8U);
  ParallelFor(depth_m.rows, [&](int64_t y) {
    for (int x = 0; x < depth_m.cols; ++x) {
      const float z = depth_m.at<float>(y, x);
      if (!(z > 0)) continue;
      const Eigen::Vector3d p = m.Unproject({x, static_cast<double>(y)}, z);
      const Eigen::Vector3d in_n = n.CamFromWorld(p);
      if (!(in_n.z() > 0)) continue;
      const Eigen::Vector2d q =
          n.PixelFromNormalized(in_n.head<2>() / in_n.z());
      const double zn = SampleDepth(depth_n, q);
      if (zn > 0 && std::abs(zn - in_n.z()) < tolerance_m)
        visible.at<uint8_t>(y, x) = 255;
    }
  });
  return visible;
}

}  // namespace diffustereo
