// The stereo stage over a capture: every view refined against its partners
// (the nearest cameras on each side whose angle lies in the range the model
// was trained for), the estimates fused into one depth and a confidence.
//
// WORKDIR/stereo/<method>/depth/<view>.tiff       refined depth (m, 0 = none)
// WORKDIR/stereo/<method>/confidence/<view>.tiff  in [0, 1]; 0 = not
//                                                 refined (the coarse depth)
// WORKDIR/stereo/<method>/views/<view>.json       one per finished view
// WORKDIR/stereo/<method>/stereo.json             method, steps, timings
//                                                 (written last: all done)
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "diffustereo/geometry/rig.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/stereo/classical.h"
#include "diffustereo/stereo/inference.h"
#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/photo_gate.h"
#include "diffustereo/stereo/stereo_method.h"

namespace diffustereo {

struct StereoStageOptions {
  StereoMethod method = StereoMethod::kClassical;  // as reconstruct's
  std::string model_path;  // required for diffusion / nodiff
  InferenceOptions inference;
  ClassicalOptions classical;
  // Refined pixels that the images do not confirm keep the coarse flow
  // (photo_gate.h); off: every refinement is taken as it is.
  bool photo_gate = true;
  PhotoGateOptions gate;
  // costnet: where the classical matcher finds a strong match, take it (the
  // net decides the rest).
  bool costnet_keeps_classical = true;
  // Two estimates closer than this are averaged; confidence falls off as
  // exp(-|d1 - d2| / agreement_scale_m).
  double agreement_m = 0.01;
  double agreement_scale_m = 0.003;
  // Where a neighbour sees a view's surface: their coarse depths agree
  // within this. Looser than the 5 mm used with exact or matched depths,
  // as the coarse surface may be a centimetre off.
  double seen_tolerance_m = 0.02;
  std::vector<std::string> views;  // empty = all
  // Keep views an earlier, interrupted run finished with the same method,
  // steps and model (WORKDIR/stereo/<method>/views/<view>.json). false: start
  // over (the inputs changed).
  bool resume = false;
  std::function<void(const std::string&)> progress;
  void Check() const;
};

struct FusedDepth {
  cv::Mat depth;       // CV_32F
  cv::Mat confidence;  // CV_32F in [0, 1]
};

// One pair refined by options.method (`model`: the loaded model of a learned
// method, else null), without the photo gate.
PairRefinement RefinePair(const PairData& pair, const StereoModel* model,
                          const StereoStageOptions& options);

// Fuses the refinements of one view against its neighbours. `seen[k]`
// (CV_8U) marks where neighbour k sees the view's coarse surface. Only
// estimates that moved a pixel off the coarse flow count; a pixel no seeing
// neighbour moved keeps the coarse depth with confidence 0, so that fusion
// takes the coarse mesh itself there rather than points re-made from it.
FusedDepth FuseNeighbours(const std::vector<PairRefinement>& refined,
                          const std::vector<cv::Mat>& seen,
                          const StereoStageOptions& options);

std::filesystem::path StereoDir(const std::filesystem::path& workdir,
                                StereoMethod method);

// Loads the model of a learned method and checks it is one (Error naming the
// file otherwise); an empty optional for coarse and classical.
std::optional<StereoModel> LoadStereoModel(const StereoStageOptions& options);

// Pairs for models that do not say what they were trained for, and for the
// classical and coarse methods.
constexpr double kDefaultMinPairDeg = 20, kDefaultMaxPairDeg = 50;

// The angles between partners a model was trained for (its file's
// trained_on.pair_angles_deg), else the defaults.
std::pair<double, double> PairAngleRange(
    const std::optional<StereoModel>& model);

// ChooseStereoPartners on the rig, with a warning naming the views that have
// no partner and a line per rejected ring pair.
StereoPartners ChooseStereoPairs(const Rig& rig, double min_deg,
                                 double max_deg);

// Runs the stage; reads WORKDIR/depth/ from `diffustereo coarse`. Every view
// is refined against its partners in the model's angle range; a view with
// none keeps its coarse depth. stereo.json lists the pairs used, rejected
// and the views without a partner.
void RunStereo(const Capture& capture, const std::filesystem::path& workdir,
               const StereoStageOptions& options);

}  // namespace diffustereo
