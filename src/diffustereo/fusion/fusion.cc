#include "diffustereo/fusion/fusion.h"

#include <Eigen/Geometry>
#include <chrono>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "diffustereo/geometry/manifold.h"
#include "diffustereo/geometry/surface_sampling.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/log.h"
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
  icp_options.Check();
  if (!(trim_distance_m >= 0)) Fail("fusion: trim distance must be >= 0");
  if (poisson_depth != 0 && (poisson_depth < 5 || poisson_depth > 12))
    Fail("fusion: Poisson depth must be within 5..12, got {}", poisson_depth);
  if (!(voxel_m >= 0 && voxel_m <= 0.05))
    Fail("fusion: point voxel {} m must be within [0, 0.05]", voxel_m);
  if (!(completion_radius_m > 0))
    Fail("fusion: completion radius must be positive");
  if (!(stray_share >= 0 && stray_share <= 1 && stray_distance_m >= 0))
    Fail("fusion: stray share must be within [0, 1], stray distance >= 0");
}

OrientedPoints DepthToPoints(const Camera& camera, const cv::Mat& depth,
                             const cv::Mat& confidence, const cv::Mat& image,
                             const DepthPointsOptions& options,
                             std::vector<cv::Point>* pixels_out) {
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
      const double jump =
          options.max_depth_jump_px * depth.at<float>(px) / camera.FocalX();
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
    pixels[k] = pixels[i];
    ++k;
  }
  pixels.resize(k);
  if (pixels_out) *pixels_out = std::move(pixels);
  out.points.conservativeResize(k, 3);
  out.normals.conservativeResize(k, 3);
  if (!image.empty()) out.colors.conservativeResize(k, 3);
  out.confidence.resize(k);
  return out;
}

namespace {

// Points hashed on a grid of cell size `cell`: "is any point within about
// a cell" in O(1).
class VoxelHash {
 public:
  explicit VoxelHash(double cell) : cell_(cell) {}
  int64_t Key(const Eigen::Vector3d& p) const {
    auto c = [&](double v) {
      return static_cast<int64_t>(std::floor(v / cell_)) + (1 << 20);
    };
    return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
  }
  void Insert(const Eigen::Vector3d& p) { cells_.insert(Key(p)); }
  // True if a point lies in the cell of `p` or one of its 26 neighbours.
  bool Near(const Eigen::Vector3d& p) const {
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (cells_.count(Key(p + cell_ * Eigen::Vector3d(dx, dy, dz))))
            return true;
    return false;
  }

 private:
  double cell_;
  std::unordered_set<int64_t> cells_;
};

}  // namespace

void ColorFromViews(TriangleMesh& mesh, const std::vector<Camera>& cameras,
                    const std::vector<cv::Mat>& depths,
                    const std::vector<cv::Mat>& images, double tolerance_m) {
  DS_CHECK(cameras.size() == depths.size() && cameras.size() == images.size());
  mesh.ComputeVertexNormals();
  const int nv = mesh.NumVertices();
  mesh.vertex_colors = MatrixX3dR::Zero(nv, 3);
  std::vector<double> weight(nv, 0);
  ParallelFor(nv, [&](int64_t v) {
    const Eigen::Vector3d p = mesh.vertices.row(v).transpose();
    const Eigen::Vector3d n = mesh.vertex_normals.row(v).transpose();
    for (size_t c = 0; c < cameras.size(); ++c) {
      if (depths[c].empty() || images[c].empty()) continue;
      const Camera& camera = cameras[c];
      const double z = camera.CamFromWorld(p).z();
      const double facing = n.dot((camera.Center() - p).normalized());
      if (z <= 0 || facing <= 0.1) continue;
      const Eigen::Vector2d uv = camera.Project(p);
      const int x = static_cast<int>(std::lround(uv.x()));
      const int y = static_cast<int>(std::lround(uv.y()));
      if (x < 0 || y < 0 || x >= depths[c].cols || y >= depths[c].rows)
        continue;
      const float d = depths[c].at<float>(y, x);
      if (!(d > 0) || std::abs(d - z) > tolerance_m) continue;
      const cv::Vec3b bgr = images[c].at<cv::Vec3b>(y, x);
      mesh.vertex_colors.row(v) +=
          facing * Eigen::RowVector3d(bgr[2], bgr[1], bgr[0]) / 255.0;
      weight[v] += facing;
    }
  });
  Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
  double total = 0;
  for (int v = 0; v < nv; ++v)
    if (weight[v] > 0) {
      mesh.vertex_colors.row(v) /= weight[v];
      sum += mesh.vertex_colors.row(v);
      ++total;
    }
  const Eigen::RowVector3d mean = total > 0 ? Eigen::RowVector3d(sum / total)
                                            : Eigen::RowVector3d::Constant(0.5);
  for (int v = 0; v < nv; ++v)
    if (weight[v] == 0) mesh.vertex_colors.row(v) = mean;
}

