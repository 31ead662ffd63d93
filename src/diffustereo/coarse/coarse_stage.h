// The coarse stage: a coarse mesh (visual hull, or a given one), the coarse
// depth of every view, and the geometry maps of every neighbour pair.
//
// clang-format off
// WORKDIR layout (float maps are float32 TIFF, masks 8-bit PNG, 255 = yes):
//
//   coarse.ply                       the coarse mesh (world frame, metres)
//   hull.ply                         the visual hull (method mvs)
//   coarse.json                      source, voxel, pairs, timings
//   depth/<view>.tiff                coarse depth D_c (camera-z m, 0 = none)
//   mvs/depth/<view>.tiff            consistent matched depth (method mvs,
//                                    matching resolution)
//   pairs/<m>__<n>/flow_{x,y}.tiff   coarse flow x_c (pixels of n)
//   pairs/<m>__<n>/epipolar_{x,y}.tiff  unit epipolar direction e^m
//   pairs/<m>__<n>/visible.png       coarse point of m seen by n
//   pairs/<m>__<n>/gt_flow_{x,y}.tiff, gt_visible.png   with ground truth
// clang-format on
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "diffustereo/coarse/body_prior.h"
#include "diffustereo/coarse/mvs.h"
#include "diffustereo/coarse/rig_refinement.h"
#include "diffustereo/coarse/visual_hull.h"
#include "diffustereo/fusion/fusion.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/geometry/rig.h"
#include "diffustereo/io/capture.h"

