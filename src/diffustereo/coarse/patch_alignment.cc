#include "diffustereo/coarse/patch_alignment.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {

void PatchAlignmentOptions::Check() const {
  if (half_size < 1 || half_size > 64)
    Fail("patch alignment: half size must be within 1..64, got {}", half_size);
  if (max_iterations < 1 || max_iterations > 1000)
    Fail("patch alignment: iterations must be within 1..1000, got {}",
         max_iterations);
  if (!(min_step_px > 0))
    Fail("patch alignment: the smallest step must be positive, got {}",
         min_step_px);
}

namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Affine = Eigen::Matrix<double, 2, 3>;  // patch offset (u, v, 1) -> to

// The template: the patch's zero-mean intensities and the zero-mean
// Jacobian of its intensity under the warp increment (u, v) -> ((1 + p0) u +
// p1 v + p2, p3 u + (1 + p4) v + p5), per pixel.
struct Template {
  std::vector<Eigen::Vector2i> offsets;
  std::vector<double> intensity;
  std::vector<Vector6d> jacobian;
  double sum_squares = 0;
};

Template MakeTemplate(const cv::Mat& from, const Eigen::Vector2i& c, int h) {
  Template t;
  const int n = (2 * h + 1) * (2 * h + 1);
  t.offsets.reserve(n);
  t.intensity.reserve(n);
  t.jacobian.reserve(n);
  double mean = 0;
  Vector6d mean_jacobian = Vector6d::Zero();
  auto at = [&](int x, int y) {
    return static_cast<double>(from.at<uint8_t>(c.y() + y, c.x() + x));
  };
  for (int v = -h; v <= h; ++v)
    for (int u = -h; u <= h; ++u) {
      const double gx = 0.5 * (at(u + 1, v) - at(u - 1, v));
      const double gy = 0.5 * (at(u, v + 1) - at(u, v - 1));
      Vector6d g;
      g << gx * u, gx * v, gx, gy * u, gy * v, gy;
      t.offsets.emplace_back(u, v);
      t.intensity.push_back(at(u, v));
      t.jacobian.push_back(g);
      mean += at(u, v);
      mean_jacobian += g;
    }
  mean /= n;
  mean_jacobian /= n;
  for (int k = 0; k < n; ++k) {
    t.intensity[k] -= mean;
    t.jacobian[k] -= mean_jacobian;
    t.sum_squares += t.intensity[k] * t.intensity[k];
  }
  return t;
}

// Bilinear sample of `to` at (x, y), inside [0, w - 1) x [0, h - 1).
double Bilinear(const cv::Mat& to, double x, double y) {
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = to.ptr<uint8_t>(y0) + x0;
  const uint8_t* r1 = to.ptr<uint8_t>(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) +
         fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

// Bilinear samples of `to` at the warped offsets; false where one leaves it.
bool Sample(const cv::Mat& to, const Template& t, const Affine& a,
            std::vector<double>* samples) {
  samples->resize(t.offsets.size());
  for (size_t k = 0; k < t.offsets.size(); ++k) {
    const double u = t.offsets[k].x(), v = t.offsets[k].y();
    const double x = a(0, 0) * u + a(0, 1) * v + a(0, 2);
    const double y = a(1, 0) * u + a(1, 1) * v + a(1, 2);
    if (!(x >= 0 && y >= 0 && x < to.cols - 1 && y < to.rows - 1)) return false;
    (*samples)[k] = Bilinear(to, x, y);
  }
  return true;
}

// Whether the template's Hessian `hessian` determines every parameter (not
// an edge or a stripe).
template <int N>
bool Determined(const Eigen::Matrix<double, N, N>& hessian) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> eig(
      hessian, Eigen::EigenvaluesOnly);
  return eig.info() == Eigen::Success &&
         eig.eigenvalues()(0) > 1e-9 * eig.eigenvalues()(N - 1);
}

}  // namespace

