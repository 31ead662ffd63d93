#include "diffustereo/coarse/coarse_stage.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <unordered_set>

#include "diffustereo/geometry/manifold.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace fs = std::filesystem;

CoarseMethod ParseCoarseMethod(const std::string& name) {
  if (name == "hull") return CoarseMethod::kHull;
  if (name == "mvs") return CoarseMethod::kMvs;
  Fail("unknown coarse method '{}' (hull, mvs)", name);
}

const char* CoarseMethodName(CoarseMethod method) {
  return method == CoarseMethod::kHull ? "hull" : "mvs";
}

FuseOptions DefaultCoarseFuseOptions() {
  FuseOptions o;
  o.icp = false;
  o.points.erode_px = 1;
  o.voxel_m = 0.003;
  o.completion_radius_m = 0.02;
  return o;
}

void CoarseOptions::Check() const {
  hull.Check();
  mvs.Check();
  fuse.Check();
  refinement.Check();
  if (!(refine_below_share >= 0 && refine_below_share <= 1))
    Fail("coarse: --refine-below must be within 0..1, got {}",
         refine_below_share);
  if (!(refine_match_scale > 0 && refine_match_scale <= 1))
    Fail("coarse: --refine-match-scale must be within (0, 1], got {}",
         refine_match_scale);
  if (refine_rounds < 1 || refine_rounds > 10)
    Fail("coarse: --refine-rounds must be within 1..10, got {}", refine_rounds);
  if (full_scale_rounds < 1 || full_scale_rounds > 10)
    Fail("coarse: --full-scale-rounds must be within 1..10, got {}",
         full_scale_rounds);
  if (!(full_scale_min_gain >= 0 && full_scale_min_gain <= 1))
    Fail("coarse: --full-scale-min-gain must be within 0..1, got {}",
         full_scale_min_gain);
  if (!(feature_epipolar_px > 0 && feature_epipolar_px <= 100))
    Fail("coarse: --feature-epipolar must be within (0, 100] px, got {}",
         feature_epipolar_px);
  if (refinement_side_px != 0 && refinement_side_px < 64)
    Fail("coarse: the rig refinement's image size {} px must be 0 or >= 64",
         refinement_side_px);
  if (!(beta_m > 0 && beta_m < 0.5))
    Fail("coarse: beta {} m must be within (0, 0.5)", beta_m);
  if (!(visibility_tolerance_m > 0))
    Fail("coarse: visibility tolerance must be positive");
  body.Check();
}

fs::path CoarseDepthPath(const fs::path& workdir, const std::string& view) {
  return workdir / "depth" / (view + ".tiff");
}

fs::path PairDir(const fs::path& workdir, const std::string& m,
                 const std::string& n) {
  return workdir / "pairs" / (m + "__" + n);
}

