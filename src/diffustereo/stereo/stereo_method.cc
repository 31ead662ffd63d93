#include "diffustereo/stereo/stereo_method.h"

#include "diffustereo/util/error.h"

namespace diffustereo {

StereoMethod ParseStereoMethod(const std::string& name) {
  if (name == "coarse") return StereoMethod::kCoarse;
  if (name == "classical") return StereoMethod::kClassical;
  if (name == "nodiff") return StereoMethod::kNoDiff;
  if (name == "diffusion") return StereoMethod::kDiffusion;
  if (name == "costnet") return StereoMethod::kCostNet;
  Fail(
      "unknown stereo method '{}' (diffusion, nodiff, costnet, classical, "
      "coarse)",
      name);
}

const char* StereoMethodName(StereoMethod method) {
  switch (method) {
    case StereoMethod::kCoarse:
      return "coarse";
    case StereoMethod::kClassical:
      return "classical";
    case StereoMethod::kNoDiff:
      return "nodiff";
    case StereoMethod::kDiffusion:
      return "diffusion";
    case StereoMethod::kCostNet:
      return "costnet";
  }
  return "?";
}

bool UsesModel(StereoMethod method) {
  return method == StereoMethod::kDiffusion ||
         method == StereoMethod::kNoDiff || method == StereoMethod::kCostNet;
}

void CheckModelUse(const char* who, StereoMethod method,
                   const std::string& model_path) {
  if (!UsesModel(method) && !model_path.empty())
    Fail(
        "{}: {}: the {} method uses no model (a model is for --method "
        "diffusion, nodiff or costnet)",
        who, model_path, StereoMethodName(method));
}

}  // namespace diffustereo
