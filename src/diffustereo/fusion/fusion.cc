#include "diffustereo/fusion/fusion.h"

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <unordered_map>

#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void OrientedPoints::Append(const OrientedPoints& o) {
  const int n = Size(), m = o.Size();
  const bool both_colored =
      (n == 0 || colors.rows() == n) && o.colors.rows() == m;
  points.conservativeResize(n + m, 3);
  normals.conservativeResize(n + m, 3);
  points.bottomRows(m) = o.points;
  normals.bottomRows(m) = o.normals;
  if (both_colored) {
    colors.conservativeResize(n + m, 3);
    colors.bottomRows(m) = o.colors;
  } else {
    colors.resize(0, 3);
  }
  confidence.insert(confidence.end(), o.confidence.begin(), o.confidence.end());
}

void DepthPointsOptions::Check() const {
  if (erode_px < 0 || erode_px > 50)
    Fail("fusion: erode must be within 0..50 px");
  if (!(min_confidence >= 0 && min_confidence <= 1))
    Fail("fusion: min confidence must be within [0, 1]");
}

void FuseOptions::Check() const {
  points.Check();
  if (poisson_depth < 5 || poisson_depth > 12)
    Fail("fusion: Poisson depth must be within 5..12, got {}", poisson_depth);
  if (!(completion_radius_m > 0))
    Fail("fusion: completion radius must be positive");
}

OrientedPoints DepthToPoints(const Camera& camera, const cv::Mat& depth,
                             const cv::Mat& confidence, const cv::Mat& image,
                             const DepthPointsOptions& options) {
  options.Check();
  DS_CHECK(depth.type() == CV_32F);
  cv::Mat valid = depth > 0;
  if (!confidence.empty()) valid &= confidence >= options.min_confidence;
  if (options.erode_px > 0)
    cv::erode(valid, valid,
              cv::getStructuringElement(cv::MORPH_ELLIPSE,
                                        cv::Size(2 * options.erode_px + 1,
                                                 2 * options.erode_px + 1)));
  std::vector<cv::Point> pixels;
  cv::findNonZero(valid, pixels);
  OrientedPoints out;
  out.points.resize(static_cast<int>(pixels.size()), 3);
  out.normals.resize(static_cast<int>(pixels.size()), 3);
  if (!image.empty()) out.colors.resize(static_cast<int>(pixels.size()), 3);
  out.confidence.resize(pixels.size());
  std::vector<uint8_t> keep(pixels.size(), 0);
  const Eigen::Vector3d center = camera.Center();
  auto at = [&](int x, int y) -> std::optional<Eigen::Vector3d> {
    if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows)
      return std::nullopt;
    const float z = depth.at<float>(y, x);
    if (!(z > 0)) return std::nullopt;
    return camera.Unproject({x, y}, z);
  };
  ParallelFor(static_cast<int64_t>(pixels.size()), [&](int64_t i) {
    const cv::Point px = pixels[i];
    const Eigen::Vector3d p = *at(px.x, px.y);
    // Normal from central differences (one-sided where a neighbour is
    // missing or across a depth jump).
    auto diff = [&](int dx, int dy) -> std::optional<Eigen::Vector3d> {
      const auto a = at(px.x + dx, px.y + dy), b = at(px.x - dx, px.y - dy);
      const double jump = options.max_depth_jump_m;
      const bool ga = a && (*a - p).norm() < jump,
                 gb = b && (*b - p).norm() < jump;
      if (ga && gb) return *a - *b;
      if (ga) return *a - p;
      if (gb) return p - *b;
      return std::nullopt;
    };
    const auto du = diff(1, 0), dv = diff(0, 1);
    if (!du || !dv) return;
    Eigen::Vector3d n = du->cross(*dv);
    if (n.norm() < 1e-12) return;
    n.normalize();
    if (n.dot(center - p) < 0) n = -n;
    out.points.row(i) = p.transpose();
    out.normals.row(i) = n.transpose();
    if (!image.empty()) {
      const cv::Vec3b bgr = image.at<cv::Vec3b>(px);
      out.colors.row(i) = Eigen::RowVector3d(bgr[2], bgr[1], bgr[0]) / 255.0;
    }
    out.confidence[i] = confidence.empty() ? 1.0f : confidence.at<float>(px);
    keep[i] = 1;
  });
  // Compact.
  int k = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    if (!keep[i]) continue;
    out.points.row(k) = out.points.row(i);
    out.normals.row(k) = out.normals.row(i);
    if (!image.empty()) out.colors.row(k) = out.colors.row(i);
    out.confidence[k] = out.confidence[i];
    ++k;
  }
  out.points.conservativeResize(k, 3);
  out.normals.conservativeResize(k, 3);
  if (!image.empty()) out.colors.conservativeResize(k, 3);
  out.confidence.resize(k);
  return out;
}

