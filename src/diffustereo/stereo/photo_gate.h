// A refinement may be worse than the coarse flow it started from (a network
// off its training data, a wrong match on plain cloth). The gate keeps a
// pixel's refined residual only where the images agree better there than at
// the coarse flow; elsewhere the pixel keeps the coarse flow, so the stage
// can only move a pixel towards a better photo-consistency.
#pragma once

#include <nlohmann/json.hpp>

#include "diffustereo/stereo/pair_data.h"
#include "diffustereo/stereo/stereo_method.h"

namespace diffustereo {

struct PhotoGateOptions {
  // ZNCC window of (2r+1)^2 grey pixels. The window in n follows the coarse
  // flow of each of its pixels (the coarse surface's perspective), shifted
  // along e by the residual.
  int window_radius = 3;
  // The refined match must beat the coarse one's ZNCC by this much, and
  // reach at least min_zncc (a shift of a badly matched pixel is a coin
  // flip: it beats the coarse ZNCC half the time, rarely a high one).
  // Chosen on validation people 2000-2002 with the bundled diffusion model:
  // 0 / 0 kept 5-23 % of the moved pixels and left the final mesh 22 %
  // worse than the coarse one; 0.02 / 0.7 left it within 0.3 %.
  double margin = 0.02;
  double min_zncc = 0.7;
  // Windows of m whose grey standard deviation (0..1) is below this decide
  // nothing: the pixel keeps the coarse flow.
  double min_texture = 0.01;
  // Residuals up to this (pixels) are kept unchecked.
  double min_residual_px = 0.0;
  void Check() const;
};

// Whether the gate checks `method`'s refinements: the learned ones. The
// classical matcher's output already is photo-consistency (ZNCC >= 0.8 after
// aggregation), and on validation people gating it again only lost matches.
bool PhotoGateApplies(bool enabled, StereoMethod method);

// The settings as recorded in stereo.json (false when the gate does not
// apply): a finished stage is reused only with the same ones.
nlohmann::json PhotoGateSettings(bool enabled, StereoMethod method,
                                 const PhotoGateOptions& options);

struct PhotoGateReport {
  int64_t moved = 0;  // valid pixels the refinement moved
  int64_t kept = 0;   // of those, kept
};

// Sets the residual of the pixels that fail the gate to 0 and recomputes
// `refined`'s flow and depth (FinishRefinement).
PhotoGateReport GateByPhotoConsistency(const PairData& pair,
                                       const PhotoGateOptions& options,
                                       PairRefinement* refined);

}  // namespace diffustereo