namespace {

// Names each camera the refinement of the given rig could not fit.
void WarnOfSuspectCameras(const Rig& rig, const RigRefinementReport& r) {
  for (const std::string& name : r.suspect_cameras) {
    const int i = rig.Find(name);
    if (i < 0 || i >= static_cast<int>(r.camera_observations.size())) continue;
    LogWarning(
        "camera '{}': {} correspondences reach it (RMS {:.1f} px), far fewer "
        "or far worse than the other cameras': its calibration is off by "
        "more than the refinement corrects; check it, or leave the camera out",
        name, r.camera_observations[i], r.camera_rms_px[i]);
  }
}

void WriteVectorMap(const fs::path& dir, const std::string& name,
                    const cv::Mat& map2) {
  cv::Mat channels[2];
  cv::split(map2, channels);
  WriteImageAtomic(dir / (name + "_x.tiff"), channels[0]);
  WriteImageAtomic(dir / (name + "_y.tiff"), channels[1]);
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

TriangleMesh BuildHull(const Capture& capture, const Rig& rig,
                       const CoarseOptions& options, nlohmann::json* info) {
  const int n = static_cast<int>(rig.cameras.size());
  if (options.progress)
    options.progress(fmt::format("visual hull of {} views at {:.1f} mm", n,
                                 1000 * HullVoxel(rig, options.hull)));
  std::vector<cv::Mat> masks;
  for (int i = 0; i < n; ++i) masks.push_back(capture.LoadMask(i));
  VisualHullStats stats;
  TriangleMesh hull = VisualHull(rig, masks, options.hull, &stats);
  (*info)["voxel_m"] = stats.voxel_m;
  (*info)["grid"] = {stats.nx, stats.ny, stats.nz};
  (*info)["tolerance_px"] = options.hull.tolerance_px;
  (*info)["allowed_disagreeing_views"] = options.hull.allowed_disagreeing_views;
  return hull;
}

// The body lies inside its visual hull: Poisson's overshoot beyond it
// (below the soles, past the silhouettes where data is thin) is moved onto
// the hull. Vertices move, faces stay: the mesh stays closed.
void ClampIntoHull(const TriangleMesh& hull, TriangleMesh* mesh) {
  const RayCaster caster(hull);
  const MatrixX3dR normals = hull.FaceNormals();
  ParallelFor(mesh->NumVertices(), [&](int64_t v) {
    const Eigen::Vector3d p = mesh->vertices.row(v).transpose();
    const RayCaster::ClosestPoint c = caster.Closest(p);
    if (c.primitive_id < 0) return;
    const Eigen::Vector3d n = normals.row(c.primitive_id).transpose();
    if ((p - c.point_in_world).dot(n) > 0)  // outside
      mesh->vertices.row(v) = c.point_in_world.transpose();
  });
}

// The part of the hull that completes the matched surface: faces that fewer
// than two views see at a usable angle (no stereo there), and faces far
// from every matched point (large holes, plain regions). Elsewhere the
// hull is only an upper bound, often centimetres off (phantom volume), and
// Poisson bridges the small holes between matches better than it does.
TriangleMesh CompletionPart(const TriangleMesh& hull, const Rig& rig,
                            const MvsResult& match,
                            const CoarseOptions& options) {
  const RayCaster caster(hull);
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  const MatrixX3dR normals = hull.FaceNormals();
  MatrixX3dR centroids(hull.NumFaces(), 3);
  for (int f = 0; f < hull.NumFaces(); ++f)
    centroids.row(f) = (hull.vertices.row(hull.faces(f, 0)) +
                        hull.vertices.row(hull.faces(f, 1)) +
                        hull.vertices.row(hull.faces(f, 2))) /
                       3.0;
  std::vector<int> seen(hull.NumFaces(), 0);
  for (const Camera& full : rig.cameras) {
    if (options.completion_min_views <= 0) break;  // visibility unused
    // Visibility is coarse information: a 256-pixel depth map suffices.
    const Camera cam = ScaledCamera(
        full, std::min(1.0, 256.0 / std::max(full.width, full.height)));
    const cv::Mat depth = caster.Render(cam, render).depth_m;
    const double tolerance = 2.0 * depth.cols / cam.FocalX();  // 2 pixels
    const Eigen::Vector3d center = cam.Center();
    ParallelFor(hull.NumFaces(), [&](int64_t f) {
      const Eigen::Vector3d c = centroids.row(f).transpose();
      const Eigen::Vector3d ray = (c - center).normalized();
      if (-ray.dot(normals.row(f).transpose()) <= options.completion_min_cos)
        return;
      Eigen::Vector2d uv;
      if (!cam.ProjectIfInFront(c, &uv)) return;
      const int x = static_cast<int>(std::lround(uv.x()));
      const int y = static_cast<int>(std::lround(uv.y()));
      if (x < 0 || y < 0 || x >= depth.cols || y >= depth.rows) return;
      const float z = depth.at<float>(y, x);
      if (z > 0 && std::abs(cam.CamFromWorld(c).z() - z) < tolerance * z)
        ++seen[f];
    });
  }
  // Matched points, subsampled, in a hash of the hole radius.
  const double r = options.completion_hole_m;
  std::unordered_set<int64_t> cells;
  auto key = [r](const Eigen::Vector3d& p) {
    const int64_t i = static_cast<int64_t>(std::floor(p.x() / r)) + (1 << 20);
    const int64_t j = static_cast<int64_t>(std::floor(p.y() / r)) + (1 << 20);
    const int64_t k = static_cast<int64_t>(std::floor(p.z() / r)) + (1 << 20);
    return (i << 42) | (j << 21) | k;
  };
  for (size_t v = 0; v < match.cameras.size(); ++v) {
    const cv::Mat& d = match.depth_m[v];
    for (int y = 0; y < d.rows; y += 2)
      for (int x = 0; x < d.cols; x += 2)
        if (d.at<float>(y, x) > 0)
          cells.insert(
              key(match.cameras[v].Unproject({x, y}, d.at<float>(y, x))));
  }
  auto near_data = [&](const Eigen::Vector3d& p) {
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (cells.count(key(p + r * Eigen::Vector3d(dx, dy, dz))))
            return true;
    return false;
  };
  TriangleMesh part = hull;
  int kept = 0;
  for (int f = 0; f < hull.NumFaces(); ++f) {
    const Eigen::Vector3d c = centroids.row(f).transpose();
    if (seen[f] < options.completion_min_views || !near_data(c))
      part.faces.row(kept++) = hull.faces.row(f);
  }
  part.faces.conservativeResize(kept, 3);
  return RemoveUnreferencedVertices(part);
}

// The completion with a body prior: the clothed body where no view
// matched, and the hull's completion only where it is far from the body too.
TriangleMesh BodyCompletion(const TriangleMesh& hull_part,
                            const BodyPrior& prior,
                            const BodyPriorOptions& options) {
  const TriangleMesh body_part = UnseenBodyPart(prior, options.gap_m);
  const PointGrid grid(prior.clothed.mesh.vertices, options.hull_beyond_body_m);
  TriangleMesh out = body_part;
  const int base = out.NumVertices();
  out.vertices.conservativeResize(base + hull_part.NumVertices(), 3);
  out.vertices.bottomRows(hull_part.NumVertices()) = hull_part.vertices;
  int kept = out.NumFaces();
  out.faces.conservativeResize(kept + hull_part.NumFaces(), 3);
  for (int f = 0; f < hull_part.NumFaces(); ++f) {
    const Eigen::Vector3d c = (hull_part.vertices.row(hull_part.faces(f, 0)) +
                               hull_part.vertices.row(hull_part.faces(f, 1)) +
                               hull_part.vertices.row(hull_part.faces(f, 2)))
                                  .transpose() /
                              3.0;
    if (!grid.AnyWithin(c, options.hull_beyond_body_m))
      out.faces.row(kept++) = hull_part.faces.row(f).array() + base;
  }
  out.faces.conservativeResize(kept, 3);
  out.vertex_normals.resize(0, 3);
  out.vertex_colors.resize(0, 3);
  return RemoveUnreferencedVertices(out);
}

// Depth search inside the hull in every view, then the consistent depths
// fused with the hull (which fills what no view matched).
double ConsistentShare(const MvsStats& s) {
  return s.pixels > 0 ? static_cast<double>(s.consistent) / s.pixels : 0.0;
}

// The visual hull and the matches inside it, with the given rig or, where
// few pixels match consistently (a calibration off by a fraction of a
// degree), with the rig refined from the images if that matches more.
struct HullMatches {
  Rig rig;
  TriangleMesh hull;
  MvsResult match;
  VisualHullStats hull_stats;
  RigRefinementReport refinement;
  bool refined_rig_used = false;
  bool feature_round = false;  // a kept round of SIFT matches came first
  // The first camera's image size the refinement saw (its pixel figures are
  // pixels of it).
  std::array<int, 2> refinement_size{0, 0};
  // rig_s: all that testing and refining the rig adds (its tracks, bundle
  // adjustments, coarser matches, the refined rig's hull and last round).
  double rig_s = 0, hull_s = 0, match_s = 0;
};

// The rig test's matching scale relative to the full one: at least 512 px
// on the longest side (smaller images keep too few tracks).
double TestScale(const Rig& rig, const CoarseOptions& options) {
  double side = 0;
  for (const Camera& c : rig.cameras)
    side = std::max(
        side, std::max(c.width, c.height) * MatchingScale(c, options.mvs));
  return std::min(1.0, std::max(options.refine_match_scale, 512.0 / side));
}

// What the rig refinement sees: the images and masks at most side_px on
// their longest side. Its pixel bounds were chosen at 1024 px, and on 4K
// images each patch would cover a sixteenth of the surface, while the
// depths it follows are no finer.
struct RefinementViews {
  Rig rig;  // the given rig at the views' sizes
  std::vector<cv::Mat> images, masks;
};

RefinementViews ViewsForRefinement(const Rig& rig,
                                   const std::vector<cv::Mat>& images,
                                   const std::vector<cv::Mat>& masks,
                                   int side_px) {
  RefinementViews v;
  v.rig = rig;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& c = rig.cameras[i];
    v.rig.cameras[i] = ScaledCamera(c, ScaleToFit(c, side_px));
    const Camera& small = v.rig.cameras[i];
    if (small.width == c.width && small.height == c.height) {
      v.images.push_back(images[i]);
      v.masks.push_back(masks[i]);
      continue;
    }
    const cv::Size size(small.width, small.height);
    cv::Mat image, mask;
    cv::resize(images[i], image, size, 0, 0, cv::INTER_AREA);
    cv::resize(masks[i], mask, size, 0, 0, cv::INTER_AREA);
    v.images.push_back(image);
    v.masks.push_back(mask >= 128);
  }
  return v;
}

// `rig`'s cameras at the image sizes of `like`'s.
Rig ResizedLike(const Rig& rig, const Rig& like) {
  Rig out = rig;
  for (size_t i = 0; i < rig.cameras.size(); ++i)
    out.cameras[i] = ResizedCamera(rig.cameras[i], like.cameras[i].width,
                                   like.cameras[i].height);
  return out;
}

// The SIFT round that starts a rig too far off for the dense tracks
// (`dense` their report): RefineRig within feature_epipolar_px of the given
// epipolar lines, without a keep test. Where it refines, `dense` and `rig`
// become its report (its time as tracks_s, the dense attempt's added) and
// rig.
bool RefineFromFeatures(const Rig& small, const RefinementViews& views,
                        const RigRefinementOptions& refinement,
                        const CoarseOptions& options, const Rig* calibration,
                        RigRefinementReport* dense, Rig* rig) {
  auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  say(fmt::format(
      "the dense tracks connect {} view pairs, fewer than the cameras: "
      "matching SIFT features first",
      dense->pairs));
  RigRefinementOptions features = refinement;
  features.keep_below_px = 0;
  features.max_epipolar_px = options.feature_epipolar_px;
  RigRefinementReport rep;
  const auto start = std::chrono::steady_clock::now();
  const Rig refined =
      RefineRig(small, views.images, views.masks, features, &rep, calibration);
  rep.tracks_s = Seconds(start);
  if (!rep.refined) {
    say(fmt::format(
        "SIFT: {} view pairs with enough matches ({} observations), too few: "
        "the rig stays",
        rep.pairs, rep.observations));
    return false;
  }
  rep.tracks_s += dense->tracks_s;
  rep.adjust_s += dense->adjust_s;
  *dense = rep;
  *rig = refined;
  return true;
}

HullMatches MatchInHull(const Rig& rig, const std::vector<cv::Mat>& images,
                        const std::vector<cv::Mat>& masks,
                        const CoarseOptions& options) {
  auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  HullMatches out;
  out.rig = rig;
  auto timed = [](double* seconds, auto&& f) {
    const auto start = std::chrono::steady_clock::now();
    f();
    *seconds += Seconds(start);
  };
  // Each timed into `seconds`: the rig test's and refinement's hulls and
  // matches count as rig_s, what the coarse mesh needs anyway as hull_s and
  // match_s.
  auto hull_of = [&](const Rig& r, VisualHullStats* stats, double* seconds) {
    say(fmt::format("visual hull of {} views at {:.1f} mm", r.cameras.size(),
                    1000 * HullVoxel(r, options.hull)));
    TriangleMesh hull;
    timed(seconds, [&] { hull = VisualHull(r, masks, options.hull, stats); });
    return hull;
  };
  auto match = [&](const Rig& r, const TriangleMesh& hull,
                   const MvsOptions& mvs, double* seconds) {
    MvsResult result;
    timed(seconds, [&] {
      result = MatchViews(
          r, images,
          [&](const std::vector<Camera>& cameras, std::vector<cv::Mat>* near,
              std::vector<cv::Mat>* far) {
            HullBands(cameras, hull, mvs, near, far);
          },
          mvs, options.progress);
    });
    return result;
  };
  out.hull = hull_of(rig, &out.hull_stats, &out.hull_s);
  if (!options.refine_rig) {
    out.match = match(rig, out.hull, options.mvs, &out.match_s);
    return out;
  }

  // The rig is chosen first on matches at a coarser scale (a fraction of
  // the cost, inside the given rig's hull): tested, and refined while more
  // pixels agree. The chosen rig alone is then matched at the full scale,
  // and a refined one gets last rounds from those finer depths (tracks
  // seeded by them fit better) while they gain.
  RefinementViews views;
  timed(&out.rig_s, [&] {
    views = ViewsForRefinement(rig, images, masks, options.refinement_side_px);
  });
  out.refinement_size = {views.rig.cameras[0].width,
                         views.rig.cameras[0].height};
  MvsOptions test_mvs = options.mvs;
  test_mvs.relative_scale *= TestScale(rig, options);
  const bool test_is_full =
      test_mvs.relative_scale == options.mvs.relative_scale;
  MvsResult current =
      match(rig, out.hull, test_mvs, test_is_full ? &out.match_s : &out.rig_s);
  double share = ConsistentShare(current.stats);
  RigRefinementReport first;
  bool tested = false;
  double tracks_s = 0, adjust_s = 0;  // every round's
  // Refining intrinsics, every round's prior holds the cameras near the
  // calibration: focal length and distance (and all focal lengths and the
  // person's size) trade off, and priors around each round's start let the
  // rig drift along them. For poses alone the rounds' own priors gave
  // slightly better meshes.
  const Rig* calibration =
      options.refinement.refine_intrinsics ? &views.rig : nullptr;
  // Up to `rounds` rounds of refine-and-match from `current`, each kept
  // while the consistent share grows, the next only after a gain of at least
  // `min_gain`.
  auto refine = [&](int rounds, const TriangleMesh& hull, const MvsOptions& mvs,
                    double min_gain = 0) {
    for (int round = 0; round < rounds; ++round) {
      RigRefinementReport rep;
      // Only the given rig can be consistent enough to keep as is; a
      // refined one is refined further while matching improves. Wrong
      // focal lengths leave tracks only where the epipolar lines happen to
      // be right (near the principal point's row), so the keep test cannot
      // see them: asked to refine intrinsics, it always refines.
      RigRefinementOptions refinement = options.refinement;
      if (tested || refinement.refine_intrinsics)
        refinement.dense_keep_below_px = 0;
      // As many samples per depth pixel on coarser depths.
      refinement.dense_step_px = static_cast<int>(
          std::lround(refinement.dense_step_px * options.mvs.relative_scale /
                      mvs.relative_scale));
      Rig refined;
      bool by_features = false;
      timed(&out.rig_s, [&] {
        const Rig small = ResizedLike(out.rig, views.rig);
        Rig r = options.refinement_dense
                    ? RefineRigFromDepths(small, views.images, views.masks,
                                          current.raw_depth_m, refinement, &rep,
                                          calibration)
                    : RefineRig(small, views.images, views.masks, refinement,
                                &rep, calibration);
        // Too few tracks, and those there are say the rig is off (a good
        // rig on plain or small images also connects few pairs).
        if (options.refinement_dense && options.feature_fallback && !tested &&
            !rep.refined && rep.pairs < static_cast<int>(rig.cameras.size()) &&
            rep.epipolar_median_px >= options.refinement.dense_keep_below_px) {
          const RigRefinementReport dense = rep;
          if (RefineFromFeatures(small, views, refinement, options, calibration,
                                 &rep, &r)) {
            first = dense;  // the dense test's residual and suspects
            WarnOfSuspectCameras(out.rig, dense);
            tested = true;
            by_features = true;
          }
        }
        refined = ResizedLike(r, rig);
      });
      tracks_s += rep.tracks_s;
      adjust_s += rep.adjust_s;
      if (!tested) {
        first = rep;
        WarnOfSuspectCameras(out.rig, rep);
        tested = true;
      }
      if (!rep.refined) {
        say(fmt::format(
            "rig {} at {:.2f} x: {} view pairs connected by {} observations, "
            "epipolar median {:.2f} px",
            out.refined_rig_used ? "not refined further" : "kept",
            mvs.relative_scale, rep.pairs, rep.observations,
            rep.epipolar_median_px));
        break;
      }
      MvsResult again = match(refined, hull, mvs, &out.rig_s);
      const double share_again = ConsistentShare(again.stats);
      say(fmt::format(
          "refined rig (reprojection RMS {:.2f} -> {:.2f} px): {:.0f} % "
          "consistent at {:.2f} x, {}",
          rep.rms_before_px, rep.rms_after_px, 100 * share_again,
          mvs.relative_scale, share_again > share ? "kept" : "not kept"));
      if (share_again <= share) break;
      const bool gained_enough = share_again - share >= min_gain;
      out.feature_round |= by_features;
      // The report: the first round's residual before, the last one's
      // after, and how far the cameras moved from the given rig.
      out.refinement = rep;
      out.refinement.rms_before_px = first.rms_before_px;
      out.refinement.epipolar_median_px = first.epipolar_median_px;
      SetLargestChanges(rig, refined, &out.refinement);
      out.refined_rig_used = true;
      out.rig = refined;
      current = std::move(again);
      share = share_again;
      if (!gained_enough) break;
    }
  };
  if (share < options.refine_below_share) {
    say(fmt::format("{:.0f} % of the pixels consistent: testing the rig",
                    100 * share));
    // With one round allowed, it is the coarse-scale one.
    const bool polish = !test_is_full && options.refine_rounds > 1;
    refine(options.refine_rounds - polish, out.hull, test_mvs);
    if (out.refined_rig_used)
      out.hull = hull_of(out.rig, &out.hull_stats, &out.rig_s);
    if (!test_is_full) {
      current = match(out.rig, out.hull, options.mvs, &out.match_s);
      share = ConsistentShare(current.stats);
      say(fmt::format("the chosen rig at full scale: {:.0f} % consistent",
                      100 * share));
      if (polish && out.refined_rig_used)
        refine(options.full_scale_rounds, out.hull, options.mvs,
               options.full_scale_min_gain);
    } else if (out.refined_rig_used) {
      // The rounds matched inside the given rig's hull.
      current = match(out.rig, out.hull, options.mvs, &out.rig_s);
    }
  } else if (!test_is_full) {
    current = match(out.rig, out.hull, options.mvs, &out.match_s);
  }
  if (tested && !out.refined_rig_used) out.refinement = first;
  out.refinement.tracks_s = tracks_s;
  out.refinement.adjust_s = adjust_s;
  out.match = std::move(current);
  return out;
}

// Writes the matched depths and status maps, fuses the coarse mesh.
TriangleMesh FuseMatches(const HullMatches& hm, const fs::path& workdir,
                         const CoarseOptions& options, const BodyPrior* prior,
                         CoarseResult* result, nlohmann::json* info) {
  const MvsResult& match = hm.match;
  for (size_t i = 0; i < hm.rig.cameras.size(); ++i) {
    const std::string& name = hm.rig.cameras[i].name;
    WriteImageAtomic(workdir / "mvs" / "depth" / (name + ".tiff"),
                     match.depth_m[i]);
    WriteImageAtomic(workdir / "mvs" / "status" / (name + ".png"),
                     match.status[i]);
  }
  result->mvs = match.stats;
  const MvsStats& st = match.stats;
  (*info)["mvs"] = {
      {"matching_size", {match.cameras[0].width, match.cameras[0].height}},
      {"pixels", st.pixels},
      {"matched", st.matched},
      {"consistent", st.consistent},
      {"seconds",
       {{"bands", st.band_s}, {"match", st.match_s}, {"check", st.check_s}}}};
  if (options.progress)
    options.progress(fmt::format(
        "matched {:.0f} % of {} pixels, {:.0f} % consistent; meshing",
        100.0 * st.matched / std::max<int64_t>(1, st.pixels), st.pixels,
        100.0 * st.consistent / std::max<int64_t>(1, st.pixels)));
  const auto start = std::chrono::steady_clock::now();
  TriangleMesh completion;
  TriangleMesh mesh =
      CoarseFromMatches(hm.rig, match, hm.hull, options, &completion, prior);
  (*info)["mvs"]["completion_faces"] = completion.NumFaces();
  if (completion.NumFaces() > 0)
    WriteMesh(workdir / "mvs" / "completion.ply", completion);
  result->mesh_seconds = Seconds(start);
  return mesh;
}

}  // namespace

