// The coarse stage's body prior: the body model fitted to the consistent
// matches and the masks, clothed by the matched surface; it completes the
// coarse mesh where no view matched (between arm and torso, between the
// thighs) instead of the visual hull or a Poisson bridge.
#pragma once

#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/body/body_fit.h"
#include "diffustereo/body/clothed_body.h"
#include "diffustereo/coarse/mvs.h"
#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct BodyPriorOptions {
  bool enabled = true;
  std::string model_dir;  // the MakeHuman body; empty = DATA/makehuman
  // A body.json (pose and shape, e.g. from `fit-body` or another fitter)
  // used as the fit instead of fitting; empty = fit.
  std::string given_body;
  BodyFitOptions fit;
  ClothedBodyOptions clothed;
  // Clothed-body faces further than this from every consistent match
  // complete the coarse mesh: the unseen parts. Seen surface always wins.
  double gap_m = 0.015;
  // With a used prior, hull faces still complete where they are also this
  // far from the clothed body (what the body does not explain).
  double hull_beyond_body_m = 0.06;
  void Check() const;
};

struct BodyPrior {
  BodyFit fit;
  ClothedBody clothed;        // empty mesh when the fit is not used
  MatrixX3dR matched_points;  // #P x 3, the consistent matches fitted to
};

// Points and normals (towards the camera) of the consistent matches.
void MatchedPoints(const MvsResult& match, MatrixX3dR* points,
                   MatrixX3dR* normals);

// Fits the body to `match` and `masks` (full size, one per camera of the
// undistorted `rig`), the hull giving the initial extent. A fit that stays
// poor is returned with fit.used false and a warning logged.
BodyPrior FitBodyPrior(const Rig& rig, const std::vector<cv::Mat>& masks,
                       const MvsResult& match, const TriangleMesh& hull,
                       const BodyPriorOptions& options,
                       const std::function<void(const std::string&)>& progress);

// The clothed-body faces further than `gap_m` from every consistent match.
TriangleMesh UnseenBodyPart(const BodyPrior& prior, double gap_m);

// The consistent matches a coarse run wrote to WORKDIR/mvs/depth/ (cameras
// scaled to their size, depth only). Throws Error naming a missing or
// mis-sized file.
MvsResult ReadCoarseMatches(const Rig& rig,
                            const std::filesystem::path& workdir);

// Writes body.json, body.ply, body.bvh and clothed_body.ply into `dir`.
void WriteBodyPrior(const std::filesystem::path& dir, const BodyPrior& prior,
                    const BodyPriorOptions& options);

}  // namespace diffustereo