ViewInputs LoadViewInputs(const Capture& capture,
                          const std::filesystem::path& dir) {
  ViewInputs in;
  const Rig& rig = capture.rig;
  const std::string what = dir.empty() ? "ground-truth" : "refined";
  for (int i = 0; i < static_cast<int>(rig.cameras.size()); ++i) {
    const std::string& name = rig.cameras[i].name;
    cv::Mat depth, confidence;
    if (dir.empty()) {
      if (!capture.FindGtDepth(name).empty()) depth = capture.LoadGtDepth(i);
    } else if (std::filesystem::exists(dir / "depth" / (name + ".tiff"))) {
      depth = ReadFloatMap(dir / "depth" / (name + ".tiff"));
      if (std::filesystem::exists(dir / "confidence" / (name + ".tiff")))
        confidence = ReadFloatMap(dir / "confidence" / (name + ".tiff"));
    }
    if (depth.empty()) {
      LogWarning("view '{}': no {} depth map, fusing the others", name, what);
      ++in.missing;
    }
    in.depths.push_back(depth);
    in.confidences.push_back(confidence);
    in.images.push_back(capture.LoadImage(i));
  }
  if (in.missing == static_cast<int>(rig.cameras.size()))
    Fail("{}: no {} depth map for any view",
         dir.empty() ? capture.dir.string() : dir.string(), what);
  return in;
}

TriangleMesh TrimInventedComponents(const TriangleMesh& mesh,
                                    const MatrixX3dR& points,
                                    double distance_m) {
  DS_CHECK(distance_m > 0);
  VoxelHash hash(distance_m);
  for (int i = 0; i < points.rows(); ++i) hash.Insert(points.row(i));
  int n = 0;
  const std::vector<int> label = ComponentLabels(mesh, &n);
  std::vector<char> supported(n, 0);
  for (int v = 0; v < mesh.NumVertices(); ++v)
    if (hash.Near(mesh.vertices.row(v).transpose())) supported[label[v]] = 1;
  return KeepComponents(mesh, label, supported);
}

