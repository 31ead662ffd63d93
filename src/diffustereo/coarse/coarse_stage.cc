#include "diffustereo/coarse/coarse_stage.h"

#include <chrono>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace fs = std::filesystem;

void CoarseOptions::Check() const {
  hull.Check();
  if (!(beta_m > 0 && beta_m < 0.5))
    Fail("coarse: beta {} m must be within (0, 0.5)", beta_m);
  if (!(visibility_tolerance_m > 0))
    Fail("coarse: visibility tolerance must be positive");
}

fs::path CoarseDepthPath(const fs::path& workdir, const std::string& view) {
  return workdir / "depth" / (view + ".tiff");
}

fs::path PairDir(const fs::path& workdir, const std::string& m,
                 const std::string& n) {
  return workdir / "pairs" / (m + "__" + n);
}

namespace {

void WriteVectorMap(const fs::path& dir, const std::string& name,
                    const cv::Mat& map2) {
  cv::Mat channels[2];
  cv::split(map2, channels);
  WriteImageAtomic(dir / (name + "_x.tiff"), channels[0]);
  WriteImageAtomic(dir / (name + "_y.tiff"), channels[1]);
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

}  // namespace

CoarseResult RunCoarse(const Capture& capture, const fs::path& workdir,
                       const CoarseOptions& options) {
  options.Check();
  auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  const Rig rig = capture.UndistortedRig();
  rig.Check();
  const int n = static_cast<int>(rig.cameras.size());
  CoarseResult result;

  // Coarse mesh.
  auto start = std::chrono::steady_clock::now();
  nlohmann::json info;
  if (!options.coarse_mesh.empty()) {
    result.mesh = ReadMesh(options.coarse_mesh);
    if (result.mesh.NumFaces() == 0)
      Fail("{}: coarse mesh has no faces", options.coarse_mesh);
    info["source"] = options.coarse_mesh;
  } else {
    say(fmt::format("visual hull of {} views at {} mm", n,
                    1000 * options.hull.voxel_m));
    std::vector<cv::Mat> masks;
    for (int i = 0; i < n; ++i) masks.push_back(capture.LoadMask(i));
    VisualHullStats stats;
    result.mesh = VisualHull(rig, masks, options.hull, &stats);
    info["source"] = "visual hull";
    info["voxel_m"] = options.hull.voxel_m;
    info["grid"] = {stats.nx, stats.ny, stats.nz};
    info["tolerance_px"] = options.hull.tolerance_px;
    info["allowed_disagreeing_views"] = options.hull.allowed_disagreeing_views;
  }
  result.hull_seconds = Seconds(start);

  // Coarse depth per view.
  start = std::chrono::steady_clock::now();
  const RayCaster caster(result.mesh);
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  std::vector<cv::Mat> depth(n);
  int seeing = 0;
  for (int i = 0; i < n; ++i) {
    depth[i] = caster.Render(rig.cameras[i], render).depth_m;
    if (cv::countNonZero(depth[i] > 0) > 0) {
      ++seeing;
    } else {
      LogWarning("camera '{}' does not see the coarse mesh",
                 rig.cameras[i].name);
    }
  }
  if (seeing == 0)
    Fail(
        "{}: no camera sees the coarse mesh (is it in the rig's world "
        "frame, in metres?)",
        options.coarse_mesh.empty() ? std::string("visual hull")
                                    : options.coarse_mesh);
  WriteMesh(workdir / "coarse.ply", result.mesh);
  for (int i = 0; i < n; ++i)
    WriteImageAtomic(CoarseDepthPath(workdir, rig.cameras[i].name), depth[i]);

  // Pair maps, with ground truth where the capture has it.
  const RingLayout layout = ComputeRingLayout(rig);
  result.pairs = NeighbourPairs(rig, layout);
  std::vector<cv::Mat> gt_depth(n);
  for (int i = 0; i < n; ++i)
    if (!capture.FindGtDepth(rig.cameras[i].name).empty())
      gt_depth[i] = capture.LoadGtDepth(i);
  info["pairs"] = nlohmann::json::array();
  for (const CameraPair& pair : result.pairs) {
    const std::string& m = rig.cameras[pair.m].name;
    const std::string& nb = rig.cameras[pair.n].name;
    info["pairs"].push_back(
        {{"m", m},
         {"n", nb},
         {"angle_deg", pair.angle_deg},
         {"baseline_m", pair.baseline_m},
         {"dir", fs::relative(PairDir(workdir, m, nb), workdir).string()}});
  }
  if (options.write_pair_maps) {
    say(fmt::format("maps of {} pairs", result.pairs.size()));
    // Pairs in parallel: the per-pixel loops inside then run serially.
    ParallelFor(static_cast<int64_t>(result.pairs.size()), [&](int64_t p) {
      const CameraPair& pair = result.pairs[p];
      const Camera& m = rig.cameras[pair.m];
      const Camera& nb = rig.cameras[pair.n];
      const fs::path dir = PairDir(workdir, m.name, nb.name);
      const PairMaps maps =
          ComputePairMaps(m, nb, depth[pair.m], options.beta_m);
      WriteVectorMap(dir, "flow", maps.flow);
      WriteVectorMap(dir, "epipolar", maps.epipolar);
      WriteImageAtomic(dir / "visible.png",
                       VisibilityMask(m, depth[pair.m], nb, depth[pair.n],
                                      options.visibility_tolerance_m));
      if (!gt_depth[pair.m].empty() && !gt_depth[pair.n].empty()) {
        const PairMaps gt =
            ComputePairMaps(m, nb, gt_depth[pair.m], options.beta_m);
        WriteVectorMap(dir, "gt_flow", gt.flow);
        WriteImageAtomic(
            dir / "gt_visible.png",
            VisibilityMask(m, gt_depth[pair.m], nb, gt_depth[pair.n],
                           options.visibility_tolerance_m));
      }
    });
  }
  result.maps_seconds = Seconds(start);
  info["beta_m"] = options.beta_m;
  info["visibility_tolerance_m"] = options.visibility_tolerance_m;
  info["seconds"] = {{"coarse_mesh", result.hull_seconds},
                     {"maps", result.maps_seconds}};
  info["faces"] = result.mesh.NumFaces();
  WriteFileAtomic(workdir / "coarse.json", info.dump(2) + "\n");
  return result;
}

}  // namespace diffustereo
