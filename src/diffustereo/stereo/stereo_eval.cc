#include "diffustereo/stereo/stereo_eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <optional>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/stereo/classical.h"
#include "diffustereo/stereo/stereo_method.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/stereo/training.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

namespace fs = std::filesystem;

void FlowErrorStats::Add(double epe) {
  sum_px += epe;
  ++count;
  lt_05 += epe < 0.5;
  lt_1 += epe < 1.0;
  lt_3 += epe < 3.0;
}

void FlowErrorStats::Merge(const FlowErrorStats& o) {
  sum_px += o.sum_px;
  count += o.count;
  lt_05 += o.lt_05;
  lt_1 += o.lt_1;
  lt_3 += o.lt_3;
}

nlohmann::json FlowErrorStats::ToJson() const {
  const double n = std::max<int64_t>(1, count);
  return {{"avg_err_px", sum_px / n},
          {"lt_0.5", 100.0 * lt_05 / n},
          {"lt_1", 100.0 * lt_1 / n},
          {"lt_3", 100.0 * lt_3 / n},
          {"pixels", count}};
}

void StereoEvalOptions::Check() const {
  if (data.empty()) Fail("eval-stereo: no --data");
  if (methods.empty()) Fail("eval-stereo: no --methods");
  for (const std::string& m : methods) ParseStereoMethod(m);
  if (!(hull_voxel_m > 0))
    Fail("eval-stereo: hull voxel must be positive, got {}", hull_voxel_m);
  if (reference.empty()) Fail("eval-stereo: no reference camera");
}

nlohmann::json EvaluateStereo(const StereoEvalOptions& options) {
  options.Check();
  const auto captures = FindTrainingCaptures(options.data);
  std::map<std::string, std::optional<StereoModel>> models;
  for (const std::string& method : options.methods) {
    const StereoMethod m = ParseStereoMethod(method);
    if (UsesModel(m)) {
      const auto it = options.models.find(method);
      if (it == options.models.end() || !fs::exists(it->second))
        Fail("eval-stereo: no model for '{}' ({})", method,
             it == options.models.end() ? std::string("none given")
                                        : it->second);
      models[method].emplace(StereoModel::Load(it->second));
    }
  }
  const bool scores_costnet =
      std::find(options.methods.begin(), options.methods.end(), "costnet") !=
      options.methods.end();
  std::map<std::string, std::map<std::string, FlowErrorStats>> table,
      unmatched_table;
  // Unmatched pixels by the coarse flow's own error (px): where a method
  // gains, sharpening near-right pixels or finding far-off ones.
  const double bands[] = {0, 1, 3, 12};
  const char* band_names[] = {"0-1", "1-3", "3-12", "12+"};
  std::map<std::string, std::map<std::string, FlowErrorStats>> by_band;
  std::map<std::string, double> seconds;
  std::map<std::string, int> runs;
  for (const fs::path& dir : captures) {
    const Capture capture = ReadCapture(dir);
    const Rig rig = capture.UndistortedRig();
    const int m = rig.Find(options.reference);
    if (m < 0)
      Fail("{}: no reference camera '{}'", dir.string(), options.reference);
    // Coarse: the coarse stage on the ring cameras, as an 8-view rig has.
    CoarseOptions coarse;
    coarse.hull.voxel_m = options.hull_voxel_m;
    coarse.method =
        options.coarse_matching ? CoarseMethod::kMvs : CoarseMethod::kHull;
    if (options.progress)
      options.progress(fmt::format("{}: coarse", dir.filename().string()));
    std::vector<cv::Mat> unmatched;
    const TriangleMesh coarse_mesh = RingCoarseMesh(
        capture, coarse, options.coarse_matching ? &unmatched : nullptr);
    const RayCaster caster(coarse_mesh);
    RenderOptions render;
    render.normals = render.ids = false;
    const cv::Mat coarse_m = caster.Render(rig.cameras[m], render).depth_m;
    const cv::Mat image_m = capture.LoadImage(m), mask_m = capture.LoadMask(m);
    const cv::Mat gt_m = capture.LoadGtDepth(m);
    // costnet's third view, loaded once per view: the extra cameras all
    // stand on one side of m.
    const RingLayout layout = ComputeRingLayout(rig);
    int loaded_o = -1;
    cv::Mat image_o, coarse_o;
    for (size_t n = 0; n < rig.cameras.size(); ++n) {
      const std::string& name = rig.cameras[n].name;
      if (name.rfind("extra", 0) != 0) continue;
      const std::string angle = name.substr(5);
      PairData pair =
          MakePairData(rig.cameras[m], rig.cameras[n], image_m,
                       capture.LoadImage(static_cast<int>(n)), mask_m, coarse_m,
                       gt_m, capture.LoadGtDepth(static_cast<int>(n)));
      if (!unmatched.empty()) pair.unmatched = unmatched[m];
      const int o = scores_costnet
                        ? RingThirdView(rig, layout, m, static_cast<int>(n))
                        : -1;
      if (o >= 0) {
        if (o != loaded_o) {
          image_o = capture.LoadImage(o);
          coarse_o = caster.Render(rig.cameras[o], render).depth_m;
          loaded_o = o;
        }
        AddThirdView(rig.cameras[o], image_o, coarse_o, &pair);
      }
      const PairMaps gt = ComputePairMaps(rig.cameras[m], rig.cameras[n], gt_m);
      for (const std::string& method : options.methods) {
        if (options.progress)
          options.progress(fmt::format("{}: {} {}°", dir.filename().string(),
                                       method, angle));
        const auto start = std::chrono::steady_clock::now();
        StereoStageOptions stage;
        stage.method = ParseStereoMethod(method);
        stage.inference = options.inference;
        stage.costnet_keeps_classical = options.costnet_keeps_classical;
        const auto model = models.find(method);
        const PairRefinement r = RefinePair(
            pair, model != models.end() ? &*model->second : nullptr, stage);
        seconds[method] += std::chrono::duration<double>(
                               std::chrono::steady_clock::now() - start)
                               .count();
        ++runs[method];
        FlowErrorStats& stats = table[method][angle];
        FlowErrorStats& unmatched_stats = unmatched_table[method][angle];
        for (int y = 0; y < pair.valid.rows; ++y)
          for (int x = 0; x < pair.valid.cols; ++x) {
            if (!pair.gt_weight.at<uint8_t>(y, x)) continue;
            const cv::Vec2f d =
                r.flow.at<cv::Vec2f>(y, x) - gt.flow.at<cv::Vec2f>(y, x);
            const double epe = std::hypot(d[0], d[1]);
            stats.Add(epe);
            if (!pair.unmatched.empty() && pair.unmatched.at<uint8_t>(y, x)) {
              unmatched_stats.Add(epe);
              const cv::Vec2f c =
                  pair.flow.at<cv::Vec2f>(y, x) - gt.flow.at<cv::Vec2f>(y, x);
              const double coarse_epe = std::hypot(c[0], c[1]);
              int b = 3;
              while (b > 0 && coarse_epe < bands[b]) --b;
              by_band[method][band_names[b]].Add(epe);
            }
          }
      }
    }
  }
  nlohmann::json result;
  for (const auto& [method, by_angle] : table)
    for (const auto& [angle, stats] : by_angle)
      result["rows"][method][angle] = stats.ToJson();
  for (const auto& [method, by_angle] : unmatched_table)
    for (const auto& [angle, stats] : by_angle)
      if (stats.count > 0)
        result["rows_unmatched"][method][angle] = stats.ToJson();
  for (const auto& [method, by] : by_band)
    for (const auto& [band, stats] : by)
      result["unmatched_by_coarse_error_px"][method][band] = stats.ToJson();
  for (const auto& [method, s] : seconds)
    result["seconds_per_pair"][method] = s / runs[method];
  result["captures"] = captures.size();
  result["steps"] = options.inference.steps;
  return result;
}