namespace diffustereo {

// Fusion settings for the coarse mesh: no ICP (the views' depths already
// agree by construction), one pixel of border erosion at the matching
// resolution.
FuseOptions DefaultCoarseFuseOptions();

enum class CoarseMethod { kHull, kMvs };
CoarseMethod ParseCoarseMethod(const std::string& name);  // throws Error
const char* CoarseMethodName(CoarseMethod method);

struct CoarseOptions {
  // kMvs: the visual hull, then multi-view matching inside it, fused with
  // the hull where nothing matched consistently.
  CoarseMethod method = CoarseMethod::kMvs;
  VisualHullOptions hull;
  MvsOptions mvs;
  // kMvs: the rig is tested and chosen before the full matching, on
  // matches at refine_match_scale x the matching scale (but at least 512 px
  // on the longest side): where fewer than
  // refine_below_share of their pixels are consistent (1: every capture),
  // the rig is refined from the images (unless its dense residual is
  // already below refinement.dense_keep_below_px, as a good rig's is),
  // matched again, and kept while more pixels agree (shares at the test
  // scale). The chosen rig's hull and matches at the full scale make the
  // coarse mesh, its depths and pair maps (a refined rig gets last rounds
  // from them, in the same hull: full_scale_rounds), and it is the rig the
  // later stages use
  // (cameras_refined.json when refined).
  bool refine_rig = true;
  double refine_below_share = 1;
  double refine_match_scale = 0.5;
  RigRefinementOptions refinement;
  // Correspondences from the matched depth (RefineRigFromDepths) instead
  // of SIFT, and at most this many rounds of refine-and-match at the test
  // scale and the first one at the full scale.
  bool refinement_dense = true;
  int refine_rounds = 3;
  // Dense: where the first round's tracks connect fewer view pairs than
  // there are cameras and those it found do not fit the given rig (median
  // epipolar distance >= refinement.dense_keep_below_px: the rig is so far
  // off that matching found too little to seed them, e.g. 0.3 deg at
  // 1024^2), one round of SIFT matches (one of the test-scale rounds)
  // (RefineRig, within feature_epipolar_px of the given epipolar lines)
  // comes first; it is kept, like any round, only if more pixels agree.
  bool feature_fallback = true;
  double feature_epipolar_px = 16;
  // A refined rig's last rounds at the full scale: the first always, each
  // further one (up to full_scale_rounds in all) while the one before raised
  // the consistent share by at least full_scale_min_gain (a rig still far
  // off, as after the SIFT round; a nearly right one gains about 0.01).
  int full_scale_rounds = 4;
  double full_scale_min_gain = 0.02;
  // The refinement sees the images resized to at most this longest side
  // (px; 0 = full size): its pixel bounds hold there, whatever the
  // matching scale.
  int refinement_side_px = 1024;
  // kMvs: fit the body model to the matches and let the clothed body
  // complete what no view matched (--no-body-prior: the hull does).
  BodyPriorOptions body;
  FuseOptions fuse = DefaultCoarseFuseOptions();
  // Confident matches that no neighbour confirmed still carve the hull
  // (the free-space test of the fusion), they do not become points.
  bool carve_with_raw = true;
  // Hull completion: only hull faces further than completion_hole_m from
  // every consistent match, and those that fewer than completion_min_views
  // views see with cos(angle) > completion_min_cos. Measured on validation
  // people: hull faces 5 cm from any match lie 67 mm from the body on
  // average (phantom volume), so Poisson bridges such holes better.
  double completion_hole_m = 0.10;
  // Below this share of consistent pixels the coarse mesh is the hull
  // (people at 1024^2: 55-70 %, 20-30 % with 0.1 deg calibration error;
  // tiny or plain captures: 10 % or less).
  double min_consistent_share = 0.15;
  int completion_min_views = 0;
  double completion_min_cos = 0.3;
  std::string coarse_mesh;         // use this mesh (world frame) instead
  double beta_m = kEpipolarBetaM;  // depth step for the epipolar direction
  double visibility_tolerance_m = kVisibilityToleranceM;
  bool write_pair_maps = true;  // WORKDIR/pairs/ (training, inspection)
  std::function<void(const std::string&)> progress;
  void Check() const;
};

struct CoarseResult {
  TriangleMesh mesh;
  // The undistorted rig the depths and pair maps were made with, and that
  // the later stages use: the refined one when it was kept, else the given.
  Rig rig;
  std::vector<CameraPair> pairs;
  double rig_seconds = 0, hull_seconds = 0, match_seconds = 0, mesh_seconds = 0,
         maps_seconds = 0, body_seconds = 0;
  BodyPrior body;
  MvsStats mvs;
  RigRefinementReport rig_refinement;
};

// The coarse mesh from consistent matches (MatchViews in the hull's bands)
// and the hull: screened Poisson of the matched points, completed with the
// hull only where matches are absent (CoarseOptions::completion_*), or, with
// a used body prior, with the clothed body where no view matched and the
// hull only where the body does not reach. With no consistent match at all,
// the hull itself. `completion_part` (optional) receives the faces used for
// completion.
TriangleMesh CoarseFromMatches(const Rig& rig, const MvsResult& match,
                               const TriangleMesh& hull,
                               const CoarseOptions& options,
                               TriangleMesh* completion_part = nullptr,
                               const BodyPrior* prior = nullptr);

// The coarse mesh an 8-view rig gives: the visual hull of the capture's
// ring cameras (not those named extra*), refined by matching when
// options.method is kMvs, with the given cameras (no rig refinement: the
// mesh is rendered into them). No files; for evaluation and training.
// `unmatched` (optional, kMvs): per camera of the capture, UnmatchedMask at
// its image size (empty for the extra cameras).
TriangleMesh RingCoarseMesh(const Capture& capture,
                            const CoarseOptions& options,
                            std::vector<cv::Mat>* unmatched = nullptr);

// Runs the stage on `capture` and writes WORKDIR (coarse.json last).
CoarseResult RunCoarse(const Capture& capture,
                       const std::filesystem::path& workdir,
                       const CoarseOptions& options);

// Paths inside WORKDIR.
std::filesystem::path CoarseDepthPath(const std::filesystem::path& workdir,
                                      const std::string& view);
std::filesystem::path PairDir(const std::filesystem::path& workdir,
                              const std::string& m, const std::string& n);

}  // namespace diffustereo
