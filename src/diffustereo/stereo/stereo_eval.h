// The paper's stereo table (Table 1): per method and pair angle, the mean
// end-point error of the flow (pixels of view n) and the share of pixels
// under 0.5 / 1 / 3 px, over pixels that are the person in m, visible in n
// (GT depth test) and covered by the coarse surface (docs/cli.md#eval-stereo).
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "diffustereo/stereo/inference.h"

namespace diffustereo {

struct FlowErrorStats {
  double sum_px = 0;
  int64_t count = 0, lt_05 = 0, lt_1 = 0, lt_3 = 0;
  void Add(double epe);
  void Merge(const FlowErrorStats& o);
  nlohmann::json ToJson() const;  // avg_err_px, lt_0.5, lt_1, lt_3 (%)
};

struct StereoEvalOptions {
  std::vector<std::filesystem::path> data;  // captures (or dirs of them)
  std::vector<std::string> methods = {"coarse", "classical", "nodiff",
                                      "diffusion"};
  std::map<std::string, std::string> models;  // method -> model file
  InferenceOptions inference;
  bool costnet_keeps_classical = true;  // see StereoStageOptions
  double hull_voxel_m = 0.004;
  // The coarse surface is the pipeline's coarse stage on the ring cameras:
  // the visual hull refined by multi-view matching (false: the hull only).
  bool coarse_matching = true;
  // Reference camera and the partners: every camera named extra<angle>.
  std::string reference = "cam00";
  std::function<void(const std::string&)> progress;
  void Check() const;  // Error on no data, no or unknown methods, bad sizes
};

// {"rows": {method: {angle: stats}}, "seconds_per_pair": {method: s}}, and
// with coarse matching "rows_unmatched": the same over the pixels where the
// coarse stage kept no consistent match in the reference view, and
// "unmatched_by_coarse_error_px": those pixels over all angles, by the
// coarse flow's error ("0-1", "1-3", "3-12", "12+" px).
nlohmann::json EvaluateStereo(const StereoEvalOptions& options);

// The table as text, rows x (AvgErr, <0.5, <1, <3) x angles.
std::string FormatStereoTable(const nlohmann::json& result);

}  // namespace diffustereo
