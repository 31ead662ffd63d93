#include "diffustereo/stereo/stereo_stage.h"

#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace fs = std::filesystem;

void StereoStageOptions::Check() const {
  if (UsesModel(method) && model_path.empty())
    Fail("stereo: method '{}' needs a model (--model)",
         StereoMethodName(method));
  CheckModelUse("stereo", method, model_path);
  if (!(agreement_m > 0 && agreement_scale_m > 0 && seen_tolerance_m > 0))
    Fail("stereo: agreement and visibility tolerances must be positive");
  classical.Check();
  gate.Check();
}

PairRefinement RefinePair(const PairData& pair, const StereoModel* model,
                          const StereoStageOptions& options) {
  switch (options.method) {
    case StereoMethod::kCoarse:
      return FinishRefinement(pair, cv::Mat::zeros(pair.valid.size(), CV_32F));
    case StereoMethod::kClassical:
      return RefineClassical(pair, options.classical);
    default:
      break;
  }
  DS_CHECK(model);
  PairRefinement r = RefineWithModel(*model, pair, options.inference);
  if (options.method != StereoMethod::kCostNet ||
      !options.costnet_keeps_classical)
    return r;
  cv::Mat matched;
  const PairRefinement classical =
      RefineClassical(pair, options.classical, &matched);
  cv::Mat residual = r.residual_px.clone();
  classical.residual_px.copyTo(residual, matched);
  PairRefinement out = FinishRefinement(pair, residual);
  out.confidence = r.confidence;
  out.confidence.setTo(1, matched);
  return out;
}

fs::path StereoDir(const fs::path& workdir, StereoMethod method) {
  return workdir / "stereo" / StereoMethodName(method);
}

namespace {
// Whether estimate `r` moved pixel (x, y) off the coarse flow (a refinement
// without residuals, e.g. from a test, counts as moved everywhere).
bool Moved(const PairRefinement& r, int x, int y) {
  return r.residual_px.empty() || r.residual_px.at<float>(y, x) != 0;
}
}  // namespace

FusedDepth FuseNeighbours(const std::vector<PairRefinement>& refined,
                          const std::vector<cv::Mat>& seen,
                          const StereoStageOptions& options) {
  DS_CHECK(!refined.empty() && refined.size() == seen.size());
  const cv::Size size = refined[0].depth.size();
  FusedDepth out;
  out.depth = cv::Mat::zeros(size, CV_32F);
  out.confidence = cv::Mat::zeros(size, CV_32F);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      float values[8];
      int count = 0;
      bool any_moved = false;
      for (size_t k = 0; k < refined.size() && count < 8; ++k) {
        const float d = refined[k].depth.at<float>(y, x);
        if (d > 0 && seen[k].at<uint8_t>(y, x) && Moved(refined[k], x, y)) {
          values[count++] = d;
        }
        any_moved |= d > 0 && Moved(refined[k], x, y);
      }
      float& depth = out.depth.at<float>(y, x);
      float& confidence = out.confidence.at<float>(y, x);
      if (count == 0) {
        // No neighbour that sees it refined it: the coarse depth, marked as
        // unrefined (0), or an unconfirmed refinement, barely (0.1).
        for (const PairRefinement& r : refined)
          if (r.depth.at<float>(y, x) > 0) {
            depth = r.depth.at<float>(y, x);
            confidence = any_moved ? 0.1f : 0.0f;
            if (!any_moved || Moved(r, x, y)) break;
          }
        continue;
      }
      if (count == 1) {
        depth = values[0];
        confidence = 0.5f;
        continue;
      }
      const float spread = *std::max_element(values, values + count) -
                           *std::min_element(values, values + count);
      double sum = 0;
      for (int k = 0; k < count; ++k) sum += values[k];
      if (spread < options.agreement_m) {
        depth = static_cast<float>(sum / count);
        confidence =
            static_cast<float>(std::exp(-spread / options.agreement_scale_m));
      } else {
        // Disagreement: the nearer surface (occluders are in front), barely.
        depth = *std::min_element(values, values + count);
        confidence = 0.05f;
      }
    }
  return out;
}

std::optional<StereoModel> LoadStereoModel(const StereoStageOptions& options) {
  options.Check();
  std::optional<StereoModel> model;
  if (UsesModel(options.method)) {
    model.emplace(StereoModel::Load(options.model_path));
    const std::string expected = StereoMethodName(options.method);
    if (model->config().method != expected)
      Fail("{}: a '{}' model, but --method {} was asked for",
           options.model_path, model->config().method, expected);
  }
  return model;
}

std::pair<double, double> PairAngleRange(
    const std::optional<StereoModel>& model) {
  if (model) {
    const nlohmann::json& trained = model->config().trained_on;
    if (trained.contains("pair_angles_deg") &&
        trained["pair_angles_deg"].is_array() &&
        trained["pair_angles_deg"].size() == 2 &&
        trained["pair_angles_deg"][0].is_number() &&
        trained["pair_angles_deg"][1].is_number())
      return {trained["pair_angles_deg"][0].get<double>(),
              trained["pair_angles_deg"][1].get<double>()};
  }
  return {kDefaultMinPairDeg, kDefaultMaxPairDeg};
}