TriangleMesh CoarseFromMatches(const Rig& rig, const MvsResult& match,
                               const TriangleMesh& hull,
                               const CoarseOptions& options,
                               TriangleMesh* completion_part,
                               const BodyPrior* prior) {
  // Too few matches to build on (an untextured subject): the hull.
  if (match.stats.consistent <
      options.min_consistent_share * std::max<int64_t>(1, match.stats.pixels)) {
    LogWarning(
        "only {} of {} pixels matched consistently: the coarse mesh is the "
        "visual hull",
        match.stats.consistent, match.stats.pixels);
    if (completion_part) *completion_part = hull;
    return hull;
  }
  // Confidence 1 where consistent: the fusion drops nothing more.
  std::vector<cv::Mat> confidence;
  for (const cv::Mat& d : match.depth_m)
    confidence.push_back(cv::Mat(d.size(), CV_32F, cv::Scalar(1)));
  TriangleMesh completion = CompletionPart(hull, rig, match, options);
  if (prior && prior->fit.used)
    completion = BodyCompletion(completion, *prior, options.body);
  FuseOptions fuse = options.fuse;
  if (fuse.poisson_depth == 0)  // 8 at 1024 px: 8 mm cells suffice here
    fuse.poisson_depth = std::clamp(8 + static_cast<int>(std::lround(std::log2(
                                            match.cameras[0].width / 1024.0))),
                                    6, 10);
  if (completion_part) *completion_part = completion;
  TriangleMesh mesh = FuseViews(
      match.cameras, match.depth_m, confidence, match.images, completion, fuse,
      {}, nullptr, options.carve_with_raw ? &match.raw_depth_m : nullptr);
  ClampIntoHull(hull, &mesh);
  RepairManifold(&mesh);  // clamping can make faces degenerate
  return mesh;
}

