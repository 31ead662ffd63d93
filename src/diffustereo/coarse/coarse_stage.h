// The coarse stage: a coarse mesh (visual hull, or a given one), the coarse
// depth of every view, and the geometry maps of every neighbour pair.
//
// WORKDIR layout (float maps are float32 TIFF, masks 8-bit PNG, 255 = yes):
//   coarse.ply                      the coarse mesh (world frame, metres)
//   coarse.json                     what was done: source, voxel, pairs, time
//   depth/<view>.tiff               coarse depth D_c (camera-z metres, 0 =
//   none) pairs/<m>__<n>/flow_x.tiff      coarse flow x_c to view n (pixels of
//   n) pairs/<m>__<n>/flow_y.tiff pairs/<m>__<n>/epipolar_x.tiff  unit epipolar
//   direction e^m pairs/<m>__<n>/epipolar_y.tiff pairs/<m>__<n>/visible.png
//   coarse point of m seen by n pairs/<m>__<n>/gt_flow_x.tiff   with ground
//   truth: GT flow, GT visibility pairs/<m>__<n>/gt_flow_y.tiff
//   pairs/<m>__<n>/gt_visible.png
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/geometry/rig.h"
#include "diffustereo/io/capture.h"

namespace diffustereo {

struct CoarseOptions {
  VisualHullOptions hull;
  std::string coarse_mesh;  // use this mesh (world frame) instead
  double beta_m = 0.01;     // depth step for the epipolar direction
  double visibility_tolerance_m = 0.005;
  bool write_pair_maps = true;
  std::function<void(const std::string&)> progress;
  void Check() const;
};

struct CoarseResult {
  TriangleMesh mesh;
  std::vector<CameraPair> pairs;
  double hull_seconds = 0, maps_seconds = 0;
};

// Runs the stage on `capture` and writes WORKDIR (coarse.json last).
CoarseResult RunCoarse(const Capture& capture,
                       const std::filesystem::path& workdir,
                       const CoarseOptions& options);

// Paths inside WORKDIR.
std::filesystem::path CoarseDepthPath(const std::filesystem::path& workdir,
                                      const std::string& view);
std::filesystem::path PairDir(const std::filesystem::path& workdir,
                              const std::string& m, const std::string& n);

}  // namespace diffustereo