StereoPartners ChooseStereoPairs(const Rig& rig, double min_deg,
                                 double max_deg) {
  const StereoPartners partners =
      ChooseStereoPartners(rig, ComputeRingLayout(rig), min_deg, max_deg);
  if (!partners.without_partner.empty()) {
    std::string names;
    for (int m : partners.without_partner)
      names += (names.empty() ? "" : ", ") + rig.cameras[m].name;
    LogWarning(
        "stereo: no camera {:.0f}-{:.0f} degrees away (the range the model "
        "was trained for) for {}: their coarse depth is kept",
        min_deg, max_deg, names);
  }
  for (const CameraPair& p : partners.rejected)
    LogInfo(
        "stereo: ring neighbours {} and {} are {:.1f} degrees apart, "
        "outside {:.0f}-{:.0f}: not paired",
        rig.cameras[p.m].name, rig.cameras[p.n].name, p.angle_deg, min_deg,
        max_deg);
  return partners;
}

nlohmann::json PairsJson(const Rig& rig, const std::vector<CameraPair>& pairs) {
  nlohmann::json out = nlohmann::json::array();
  for (const CameraPair& p : pairs)
    out.push_back({{"m", rig.cameras[p.m].name},
                   {"n", rig.cameras[p.n].name},
                   {"angle_deg", p.angle_deg}});
  return out;
}

namespace {

// stereo.json before its views: the method, the pairs and those left out.
nlohmann::json StereoSummary(const Rig& rig, const StereoPartners& partners,
                             const StereoStageOptions& options, double min_deg,
                             double max_deg, const nlohmann::json& gate) {
  nlohmann::json info;
  info["method"] = StereoMethodName(options.method);
  info["steps"] = options.inference.steps;
  info["model"] = options.model_path;
  info["fusion"] =
      "both partners; averaged where they agree within agreement_m";
  info["pair_angles_deg"] = {min_deg, max_deg};
  info["photo_gate"] = gate;
  info["pairs"] = PairsJson(rig, partners.used);
  info["rejected_pairs"] = PairsJson(rig, partners.rejected);
  info["without_partner"] = nlohmann::json::array();
  for (int m : partners.without_partner)
    info["without_partner"].push_back(rig.cameras[m].name);
  info["views"] = nlohmann::json::object();
  return info;
}

}  // namespace