namespace {

std::string FormatRows(const nlohmann::json& rows) {
  std::vector<std::string> angles;
  for (const auto& [method, by_angle] : rows.items())
    for (const auto& [angle, stats] : by_angle.items())
      if (std::find(angles.begin(), angles.end(), angle) == angles.end())
        angles.push_back(angle);
  std::sort(angles.begin(), angles.end(),
            [](const std::string& a, const std::string& b) {
              return std::stod(a) < std::stod(b);
            });
  std::string out = fmt::format("{:<10}", "method");
  for (const char* col : {"AvgErr px", "<0.5px %", "<1px %", "<3px %"}) {
    for (const auto& a : angles)
      out += fmt::format(" {:>8}", fmt::format("{}°", a));
    out += " |";
    (void)col;
  }
  out += "\n" + fmt::format("{:<10}", "");
  for (const char* col : {"AvgErr px", "<0.5px %", "<1px %", "<3px %"})
    out +=
        fmt::format(" {:^{}}|", col, 9 * static_cast<int>(angles.size()) - 1);
  out += "\n";
  for (const auto& [method, by_angle] : rows.items()) {
    out += fmt::format("{:<10}", method);
    for (const char* key : {"avg_err_px", "lt_0.5", "lt_1", "lt_3"}) {
      for (const auto& a : angles)
        out += by_angle.contains(a)
                   ? fmt::format(" {:>8.3f}", by_angle[a][key].get<double>())
                   : fmt::format(" {:>8}", "-");
      out += " |";
    }
    out += "\n";
  }
  return out;
}

}  // namespace

std::string FormatStereoTable(const nlohmann::json& result) {
  std::string out = FormatRows(result["rows"]);
  if (result.contains("rows_unmatched"))
    out += "\npixels without a consistent coarse match:\n" +
           FormatRows(result["rows_unmatched"]);
  return out;
}

}  // namespace diffustereo
