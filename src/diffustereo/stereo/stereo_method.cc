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

}  // namespace diffustereo