namespace {

// How far each camera of `refined` moved from `given`, with the reprojection
// RMS of its observations.
nlohmann::json CameraChangesJson(const Rig& given, const Rig& refined,
                                 const RigRefinementReport& r) {
  nlohmann::json out = nlohmann::json::array();
  const std::vector<CameraChange> changes = CameraChanges(given, refined);
  for (size_t i = 0; i < given.cameras.size(); ++i) {
    const Camera &a = given.cameras[i], &b = refined.cameras[i];
    nlohmann::json c = {
        {"name", a.name},
        {"rotation_deg", changes[i].rotation_deg},
        {"center_mm", 1e3 * changes[i].center_m},
        {"focal_percent", 100 * changes[i].focal},
        {"principal_px",
         (b.K.block<2, 1>(0, 2) - a.K.block<2, 1>(0, 2)).norm()}};
    if (i < r.camera_rms_px.size()) c["rms_px"] = r.camera_rms_px[i];
    if (i < r.camera_observations.size())
      c["observations"] = r.camera_observations[i];
    out.push_back(c);
  }
  return out;
}

nlohmann::json RefinementJson(const RigRefinementReport& r) {
  return {{"refined", r.refined},
          {"pairs", r.pairs},
          {"observations", r.observations},
          {"inliers", r.inliers},
          {"rms_before_px", r.rms_before_px},
          {"rms_after_px", r.rms_after_px},
          {"epipolar_median_px", r.epipolar_median_px},
          {"max_rotation_deg", r.max_rotation_deg},
          {"max_center_m", r.max_center_m},
          {"max_focal_change", r.max_focal_change},
          {"tracks_s", r.tracks_s},
          {"adjust_s", r.adjust_s},
          {"camera_observations", r.camera_observations},
          {"suspect_cameras", r.suspect_cameras}};
}

}  // namespace

