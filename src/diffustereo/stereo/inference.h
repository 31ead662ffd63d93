// The network's refinement of a pair: the paper's strided reverse process
// (diffusion) or the deterministic iterative refiner (nodiff), tiled so that
// memory is bounded by the tile and tiles agree with whole-image inference.
#pragma once

#include <cstdint>
#include <functional>

#include "diffustereo/stereo/model.h"
#include "diffustereo/stereo/pair_data.h"

namespace diffustereo {

struct InferenceOptions {
  int steps = 10;       // 30, 10 or 5: strided reverse process
  int tile = 512;       // tile side (pixels); memory is bounded by it
  int num_threads = 0;  // 0 = all cores
  uint64_t seed = 0;    // noise of the reverse process
  // false: the DDPM posterior step with fresh noise (the paper); true: the
  // deterministic DDIM step (eta = 0) from the same start noise.
  bool deterministic = false;
  // costnet: pixels whose decoded label holds less probability keep the
  // coarse flow. 0: on the validation people every bar above it sent pixels
  // back to a coarse flow that was worse than the net's (docs/results.md).
  double min_confidence = 0;
  // Called after each reverse step with (steps done, steps in all).
  std::function<void(int, int)> on_step;
  void Check(int T) const;  // T: the model's steps; 0 for a one-pass model
};

// The method comes from the model: diffusion, nodiff (both `steps` reverse
// steps) or costnet (one pass; the result has a confidence).
PairRefinement RefineWithModel(const StereoModel& model, const PairData& pair,
                               const InferenceOptions& options);

}  // namespace diffustereo