PatchAlignment AlignPatch(const cv::Mat& from, const Eigen::Vector2i& center,
                          const cv::Mat& to, const Eigen::Vector2d& pixel_to,
                          const Eigen::Matrix2d& jacobian_to,
                          const PatchAlignmentOptions& options) {
  options.Check();
  DS_CHECK(from.type() == CV_8UC1 && to.type() == CV_8UC1);
  PatchAlignment out;
  const int h = options.half_size;
  if (center.x() - h - 1 < 0 || center.y() - h - 1 < 0 ||
      center.x() + h + 1 >= from.cols || center.y() + h + 1 >= from.rows ||
      !pixel_to.allFinite() || !jacobian_to.allFinite())
    return out;
  const Template t = MakeTemplate(from, center, h);
  if (!(t.sum_squares > 0)) return out;  // flat
  Eigen::Matrix<double, 6, 6> hessian = Eigen::Matrix<double, 6, 6>::Zero();
  for (const Vector6d& g : t.jacobian) hessian.noalias() += g * g.transpose();
  if (!Determined<6>(hessian)) return out;  // an edge or a stripe
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> solver(hessian);

  Affine a;
  a << jacobian_to, pixel_to;
  const int n = static_cast<int>(t.offsets.size());
  std::vector<double> samples;
  bool converged = false;
  for (int it = 0;; ++it) {
    if (!Sample(to, t, a, &samples)) return out;
    double mean = 0;
    for (double s : samples) mean += s;
    mean /= n;
    double ss = 0, cross = 0;
    for (int k = 0; k < n; ++k) {
      const double z = samples[k] - mean;
      ss += z * z;
      cross += z * t.intensity[k];
    }
    if (!(ss > 0)) return out;
    out.correlation = cross / std::sqrt(ss * t.sum_squares);
    out.iterations = it;
    if (converged || it == options.max_iterations) break;
    // Gauss-Newton on the residual gain (I - mean) - T.
    const double gain = std::sqrt(t.sum_squares / ss);
    Vector6d b = Vector6d::Zero();
    for (int k = 0; k < n; ++k)
      b += t.jacobian[k] * (gain * (samples[k] - mean) - t.intensity[k]);
    const Vector6d dp = solver.solve(b);
    if (!dp.allFinite()) return out;
    // a <- a o increment^-1.
    Eigen::Matrix3d increment;
    increment << 1 + dp[0], dp[1], dp[2], dp[3], 1 + dp[4], dp[5], 0, 0, 1;
    Eigen::Matrix3d full = Eigen::Matrix3d::Identity();
    full.topRows<2>() = a;
    const Affine next = (full * increment.inverse()).topRows<2>();
    double moved = 0;
    for (int corner = 0; corner < 4; ++corner) {
      const Eigen::Vector3d p((corner & 1) ? h : -h, (corner & 2) ? h : -h, 1);
      moved = std::max(moved, ((next - a) * p).norm());
    }
    a = next;
    converged = moved < options.min_step_px;
  }
  out.pixel = a.col(2);
  out.jacobian = a.leftCols<2>();
  out.converged = converged;
  out.ok = out.correlation >= 0;
  return out;
}

PatchAlignment AlignPatchPredicted(
    const cv::Mat& from, const Eigen::Vector2i& center, const cv::Mat& to,
    const std::vector<Eigen::Vector2d>& predicted,
    const PatchAlignmentOptions& options) {
  options.Check();
  DS_CHECK(from.type() == CV_8UC1 && to.type() == CV_8UC1);
  const int h = options.half_size, side = 2 * h + 1, n = side * side;
  DS_CHECK(static_cast<int>(predicted.size()) == n);
  if (center.x() - h < 0 || center.y() - h < 0 || center.x() + h >= from.cols ||
      center.y() + h >= from.rows)
    return {};
  std::vector<double> t(n);
  double mean_t = 0;
  for (int k = 0; k < n; ++k) {
    if (!predicted[k].allFinite()) return {};
    t[k] =
        from.at<uint8_t>(center.y() - h + k / side, center.x() - h + k % side);
    mean_t += t[k];
  }
  mean_t /= n;
  double tt = 0;
  for (double& v : t) {
    v -= mean_t;
    tt += v * v;
  }
  if (!(tt > 0)) return {};  // flat

  PatchAlignment out;
  Eigen::Vector2d shift = Eigen::Vector2d::Zero();
  // Samples and gradients of `to` (central differences one pixel apart, so
  // a sample needs one more pixel of `to` around it).
  std::vector<double> value(n);
  std::vector<Eigen::Vector2d> gradient(n);
  bool converged = false;
  for (int it = 0;; ++it) {
    double mean_i = 0;
    Eigen::Vector2d mean_g = Eigen::Vector2d::Zero();
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d x = predicted[k] + shift;
      if (!(x.x() >= 1 && x.y() >= 1 && x.x() < to.cols - 2 &&
            x.y() < to.rows - 2))
        return out;
      value[k] = Bilinear(to, x.x(), x.y());
      gradient[k] = 0.5 * Eigen::Vector2d(Bilinear(to, x.x() + 1, x.y()) -
                                              Bilinear(to, x.x() - 1, x.y()),
                                          Bilinear(to, x.x(), x.y() + 1) -
                                              Bilinear(to, x.x(), x.y() - 1));
      mean_i += value[k];
      mean_g += gradient[k];
    }
    mean_i /= n;
    mean_g /= n;
    double ii = 0, cross = 0;
    for (int k = 0; k < n; ++k) {
      const double z = value[k] - mean_i;
      ii += z * z;
      cross += z * t[k];
    }
    if (!(ii > 0)) return out;
    out.correlation = cross / std::sqrt(ii * tt);
    out.iterations = it;
    if (converged || it == options.max_iterations) break;
    // Minimises sum (gain (I - mean) - T)^2 over the shift, the gain fixed.
    const double inv_gain = std::sqrt(ii / tt);
    Eigen::Matrix2d hessian = Eigen::Matrix2d::Zero();
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d g = gradient[k] - mean_g;
      hessian.noalias() += g * g.transpose();
      b += g * (value[k] - mean_i - inv_gain * t[k]);
    }
    if (!Determined<2>(hessian)) return out;
    const Eigen::Vector2d step = -hessian.ldlt().solve(b);
    if (!step.allFinite()) return out;
    shift += step;
    converged = step.norm() < options.min_step_px;
  }
  out.pixel = predicted[n / 2] + shift;
  out.converged = converged;
  out.ok = out.correlation >= 0;
  return out;
}

}  // namespace diffustereo
