#include "diffustereo/coarse/visual_hull.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/manifold.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void VisualHullOptions::Check() const {
  if (!(voxel_m >= 0.0005 && voxel_m <= 0.1))
    Fail("visual hull: voxel {} m must be within [0.0005, 0.1]", voxel_m);
  if (!(voxel_footprints >= 0 && voxel_footprints <= 4))
    Fail("visual hull: voxel footprints {} must be within [0, 4]",
         voxel_footprints);
  if (!(tolerance_px >= 0 && tolerance_px <= 50))
    Fail("visual hull: tolerance {} px must be within [0, 50]", tolerance_px);
  if (allowed_disagreeing_views < 0)
    Fail("visual hull: allowed disagreeing views must be >= 0");
  if (smoothing_iterations < 0 || smoothing_iterations > 100)
    Fail("visual hull: smoothing iterations must be within [0, 100]");
}

namespace {

// Per view: signed distance to the silhouette border in pixels (positive
// inside), plus the tolerance; and the projection matrix.
struct View {
  cv::Mat sdf;  // CV_32F
  Eigen::Matrix<double, 3, 4> P;
  double focal = 1;
};

View MakeView(const Camera& camera, const cv::Mat& mask, double tolerance) {
  View view;
  cv::Mat inside = mask > 127, outside = mask <= 127, d_in, d_out;
  cv::distanceTransform(inside, d_in, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  cv::distanceTransform(outside, d_out, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  // The border runs between pixels: half a pixel from either side.
  view.sdf = cv::Mat(mask.size(), CV_32F);
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      view.sdf.at<float>(y, x) = static_cast<float>(
          tolerance + (inside.at<uint8_t>(y, x) ? d_in.at<float>(y, x) - 0.5
                                                : 0.5 - d_out.at<float>(y, x)));
  Eigen::Matrix<double, 3, 4> Rt;
  Rt << camera.R, camera.t;
  view.P = camera.K * Rt;
  view.focal = 0.5 * (camera.FocalX() + camera.FocalY());
  return view;
}

// Signed distance (metres, lateral at the point's depth) of p to the view's
// silhouette cone; points outside the image take the border's value.
inline double ConeDistance(const View& v, const Eigen::Vector3d& p) {
  const Eigen::Vector3d h = v.P * p.homogeneous();
  if (h.z() <= 1e-6) return -1e3;  // behind the camera: not seen as person
  const double x = h.x() / h.z(), y = h.y() / h.z();
  const int cols = v.sdf.cols, rows = v.sdf.rows;
  const double cx = std::clamp(x, 0.0, cols - 1.0);
  const double cy = std::clamp(y, 0.0, rows - 1.0);
  const int x0 = std::min(static_cast<int>(cx), cols - 2);
  const int y0 = std::min(static_cast<int>(cy), rows - 2);
  const double fx = cx - x0, fy = cy - y0;
  const float* r0 = v.sdf.ptr<float>(y0);
  const float* r1 = v.sdf.ptr<float>(y0 + 1);
  double s = (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) +
             fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
  // Beyond the border the silhouette cannot come back: keep falling.
  s -= std::hypot(x - cx, y - cy);
  return s * h.z() / v.focal;
}

// The hull value at p: the (k+1)-th smallest cone distance over views.
inline double HullValue(const std::vector<View>& views,
                        const Eigen::Vector3d& p, int k, double stop_below,
                        double* scratch) {
  const int n = static_cast<int>(views.size());
  int count = 0;
  for (int v = 0; v < n; ++v) {
    const double d = ConeDistance(views[v], p);
    scratch[count++] = d;
    if (k == 0 && d < stop_below) return d;  // clearly outside: done
  }
  std::nth_element(scratch, scratch + k, scratch + count);
  return scratch[k];
}

}  // namespace

double HullVoxel(const Rig& rig, const VisualHullOptions& options) {
  const RingLayout layout = ComputeRingLayout(rig);
  std::vector<double> footprints;
  for (const Camera& c : rig.cameras)
    footprints.push_back((c.Center() - layout.subject_center).norm() /
                         std::max(c.K(0, 0), c.K(1, 1)));
  if (footprints.empty()) return options.voxel_m;
  std::nth_element(footprints.begin(),
                   footprints.begin() + footprints.size() / 2,
                   footprints.end());
  return std::max(options.voxel_m,
                  options.voxel_footprints * footprints[footprints.size() / 2]);
}

namespace {

// The views' projection data, after checking each mask against its camera.
std::vector<View> MakeViews(const Rig& rig, const std::vector<cv::Mat>& masks,
                            const VisualHullOptions& options) {
  const int n = static_cast<int>(rig.cameras.size());
  if (n < 2) Fail("visual hull: needs at least 2 views, got {}", n);
  if (options.allowed_disagreeing_views >= n - 1)
    Fail("visual hull: {} views may disagree, but there are only {} views",
         options.allowed_disagreeing_views, n);
  std::vector<View> views(n);
  for (int i = 0; i < n; ++i) {
    const Camera& camera = rig.cameras[i];
    DS_CHECK(!camera.HasDistortion());
    if (masks[i].cols != camera.width || masks[i].rows != camera.height)
      Fail("camera '{}': mask is {}x{}, expected {}x{}", camera.name,
           masks[i].cols, masks[i].rows, camera.width, camera.height);
    if (cv::countNonZero(masks[i] > 127) == 0)
      Fail("camera '{}': the mask is empty (no person pixels)", camera.name);
    views[i] = MakeView(camera, masks[i], options.tolerance_px);
  }
  return views;
}

// Step 1: a coarse search for the volume the silhouettes share around the
// subject; its bounding box, grown by two coarse cells.
void CommonBox(const Rig& rig, const std::vector<View>& views,
               const VisualHullOptions& options, Eigen::Vector3d* lo,
               Eigen::Vector3d* hi) {
  const int n = static_cast<int>(views.size());
  const int k = options.allowed_disagreeing_views;
  const RingLayout layout = ComputeRingLayout(rig);
  double reach = 0;
  for (const Camera& c : rig.cameras)
    reach = std::max(reach, (c.Center() - layout.subject_center).norm());
  const double coarse = std::max(0.02, reach / 100.0);
  const int nc = static_cast<int>(std::ceil(2 * reach / coarse)) + 1;
  const Eigen::Vector3d coarse_origin =
      layout.subject_center - Eigen::Vector3d::Constant(reach);
  std::atomic<bool> any{false};
  std::vector<Eigen::Vector3d> lo_t(NumThreads(options.num_threads),
                                    Eigen::Vector3d::Constant(1e30));
  std::vector<Eigen::Vector3d> hi_t(lo_t.size(),
                                    Eigen::Vector3d::Constant(-1e30));
  std::vector<std::vector<double>> scratch(lo_t.size(), std::vector<double>(n));
  ParallelFor(
      nc,
      [&](int64_t kz) {
        const int t = ThreadIndex();
        for (int j = 0; j < nc; ++j)
          for (int i = 0; i < nc; ++i) {
            const Eigen::Vector3d p =
                coarse_origin + coarse * Eigen::Vector3d(i, j, kz);
            // Keep cells the surface could cross: generous by a cell.
            if (HullValue(views, p, k, -2 * coarse, scratch[t].data()) >
                -coarse) {
              lo_t[t] = lo_t[t].cwiseMin(p);
              hi_t[t] = hi_t[t].cwiseMax(p);
              any = true;
            }
          }
      },
      options.num_threads);
  if (!any)
    Fail(
        "visual hull: the silhouettes have no volume in common (masks that "
        "do not overlap in space, or a wrong calibration)");
  *lo = Eigen::Vector3d::Constant(1e30);
  *hi = Eigen::Vector3d::Constant(-1e30);
  for (size_t t = 0; t < lo_t.size(); ++t) {
    *lo = lo->cwiseMin(lo_t[t]);
    *hi = hi->cwiseMax(hi_t[t]);
  }
  *lo -= Eigen::Vector3d::Constant(2 * coarse);
  *hi += Eigen::Vector3d::Constant(2 * coarse);
}

// Step 2: the hull value at every node of a fine grid over the box, exact
// near the surface; the border stays outside so that the surface closes.
ScalarGrid HullGrid(const Rig& rig, const std::vector<View>& views,
                    const VisualHullOptions& options, const Eigen::Vector3d& lo,
                    const Eigen::Vector3d& hi) {
  const int k = options.allowed_disagreeing_views;
  ScalarGrid grid;
  grid.voxel_m = HullVoxel(rig, options);
  grid.origin = lo;
  const Eigen::Vector3d size = hi - lo;
  grid.nx = static_cast<int>(std::ceil(size.x() / grid.voxel_m)) + 1;
  grid.ny = static_cast<int>(std::ceil(size.y() / grid.voxel_m)) + 1;
  grid.nz = static_cast<int>(std::ceil(size.z() / grid.voxel_m)) + 1;
  const double nodes = static_cast<double>(grid.nx) * grid.ny * grid.nz;
  if (nodes > 4e8)
    Fail(
        "visual hull: {}x{}x{} voxels at {} m is too many; use a larger "
        "voxel",
        grid.nx, grid.ny, grid.nz, grid.voxel_m);
  grid.values.assign(static_cast<size_t>(nodes), 0.0f);
  const double stop = -2 * grid.voxel_m;
  std::vector<std::vector<double>> scratch(NumThreads(options.num_threads),
                                           std::vector<double>(views.size()));
  ParallelFor(
      grid.nz,
      [&](int64_t kz) {
        const int t = ThreadIndex();
        for (int j = 0; j < grid.ny; ++j)
          for (int i = 0; i < grid.nx; ++i) {
            const bool border = i == 0 || j == 0 || kz == 0 ||
                                i == grid.nx - 1 || j == grid.ny - 1 ||
                                kz == grid.nz - 1;
            grid.values[grid.Index(i, j, static_cast<int>(kz))] =
                border ? -1.0f
                       : static_cast<float>(HullValue(
                             views, grid.Node(i, j, static_cast<int>(kz)), k,
                             stop, scratch[t].data()));
          }
      },
      options.num_threads);
  return grid;
}

}  // namespace

TriangleMesh VisualHull(const Rig& rig, const std::vector<cv::Mat>& masks,
                        const VisualHullOptions& options,
                        VisualHullStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  options.Check();
  DS_CHECK(rig.cameras.size() == masks.size());
  const std::vector<View> views = MakeViews(rig, masks, options);
  Eigen::Vector3d lo, hi;
  CommonBox(rig, views, options, &lo, &hi);
  ScalarGrid grid = HullGrid(rig, views, options, lo, hi);

  // Step 3: the surface. Surface nets would join sheets that touch
  // diagonally.
  MakeWellComposed(&grid, 0.0f);
  TriangleMesh mesh = ExtractIsosurface(grid, 0.0f);
  if (mesh.NumFaces() == 0)
    Fail(
        "visual hull: empty at voxel {} m (silhouettes too thin or not "
        "overlapping)",
        grid.voxel_m);
  TaubinSmooth(&mesh, options.smoothing_iterations);
  RepairManifold(&mesh);  // smoothing can leave degenerate faces
  if (stats) {
    stats->nx = grid.nx;
    stats->ny = grid.ny;
    stats->nz = grid.nz;
    stats->voxel_m = grid.voxel_m;
    stats->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  return mesh;
}

}  // namespace diffustereo
