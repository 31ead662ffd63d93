// The stereo stage's refinement methods (paper Sec. 3.2): `coarse` (the
// coarse flow, r = 0), `classical` (ZNCC search along the epipolar line),
// `nodiff` (the network as a deterministic iterative refiner, trained
// without noise), `diffusion` (the paper's reverse process) and `costnet`
// (a network that reads the whole ZNCC curve around the coarse flow and
// where the coarse stage did not match, and picks a label).
#pragma once

#include <string>

namespace diffustereo {

enum class StereoMethod { kCoarse, kClassical, kNoDiff, kDiffusion, kCostNet };
StereoMethod ParseStereoMethod(const std::string& name);  // throws Error
const char* StereoMethodName(StereoMethod method);
// diffusion, nodiff and costnet run a model; coarse and classical none.
bool UsesModel(StereoMethod method);
// Fails (naming `who` and the file) when a model is given to a method that
// uses none: it would be silently ignored.
void CheckModelUse(const char* who, StereoMethod method,
                   const std::string& model_path);

}  // namespace diffustereo