TriangleMesh RingCoarseMesh(const Capture& capture,
                            const CoarseOptions& options,
                            std::vector<cv::Mat>* unmatched) {
  const Rig rig = capture.UndistortedRig();
  Rig ring;
  std::vector<cv::Mat> masks, images;
  std::vector<int> ring_index;
  for (size_t i = 0; i < rig.cameras.size(); ++i)
    if (rig.cameras[i].name.rfind("extra", 0) != 0) {
      ring_index.push_back(static_cast<int>(i));
      ring.cameras.push_back(rig.cameras[i]);
      masks.push_back(capture.LoadMask(static_cast<int>(i)));
      if (options.method == CoarseMethod::kMvs)
        images.push_back(capture.LoadImage(static_cast<int>(i)));
    }
  if (options.method != CoarseMethod::kMvs)
    return VisualHull(ring, masks, options.hull);
  // The given rig, untested: the mesh is seen through the capture's cameras
  // (and generated captures have exact ones).
  CoarseOptions given = options;
  given.refine_rig = false;
  const HullMatches hm = MatchInHull(ring, images, masks, given);
  if (unmatched) {
    unmatched->assign(rig.cameras.size(), cv::Mat());
    for (size_t k = 0; k < ring_index.size(); ++k) {
      const Camera& c = rig.cameras[ring_index[k]];
      (*unmatched)[ring_index[k]] =
          UnmatchedMask(hm.match.status[k], cv::Size(c.width, c.height));
    }
  }
  if (!options.body.enabled)
    return CoarseFromMatches(hm.rig, hm.match, hm.hull, options);
  const BodyPrior prior = FitBodyPrior(hm.rig, masks, hm.match, hm.hull,
                                       options.body, options.progress);
  return CoarseFromMatches(hm.rig, hm.match, hm.hull, options, nullptr, &prior);
}

