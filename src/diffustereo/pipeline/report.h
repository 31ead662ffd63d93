// report.html: what a person opens after `reconstruct` — input views,
// coarse vs refined depth, error maps against ground truth, shaded renders
// of the mesh, the metrics and timings, and an interactive 3D view
// (three.js r147, copied next to the page, so it opens offline from disk).
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>

#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/capture.h"

namespace diffustereo {

struct ReportInputs {
  const Capture* capture = nullptr;
  std::filesystem::path out;   // reconstruct's OUT (depth/, report.html)
  std::filesystem::path work;  // OUT/work (coarse depth in work/depth/)
  const TriangleMesh* mesh = nullptr;
  const TriangleMesh* coarse = nullptr;
  std::optional<MeshMetrics> hull_metrics, coarse_metrics, mesh_metrics;
  nlohmann::json timings;
  nlohmann::json stereo;          // the stereo stage's stereo.json (pairs)
  int thumb_width = 320;          // pixels of each image tile
  int render_width = 480;         // shaded renders of the mesh
  int viewer_max_faces = 150000;  // the 3D view gets a simplified mesh
  // reconstruct --texture's mesh (UVs and atlas): the 3D view shows it
  // textured when it has at most viewer_max_faces faces.
  const TriangleMesh* textured = nullptr;
};

// Writes OUT/report.html and OUT/report/ (assets); returns the page's path.
std::filesystem::path WriteReport(const ReportInputs& inputs);

// Depth (CV_32F metres, 0 = none) as BGR8 with the turbo colour map over
// [near_m, far_m]; pixels without depth are white.
cv::Mat ColorizeDepth(const cv::Mat& depth_m, double near_m, double far_m);

// |depth - gt| as BGR8 (inferno over 0..max_mm); white where neither has
// depth, grey where only one has. `mean_mm` receives the mean error over
// pixels where both have depth (NaN if none).
cv::Mat ColorizeError(const cv::Mat& depth_m, const cv::Mat& gt_m,
                      double max_mm, double* mean_mm = nullptr);

// Vertex clustering on a grid of `cell_m`: positions (and colours) are
// averaged per cell, faces collapsing to an edge or point are dropped.
TriangleMesh SimplifyByClustering(const TriangleMesh& mesh, double cell_m);

// Standard base64 (RFC 4648, with padding).
std::string Base64(const void* data, size_t bytes);

// data/report/<name> as a <script> element; Error naming the file when it
// is missing.
std::string ReportScript(const std::string& name);

// Shared by the capture and the sequence reports:
// `s` with & < > " as HTML entities.
std::string HtmlEscape(const std::string& s);
// `mesh` simplified by clustering until it has at most `max_faces` faces.
TriangleMesh SimplifyTo(const TriangleMesh& mesh, int max_faces);
// JSON fields (no braces) of a mesh for the 3D view: base64 positions
// relative to `center` (float32), indices (uint32), colours (uint8 or null).
// The 3D view's fields of a textured mesh: one vertex per distinct (vertex,
// uv) pair, "uvs" (v up) and "texture" {width, height, rgba}: the atlas at
// most `max_texels` a side, bottom row first (a three.js DataTexture, ready
// for the first frame).
std::string TexturedArraysJson(const TriangleMesh& mesh,
                               const Eigen::Vector3d& center,
                               int max_texels = 1024);
std::string MeshArraysJson(const TriangleMesh& mesh,
                           const Eigen::Vector3d& center);
// JSON fields "up", "front" (towards the rig's first camera), "radius".
std::string ViewFramingJson(const Rig& rig, const Eigen::Vector3d& center,
                            double radius);
// The page's <head> (style, error counting on <html data-errors>), <body>,
// from data/report/ (head.html, errors.js, report.css); Error naming a
// missing file.
std::string ReportHead(const std::string& title);
// The script defining dsViewer(M), data/report/viewer.js (needs
// report/three.min.js and OrbitControls.js loaded before it).
std::string ViewerLibrary();
// three.js r147, OrbitControls and their licence into `assets`.
void CopyViewerAssets(const std::filesystem::path& assets);

}  // namespace diffustereo