void RunStereo(const Capture& given, const fs::path& workdir,
               const StereoStageOptions& options) {
  std::optional<StereoModel> model = LoadStereoModel(options);
  // The coarse depths were made with the work directory's rig.
  Capture capture = given;
  UseRefinedRig(RefinedCamerasPath(workdir), &capture);
  const Rig rig = capture.UndistortedRig();
  const int n = static_cast<int>(rig.cameras.size());
  const auto [min_deg, max_deg] = PairAngleRange(model);
  const StereoPartners partners = ChooseStereoPairs(rig, min_deg, max_deg);
  const std::vector<CameraPair>& pairs = partners.used;
  std::vector<cv::Mat> coarse(n), images(n);
  for (int i = 0; i < n; ++i) {
    const fs::path path = CoarseDepthPath(workdir, rig.cameras[i].name);
    if (!fs::exists(path))
      Fail("{}: no coarse depth; run `diffustereo coarse` first",
           path.string());
    coarse[i] = ReadFloatMap(path);
    images[i] = capture.LoadImage(i);
  }
  // Where the coarse stage matched (costnet reads it; absent for a coarse
  // stage without matching: unknown).
  std::vector<cv::Mat> unmatched(n);
  if (options.method == StereoMethod::kCostNet)
    for (int i = 0; i < n; ++i) {
      const fs::path status =
          workdir / "mvs" / "status" / (rig.cameras[i].name + ".png");
      if (fs::exists(status))
        unmatched[i] = UnmatchedMask(ReadGreyImage(status), coarse[i].size());
    }
  const fs::path out_dir = StereoDir(workdir, options.method);
  // The summary goes first: it marks the stage as finished.
  std::error_code ec;
  fs::remove(out_dir / "stereo.json", ec);
  if (!options.resume) fs::remove_all(out_dir / "views", ec);
  // What a finished view must have been computed with to be kept.
  const nlohmann::json settings = {
      {"method", StereoMethodName(options.method)},
      {"steps", options.inference.steps},
      {"deterministic", options.inference.deterministic},
      {"seed", options.inference.seed},
      {"min_confidence", options.inference.min_confidence},
      {"costnet_keeps_classical", options.costnet_keeps_classical},
      {"model", options.model_path},
      {"photo_gate",
       PhotoGateSettings(options.photo_gate, options.method, options.gate)}};
  nlohmann::json info = StereoSummary(rig, partners, options, min_deg, max_deg,
                                      settings["photo_gate"]);
  const RingLayout layout = ComputeRingLayout(rig);
  for (int m = 0; m < n; ++m) {
    const std::string& name = rig.cameras[m].name;
    if (!options.views.empty() &&
        std::find(options.views.begin(), options.views.end(), name) ==
            options.views.end())
      continue;
    const fs::path depth_path = out_dir / "depth" / (name + ".tiff");
    const fs::path confidence_path = out_dir / "confidence" / (name + ".tiff");
    const fs::path view_path = out_dir / "views" / (name + ".json");
    if (options.resume && fs::exists(view_path) && fs::exists(depth_path) &&
        fs::exists(confidence_path)) {
      const auto done =
          nlohmann::json::parse(ReadFile(view_path), nullptr, false);
      if (done.is_object() &&
          done.value("settings", nlohmann::json()) == settings) {
        if (options.progress)
          options.progress(fmt::format("{} (kept from the earlier run)", name));
        info["views"][name] = {{"seconds", done.value("seconds", 0.0)},
                               {"resumed", true}};
        LogInfo("stereo: {} kept from the earlier run", name);
        continue;
      }
    }
    const auto start = std::chrono::steady_clock::now();
    const cv::Mat mask = capture.LoadMask(m);
    std::vector<CameraPair> view_pairs;
    std::string partner_names;
    for (const CameraPair& pair : pairs)
      if (pair.m == m) {
        view_pairs.push_back(pair);
        partner_names +=
            (partner_names.empty() ? "" : ", ") + rig.cameras[pair.n].name;
      }
    const int np = static_cast<int>(view_pairs.size());
    std::vector<PairRefinement> refined(np);
    std::vector<cv::Mat> seen(np);
    std::vector<PhotoGateReport> gates(np);
    auto refine = [&](int64_t k) {
      const CameraPair& pair = view_pairs[k];
      PairData data =
          MakePairData(rig.cameras[m], rig.cameras[pair.n], images[m],
                       images[pair.n], mask, coarse[m], cv::Mat(), cv::Mat());
      data.unmatched = unmatched[m];
      if (options.method == StereoMethod::kCostNet) {
        // Its third view: the nearest camera on m's other side.
        const int o = ThirdView(rig, layout, m, pair.n);
        if (o >= 0) AddThirdView(rig.cameras[o], images[o], coarse[o], &data);
      }
      refined[k] = RefinePair(data, model ? &*model : nullptr, options);
      if (PhotoGateApplies(options.photo_gate, options.method))
        gates[k] = GateByPhotoConsistency(data, options.gate, &refined[k]);
      seen[k] = VisibilityMask(rig.cameras[m], coarse[m], rig.cameras[pair.n],
                               coarse[pair.n], options.seen_tolerance_m);
    };
    // A view's pairs side by side for the methods that run on our own
    // threads (the classical matcher is serial within a pair); a model's
    // pairs one after the other, each using torch's threads.
    auto say = [&](const std::string& to) {
      if (options.progress)
        options.progress(fmt::format("{} -> {} ({})", name, to,
                                     StereoMethodName(options.method)));
    };
    if (options.method == StereoMethod::kClassical ||
        options.method == StereoMethod::kCoarse) {
      ThrowIfInterrupted();
      if (np > 0) say(partner_names);
      ParallelFor(np, refine);
    } else {
      for (int k = 0; k < np; ++k) {
        ThrowIfInterrupted();
        say(rig.cameras[view_pairs[k].n].name);
        refine(k);
      }
    }
    int64_t moved = 0, kept = 0;
    for (const PhotoGateReport& g : gates) {
      moved += g.moved;
      kept += g.kept;
    }
    FusedDepth fused;
    if (refined.empty()) {
      // No partner in range: the coarse depth, unrefined.
      fused.depth = cv::Mat::zeros(coarse[m].size(), CV_32F);
      coarse[m].copyTo(fused.depth, mask);
      fused.confidence = cv::Mat::zeros(coarse[m].size(), CV_32F);
    } else {
      fused = FuseNeighbours(refined, seen, options);
    }
    WriteImageAtomic(depth_path, fused.depth);
    WriteImageAtomic(confidence_path, fused.confidence);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    // After both maps: a view with a record is complete.
    WriteFileAtomic(
        view_path,
        nlohmann::json({{"settings", settings}, {"seconds", seconds}}).dump(2) +
            "\n");
    info["views"][name] = {{"seconds", seconds}};
    if (PhotoGateApplies(options.photo_gate, options.method) && moved > 0) {
      info["views"][name]["gate_kept"] = static_cast<double>(kept) / moved;
      LogInfo("stereo: {}: the images confirm {:.0f} % of the refined pixels",
              name, 100.0 * kept / moved);
    }
  }
  WriteFileAtomic(out_dir / "stereo.json", info.dump(2) + "\n");
}

}  // namespace diffustereo