namespace {

// The coarse mesh's depth in every view, written with the mesh; Error when
// no camera sees it.
std::vector<cv::Mat> WriteCoarseDepths(const Rig& rig, const TriangleMesh& mesh,
                                       const fs::path& workdir,
                                       const CoarseOptions& options) {
  const int n = static_cast<int>(rig.cameras.size());
  const RayCaster caster(mesh);
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  std::vector<cv::Mat> depth(n);
  int seeing = 0;
  for (int i = 0; i < n; ++i) {
    depth[i] = caster.Render(rig.cameras[i], render).depth_m;
    if (cv::countNonZero(depth[i] > 0) > 0) {
      ++seeing;
    } else {
      LogWarning("camera '{}' does not see the coarse mesh",
                 rig.cameras[i].name);
    }
  }
  if (seeing == 0)
    Fail(
        "{}: no camera sees the coarse mesh (is it in the rig's world "
        "frame, in metres?)",
        options.coarse_mesh.empty() ? std::string("visual hull")
                                    : options.coarse_mesh);
  WriteMesh(workdir / "coarse.ply", mesh);
  for (int i = 0; i < n; ++i)
    WriteImageAtomic(CoarseDepthPath(workdir, rig.cameras[i].name), depth[i]);
  return depth;
}

// The ring neighbour pairs into `result` and `info`, and (unless
// options.write_pair_maps is off) their maps, with ground truth where the
// capture has it.
void WritePairMaps(const Capture& capture, const Rig& rig,
                   const std::vector<cv::Mat>& depth, const fs::path& workdir,
                   const CoarseOptions& options, CoarseResult* result_out,
                   nlohmann::json* info_out) {
  const int n = static_cast<int>(rig.cameras.size());
  CoarseResult& result = *result_out;
  nlohmann::json& info = *info_out;
  auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  const RingLayout layout = ComputeRingLayout(rig);
  result.pairs = NeighbourPairs(rig, layout);
  std::vector<cv::Mat> gt_depth(n);
  for (int i = 0; i < n; ++i)
    if (!capture.FindGtDepth(rig.cameras[i].name).empty())
      gt_depth[i] = capture.LoadGtDepth(i);
  info["pairs"] = nlohmann::json::array();
  for (const CameraPair& pair : result.pairs) {
    const std::string& m = rig.cameras[pair.m].name;
    const std::string& nb = rig.cameras[pair.n].name;
    info["pairs"].push_back(
        {{"m", m},
         {"n", nb},
         {"angle_deg", pair.angle_deg},
         {"baseline_m", pair.baseline_m},
         {"dir", fs::relative(PairDir(workdir, m, nb), workdir).string()}});
  }
  if (options.write_pair_maps) {
    say(fmt::format("maps of {} pairs", result.pairs.size()));
    // Pairs in parallel: the per-pixel loops inside then run serially.
    ParallelFor(static_cast<int64_t>(result.pairs.size()), [&](int64_t p) {
      const CameraPair& pair = result.pairs[p];
      const Camera& m = rig.cameras[pair.m];
      const Camera& nb = rig.cameras[pair.n];
      const fs::path dir = PairDir(workdir, m.name, nb.name);
      const PairMaps maps =
          ComputePairMaps(m, nb, depth[pair.m], options.beta_m);
      WriteVectorMap(dir, "flow", maps.flow);
      WriteVectorMap(dir, "epipolar", maps.epipolar);
      WriteImageAtomic(dir / "visible.png",
                       VisibilityMask(m, depth[pair.m], nb, depth[pair.n],
                                      options.visibility_tolerance_m));
      if (!gt_depth[pair.m].empty() && !gt_depth[pair.n].empty()) {
        const PairMaps gt =
            ComputePairMaps(m, nb, gt_depth[pair.m], options.beta_m);
        WriteVectorMap(dir, "gt_flow", gt.flow);
        WriteImageAtomic(
            dir / "gt_visible.png",
            VisibilityMask(m, gt_depth[pair.m], nb, gt_depth[pair.n],
                           options.visibility_tolerance_m));
      }
    });
  }
}

}  // namespace

