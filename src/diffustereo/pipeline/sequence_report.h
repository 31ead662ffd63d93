// OUT/report.html of reconstruct-batch: one row per capture (status,
// attempts, time, metrics against ground truth, error), per-frame charts of
// time and Chamfer, and a 3D view that plays the meshes in frame order
// (three.js, copied next to the page, so it opens offline from disk).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace diffustereo {

struct SequenceFrame {
  std::string name;
  std::string status;  // done | failed | pending | interrupted
  int attempts = 0;
  double seconds = 0;
  std::optional<double> chamfer_mm, coarse_chamfer_mm;
  std::string error;
  std::filesystem::path mesh;     // "" or missing: no mesh to play
  std::filesystem::path cameras;  // the capture's cameras.json (framing)
};

struct SequenceReportInputs {
  std::string title;
  std::filesystem::path out;  // OUT: report.html and report/ go here
  std::vector<SequenceFrame> frames;
  double wall_s = 0;
  int jobs = 1;
  std::string slurm_job;
  double fps = 10;              // playback rate
  int viewer_max_faces = 8000;  // per frame: the page holds every frame
};

// Writes OUT/report.html and OUT/report/ (frame_<i>.js per played frame);
// returns the page's path.
std::filesystem::path WriteSequenceReport(const SequenceReportInputs& inputs);

}  // namespace diffustereo
