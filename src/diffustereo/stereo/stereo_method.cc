#include "diffustereo/stereo/stereo_method.h"

#include "diffustereo/util/error.h"

namespace diffustereo {

StereoMethod ParseStereoMethod(const std::string& name) {
  if (name == "coarse") return StereoMethod::kCoarse;
  if (name == "classical") return StereoMethod::kClassical;
  if (name == "nodiff") return StereoMethod::kNoDiff;
  if (name == "diffusion") return StereoMethod::kDiffusion;
  Fail("unknown stereo method '{}' (diffusion, nodiff, classical, coarse)",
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
  }
  return "?";
}

bool UsesModel(StereoMethod method) {
  return method == StereoMethod::kDiffusion || method == StereoMethod::kNoDiff;
}

void CheckModelUse(const char* who, StereoMethod method,
                   const std::string& model_path) {
  if (!UsesModel(method) && !model_path.empty())
    Fail(
        "{}: {}: the {} method uses no model (a model is for --method "
        "diffusion or nodiff)",
        who, model_path, StereoMethodName(method));
}

}  // namespace diffustereo