namespace {

// Median pixel footprint at the subject (metres per pixel).
double MedianFootprint(const std::vector<Camera>& cameras,
                       const std::vector<OrientedPoints>& view_points) {
  double footprint_m = 0;
  std::vector<double> f;
  for (size_t i = 0; i < cameras.size(); ++i)
    for (int k = 0; k < view_points[i].Size(); k += 101)
      f.push_back(cameras[i]
                      .CamFromWorld(view_points[i].points.row(k).transpose())
                      .z() /
                  cameras[i].FocalX());
  if (!f.empty()) {
    std::nth_element(f.begin(), f.begin() + f.size() / 2, f.end());
    footprint_m = f[f.size() / 2];
  }
  return footprint_m;
}

// Samples of the coarse mesh where no view point is near and no view sees
// past them (`carving`: depths that show free space), with the nearest
// coarse vertex's normal and confidence 0.
OrientedPoints CompletionPoints(const std::vector<Camera>& cameras,
                                const std::vector<cv::Mat>& carving,
                                const TriangleMesh& coarse,
                                const OrientedPoints& all,
                                const FuseOptions& options,
                                double footprint_m) {
  const MatrixX3dR samples = SampleSurface(coarse, options.coarse_samples, 7);
  // Normals of the samples: the nearest coarse vertex normal.
  TriangleMesh coarse_copy = coarse;
  coarse_copy.ComputeVertexNormals();
  // "Near a view point" via a voxel hash of the completion radius: a
  // sample is near if a view point shares its cell or a neighbour cell.
  const double r = std::max(options.completion_radius_m, 3 * footprint_m);
  const double margin = std::max(options.free_space_margin_m, 3 * footprint_m);
  VoxelHash occupied(r);
  for (int i = 0; i < all.Size(); ++i)
    occupied.Insert(all.points.row(i).transpose());
  auto key = [&](const Eigen::Vector3d& p) { return occupied.Key(p); };
  OrientedPoints fill;
  std::vector<Eigen::Vector3d> pts;
  for (int s = 0; s < samples.rows(); ++s) {
    const Eigen::Vector3d p = samples.row(s).transpose();
    if (occupied.Near(p)) continue;
    // A view that sees past the sample (its surface lies further along
    // the ray) shows it is empty space: the visual hull's phantom volume
    // between legs or between arm and chest, not an unseen surface.
    bool free_space = false;
    for (size_t v = 0; v < cameras.size() && !free_space; ++v) {
      if (carving[v].empty()) continue;
      Eigen::Vector2d uv;
      if (!cameras[v].ProjectIfInFront(p, &uv)) continue;
      const int x = static_cast<int>(std::lround(uv.x()));
      const int y = static_cast<int>(std::lround(uv.y()));
      if (x < 0 || y < 0 || x >= carving[v].cols || y >= carving[v].rows)
        continue;
      const float observed = carving[v].at<float>(y, x);
      free_space =
          observed > 0 && cameras[v].CamFromWorld(p).z() < observed - margin;
    }
    if (free_space) continue;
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
  return fill;
}

// Screened Poisson over the points, invented components trimmed, then made
// a closed 2-manifold.
TriangleMesh MeshPoints(const OrientedPoints& all,
                        const std::vector<cv::Mat>& depths,
                        const FuseOptions& options,
                        const std::function<void(const std::string&)>& say,
                        FuseReport* rep) {
  auto now = [] { return std::chrono::steady_clock::now(); };
  int depth = options.poisson_depth;
  if (depth == 0) {
    int width = 0;
    for (const cv::Mat& d : depths) width = std::max(width, d.cols);
    depth = std::clamp(
        9 + static_cast<int>(std::lround(std::log2(width / 1024.0))), 6, 11);
  }
  say(fmt::format("screened Poisson, depth {}", depth));
  const auto t0 = now();
  TriangleMesh mesh =
      PoissonSurface(all, depth, options.poisson_scale, options.voxel_m);
  rep->poisson_s = std::chrono::duration<double>(now() - t0).count();
  say(fmt::format("Poisson: {} faces ({:.1f} s)", mesh.NumFaces(),
                  rep->poisson_s));
  if (options.trim_distance_m > 0) {
    const int before = mesh.NumFaces();
    mesh = TrimInventedComponents(mesh, all.points, options.trim_distance_m);
    if (mesh.NumFaces() < before)
      say(fmt::format("removed {} faces of invented components",
                      before - mesh.NumFaces()));
  }
  if (options.remove_hidden_components) {
    mesh = RemoveHiddenAndStrayComponents(
        mesh, options.stray_share, options.stray_distance_m, &rep->hidden);
    const HiddenComponentStats& h = rep->hidden;
    if (h.voids + h.enclosed + h.strays > 0)
      say(fmt::format(
          "removed {} voids, {} enclosed and {} stray components ({:.0f} cm2)",
          h.voids, h.enclosed, h.strays, 1e4 * h.removed_area_m2));
  }
  // Marching cubes leaves edges of four faces and zero-area faces.
  const ManifoldRepairStats repair = RepairManifold(&mesh);
  if (repair.split_vertices + repair.collapsed_edges + repair.flipped_edges > 0)
    say(fmt::format(
        "made 2-manifold: {} vertices split, {} edges collapsed, "
        "{} flipped",
        repair.split_vertices, repair.collapsed_edges, repair.flipped_edges));
  return mesh;
}

}  // namespace

namespace {
// `mesh` with colours from the views (`images` may be shorter or empty).
TriangleMesh ColouredCopy(const TriangleMesh& mesh,
                          const std::vector<Camera>& cameras,
                          const std::vector<cv::Mat>& depths,
                          const std::vector<cv::Mat>& images) {
  TriangleMesh out = mesh;
  std::vector<cv::Mat> colour_images(cameras.size());
  for (size_t i = 0; i < images.size() && i < cameras.size(); ++i)
    colour_images[i] = images[i];
  ColorFromViews(out, cameras, depths, colour_images);
  return out;
}
}  // namespace

TriangleMesh FuseViews(const std::vector<Camera>& cameras,
                       const std::vector<cv::Mat>& depths,
                       const std::vector<cv::Mat>& confidences,
                       const std::vector<cv::Mat>& images,
                       const TriangleMesh& coarse, const FuseOptions& options,
                       const std::function<void(const std::string&)>& progress,
                       FuseReport* report,
                       const std::vector<cv::Mat>* free_space_depths) {
  options.Check();
  DS_CHECK(cameras.size() == depths.size());
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  FuseReport rep;
  auto now = [] { return std::chrono::steady_clock::now(); };
  auto seconds = [](auto a, auto b) {
    return std::chrono::duration<double>(b - a).count();
  };
  auto t0 = now();
  std::vector<OrientedPoints> view_points(cameras.size());
  std::vector<std::vector<cv::Point>> view_pixels(cameras.size());
  int used_views = 0;
  for (size_t i = 0; i < cameras.size(); ++i) {
    if (depths[i].empty()) continue;
    const cv::Mat conf = i < confidences.size() ? confidences[i] : cv::Mat();
    const cv::Mat image = i < images.size() ? images[i] : cv::Mat();
    view_points[i] = DepthToPoints(cameras[i], depths[i], conf, image,
                                   options.points, &view_pixels[i]);
    if (view_points[i].Size() > 0) ++used_views;
  }
  rep.points_s = seconds(t0, now());
  if (used_views == 0) {
    if (coarse.NumFaces() == 0)
      Fail("fusion: no depth points (all depth maps empty)");
    // Nothing refined the coarse surface: re-meshing it could only lose.
    say("no view point refines the coarse mesh: the final mesh is the coarse "
        "mesh, coloured from the images");
    if (report) *report = rep;
    return ColouredCopy(coarse, cameras, depths, images);
  }
  const double footprint_m = MedianFootprint(cameras, view_points);
  if (options.icp && used_views > 1) {
    t0 = now();
    std::vector<IcpView> icp_views;
    std::vector<size_t> icp_index;
    for (size_t i = 0; i < cameras.size(); ++i) {
      if (view_points[i].Size() == 0) continue;
      icp_views.push_back({&cameras[i], depths[i].size(),
                           &view_points[i].points, &view_points[i].normals,
                           &view_pixels[i]});
      icp_index.push_back(i);
    }
    const std::vector<MatrixX3dR> displacement =
        NonRigidIcp(icp_views, coarse, options.icp_options, &rep.icp);
    for (size_t k = 0; k < icp_index.size(); ++k)
      view_points[icp_index[k]].points += displacement[k];
    rep.icp_s = seconds(t0, now());
    say(fmt::format(
        "non-rigid ICP: {} iterations, view-to-view RMS {:.2f} -> {:.2f} mm "
        "({} correspondences, {:.1f} s)",
        rep.icp.iterations, 1e3 * rep.icp.rms_before_m,
        1e3 * rep.icp.rms_after_m, rep.icp.correspondences, rep.icp_s));
  }
  OrientedPoints all;
  for (const OrientedPoints& p : view_points)
    if (p.Size() > 0) all.Append(p);
  rep.view_points = all.Size();
  say(fmt::format("{} points from {} views", all.Size(), used_views));

  // Completion: coarse samples far from every view point.
  if (coarse.NumFaces() > 0 && options.coarse_samples > 0) {
    const OrientedPoints fill = CompletionPoints(
        cameras, free_space_depths ? *free_space_depths : depths, coarse, all,
        options, footprint_m);
    rep.completion_points = fill.Size();
    say(fmt::format("{} coarse points fill unseen surfaces", fill.Size()));
    all.Append(fill);
  }
  TriangleMesh mesh = MeshPoints(all, depths, options, say, &rep);
  if (report) *report = rep;
  return mesh;
}

}  // namespace diffustereo