TriangleMesh FuseViews(
    const std::vector<Camera>& cameras, const std::vector<cv::Mat>& depths,
    const std::vector<cv::Mat>& confidences, const std::vector<cv::Mat>& images,
    const TriangleMesh& coarse, const FuseOptions& options,
    const std::function<void(const std::string&)>& progress) {
  options.Check();
  DS_CHECK(cameras.size() == depths.size());
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  OrientedPoints all;
  for (size_t i = 0; i < cameras.size(); ++i) {
    if (depths[i].empty()) continue;
    const cv::Mat conf = i < confidences.size() ? confidences[i] : cv::Mat();
    const cv::Mat image = i < images.size() ? images[i] : cv::Mat();
    all.Append(
        DepthToPoints(cameras[i], depths[i], conf, image, options.points));
  }
  if (all.Size() == 0) Fail("fusion: no depth points (all depth maps empty)");
  say(fmt::format("{} points from {} views", all.Size(), cameras.size()));

  // Completion: coarse samples far from every view point.
  if (coarse.NumFaces() > 0 && options.coarse_samples > 0) {
    const MatrixX3dR samples = SampleSurface(coarse, options.coarse_samples, 7);
    // Normals of the samples: the nearest coarse vertex normal.
    TriangleMesh coarse_copy = coarse;
    coarse_copy.ComputeVertexNormals();
    // "Near a view point" via a voxel hash of the completion radius: a
    // sample is near if a view point shares its cell or a neighbour cell.
    const double r = options.completion_radius_m;
    std::unordered_map<int64_t, int> occupied;
    auto key = [&](const Eigen::Vector3d& p) {
      const int64_t x = static_cast<int64_t>(std::floor(p.x() / r)) + (1 << 20);
      const int64_t y = static_cast<int64_t>(std::floor(p.y() / r)) + (1 << 20);
      const int64_t z = static_cast<int64_t>(std::floor(p.z() / r)) + (1 << 20);
      return (x << 42) | (y << 21) | z;
    };
    for (int i = 0; i < all.Size(); ++i)
      occupied[key(all.points.row(i).transpose())] = 1;
    OrientedPoints fill;
    std::vector<Eigen::Vector3d> pts;
    for (int s = 0; s < samples.rows(); ++s) {
      const Eigen::Vector3d p = samples.row(s).transpose();
      bool near = false;
      for (int dz = -1; dz <= 1 && !near; ++dz)
        for (int dy = -1; dy <= 1 && !near; ++dy)
          for (int dx = -1; dx <= 1 && !near; ++dx)
            near = occupied.count(key(p + r * Eigen::Vector3d(dx, dy, dz))) > 0;
      if (near) continue;
      pts.push_back(p);
    }
    // Nearest coarse vertex, searched in the same hash.
    std::unordered_map<int64_t, std::vector<int>> vertex_cells;
    for (int v = 0; v < coarse_copy.NumVertices(); ++v)
      vertex_cells[key(coarse_copy.vertices.row(v).transpose())].push_back(v);
    fill.points.resize(static_cast<int>(pts.size()), 3);
    fill.normals.resize(static_cast<int>(pts.size()), 3);
    int k = 0;
    for (const Eigen::Vector3d& p : pts) {
      int best = -1;
      double best_d = 1e30;
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const auto it =
                vertex_cells.find(key(p + r * Eigen::Vector3d(dx, dy, dz)));
            if (it == vertex_cells.end()) continue;
            for (int v : it->second) {
              const double d =
                  (coarse_copy.vertices.row(v).transpose() - p).squaredNorm();
              if (d < best_d) {
                best_d = d;
                best = v;
              }
            }
          }
      if (best < 0) continue;
      fill.points.row(k) = p.transpose();
      fill.normals.row(k) = coarse_copy.vertex_normals.row(best);
      ++k;
    }
    fill.points.conservativeResize(k, 3);
    fill.normals.conservativeResize(k, 3);
    fill.confidence.assign(k, 0.0f);
    if (all.colors.rows() == all.Size() && k > 0) {
      // Unseen regions take the mean colour (there is no image of them).
      const Eigen::RowVector3d mean = all.colors.colwise().mean();
      fill.colors = mean.replicate(k, 1);
    }
    say(fmt::format("{} coarse points fill unseen surfaces", k));
    all.Append(fill);
  }
  say(fmt::format("screened Poisson, depth {}", options.poisson_depth));
  return PoissonSurface(all, options.poisson_depth, options.poisson_scale);
}

}  // namespace diffustereo