CoarseResult RunCoarse(const Capture& capture, const fs::path& workdir,
                       const CoarseOptions& options) {
  options.Check();
  auto say = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  // Always from the given rig: a refined one from an earlier run is refined
  // again from scratch, not compounded.
  const Rig rig = capture.GivenUndistortedRig();
  rig.Check();
  const int n = static_cast<int>(rig.cameras.size());
  CoarseResult result;
  result.rig = rig;
  nlohmann::json info;
  // The markers go first (coarse.json, written last, and the refined rig,
  // written just before it): a stop midway leaves neither with stale maps.
  std::error_code ec;
  fs::remove(workdir / "coarse.json", ec);
  fs::remove(RefinedCamerasPath(workdir), ec);

  // Coarse mesh.
  auto start = std::chrono::steady_clock::now();
  info["method"] =
      options.coarse_mesh.empty() ? CoarseMethodName(options.method) : "given";
  if (!options.coarse_mesh.empty()) {
    result.mesh = ReadMesh(options.coarse_mesh);
    if (result.mesh.NumFaces() == 0)
      Fail("{}: coarse mesh has no faces", options.coarse_mesh);
    info["source"] = options.coarse_mesh;
    result.hull_seconds = Seconds(start);
  } else if (options.method == CoarseMethod::kHull) {
    result.mesh = BuildHull(capture, rig, options, &info);
    info["source"] = "visual hull";
    result.hull_seconds = Seconds(start);
  } else {
    std::vector<cv::Mat> images, masks;
    for (int i = 0; i < n; ++i) {
      images.push_back(capture.LoadImage(i));
      masks.push_back(capture.LoadMask(i));
    }
    const HullMatches hm = MatchInHull(rig, images, masks, options);
    info["voxel_m"] = hm.hull_stats.voxel_m;
    info["grid"] = {hm.hull_stats.nx, hm.hull_stats.ny, hm.hull_stats.nz};
    info["tolerance_px"] = options.hull.tolerance_px;
    info["allowed_disagreeing_views"] = options.hull.allowed_disagreeing_views;
    info["refine_rig"] = options.refine_rig;
    info["refine_intrinsics"] = options.refinement.refine_intrinsics;
    info["refine_match_scale"] = options.refine_match_scale;
    if (hm.refinement.pairs > 0 || hm.refinement.refined) {
      info["rig_refinement"] = RefinementJson(hm.refinement);
      info["rig_refinement"]["used"] = hm.refined_rig_used;
      info["rig_refinement"]["feature_round"] = hm.feature_round;
      info["rig_refinement"]["image_size"] = hm.refinement_size;
      info["rig_refinement"]["intrinsics"] =
          options.refinement.refine_intrinsics;
      if (hm.refined_rig_used) {
        info["rig_refinement"]["cameras"] =
            CameraChangesJson(rig, hm.rig, hm.refinement);
        result.rig = hm.rig;
      }
    }
    result.rig_refinement = hm.refinement;
    result.rig_seconds = hm.rig_s;
    result.hull_seconds = hm.hull_s;
    result.match_seconds = hm.match_s;
    WriteMesh(workdir / "hull.ply", hm.hull);
    if (options.body.enabled) {
      const auto body_start = std::chrono::steady_clock::now();
      result.body = FitBodyPrior(hm.rig, masks, hm.match, hm.hull, options.body,
                                 options.progress);
      WriteBodyPrior(workdir, result.body, options.body);
      result.body_seconds = Seconds(body_start);
      info["body_prior"] = {{"enabled", true},
                            {"used", result.body.fit.used},
                            {"seconds", result.body_seconds},
                            {"file", "body.json"}};
      if (!result.body.fit.used)
        info["body_prior"]["reason"] = result.body.fit.reason;
    } else {
      info["body_prior"] = {
          {"enabled", false}, {"used", false}, {"reason", "--no-body-prior"}};
    }
    result.mesh =
        FuseMatches(hm, workdir, options, &result.body, &result, &info);
    info["source"] = "multi-view matching in the visual hull";
  }

  // Coarse depth per view, then the pair maps.
  start = std::chrono::steady_clock::now();
  say(options.write_pair_maps ? "coarse depth and pair maps" : "coarse depth");
  const std::vector<cv::Mat> depth =
      WriteCoarseDepths(result.rig, result.mesh, workdir, options);
  WritePairMaps(capture, result.rig, depth, workdir, options, &result, &info);
  result.maps_seconds = Seconds(start);
  info["beta_m"] = options.beta_m;
  info["visibility_tolerance_m"] = options.visibility_tolerance_m;
  info["seconds"] = {
      {"rig", result.rig_seconds},        {"hull", result.hull_seconds},
      {"matching", result.match_seconds}, {"body", result.body_seconds},
      {"meshing", result.mesh_seconds},   {"maps", result.maps_seconds}};
  info["faces"] = result.mesh.NumFaces();
  // Which rig depth/ and pairs/ follow (a resume checks it).
  const bool refined = info.contains("rig_refinement") &&
                       info["rig_refinement"].value("used", false);
  info["depth_rig"] = refined ? "refined" : "given";
  if (refined) WriteCamerasJson(result.rig, RefinedCamerasPath(workdir));
  WriteFileAtomic(workdir / "coarse.json", info.dump(2) + "\n");
  return result;
}

}  // namespace diffustereo
