// The stages' option structs as Python classes: every field readable and
// writable by its C++ name, enums as their CLI strings, check() where the
// struct has Check(). The pure-Python layer adds keyword construction,
// repr and to_dict() from each class's _fields.
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <string>
#include <vector>

#include "diffustereo/coarse/coarse_stage.h"
#include "diffustereo/pipeline/reconstruct.h"
#include "diffustereo/python/bindings.h"
#include "diffustereo/stereo/stereo_eval.h"
#include "diffustereo/stereo/stereo_stage.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"

namespace diffustereo::python {

namespace {

// One options class; registers its field names in _fields when done.
template <typename T>
class OptionsClass {
 public:
  OptionsClass(py::module_& m, const char* name, const char* doc)
      : cls_(m, name, doc) {
    cls_.def(py::init<>())
        .def("copy", [](const T& o) { return o; })
        .def("__copy__", [](const T& o) { return o; })
        .def("__deepcopy__", [](const T& o, const py::dict&) { return o; });
  }
  ~OptionsClass() { cls_.attr("_fields") = py::tuple(py::cast(fields_)); }

  template <typename F>
  OptionsClass& Field(const char* name, F T::*member) {
    cls_.def_readwrite(name, member);
    fields_.emplace_back(name);
    return *this;
  }
  template <typename Get, typename Set>
  OptionsClass& Property(const char* name, Get get, Set set) {
    cls_.def_property(name, get, set);
    fields_.emplace_back(name);
    return *this;
  }
  OptionsClass& Check() {
    cls_.def(
        "check", [](const T& o) { o.Check(); },
        "Raises ValueError naming the first invalid option.");
    return *this;
  }

 private:
  py::class_<T> cls_;
  std::vector<std::string> fields_;
};

const char* BackdropName(Backdrop b) {
  switch (b) {
    case Backdrop::kRandom:
      return "random";
    case Backdrop::kGreen:
      return "green";
    default:
      return "plain";
  }
}

Backdrop ParseBackdrop(const std::string& name) {
  if (name == "plain") return Backdrop::kPlain;
  if (name == "random") return Backdrop::kRandom;
  if (name == "green") return Backdrop::kGreen;
  Fail("backdrop must be 'plain', 'random' or 'green', got '{}'", name);
}

void BindLowLevel(py::module_& m) {
  OptionsClass<VisualHullOptions>(m, "VisualHullOptions",
                                  "Visual hull carving.")
      .Field("voxel_m", &VisualHullOptions::voxel_m)
      .Field("voxel_footprints", &VisualHullOptions::voxel_footprints)
      .Field("tolerance_px", &VisualHullOptions::tolerance_px)
      .Field("allowed_disagreeing_views",
             &VisualHullOptions::allowed_disagreeing_views)
      .Field("smoothing_iterations", &VisualHullOptions::smoothing_iterations)
      .Field("num_threads", &VisualHullOptions::num_threads)
      .Check();
  OptionsClass<SgmOptions>(m, "SgmOptions", "Semi-global matching smoothness.")
      .Field("paths", &SgmOptions::paths)
      .Field("p1", &SgmOptions::p1)
      .Field("p2", &SgmOptions::p2)
      .Field("edge_intensity", &SgmOptions::edge_intensity)
      .Check();
  OptionsClass<MvsOptions>(m, "MvsOptions", "Multi-view matching (ZNCC + SGM).")
      .Field("scale", &MvsOptions::scale)
      .Field("window_radius", &MvsOptions::window_radius)
      .Field("label_step_px", &MvsOptions::label_step_px)
      .Field("max_labels", &MvsOptions::max_labels)
      .Field("front_margin_m", &MvsOptions::front_margin_m)
      .Field("max_band_m", &MvsOptions::max_band_m)
      .Field("min_texture", &MvsOptions::min_texture)
      .Field("max_match_cost", &MvsOptions::max_match_cost)
      .Field("sgm", &MvsOptions::sgm)
      .Field("speckle_px", &MvsOptions::speckle_px)
      .Field("speckle_range_m", &MvsOptions::speckle_range_m)
      .Field("neighbours", &MvsOptions::neighbours)
      .Field("consistency_m", &MvsOptions::consistency_m)
      .Field("consistency_neighbours", &MvsOptions::consistency_neighbours)
      .Field("consistency_views", &MvsOptions::consistency_views)
      .Field("num_threads", &MvsOptions::num_threads)
      .Check();
  OptionsClass<RigRefinementOptions>(m, "RigRefinementOptions",
                                     "Refinement of the rig from the images.")
      .Field("max_features", &RigRefinementOptions::max_features)
      .Field("ratio", &RigRefinementOptions::ratio)
      .Field("max_epipolar_px", &RigRefinementOptions::max_epipolar_px)
      .Field("neighbours", &RigRefinementOptions::neighbours)
      .Field("huber_px", &RigRefinementOptions::huber_px)
      .Field("prior_rotation_deg", &RigRefinementOptions::prior_rotation_deg)
      .Field("prior_center_m", &RigRefinementOptions::prior_center_m)
      .Field("refine_intrinsics", &RigRefinementOptions::refine_intrinsics)
      .Field("prior_focal", &RigRefinementOptions::prior_focal)
      .Field("prior_principal_px", &RigRefinementOptions::prior_principal_px)
      .Field("min_matches", &RigRefinementOptions::min_matches)
      .Field("keep_below_px", &RigRefinementOptions::keep_below_px)
      .Field("dense_keep_below_px", &RigRefinementOptions::dense_keep_below_px)
      .Field("num_threads", &RigRefinementOptions::num_threads)
      .Field("dense_step_px", &RigRefinementOptions::dense_step_px)
      .Field("dense_check_sparser", &RigRefinementOptions::dense_check_sparser)
      .Field("dense_neighbours", &RigRefinementOptions::dense_neighbours)
      .Field("patch_px", &RigRefinementOptions::patch_px)
      .Field("min_correlation", &RigRefinementOptions::min_correlation)
      .Field("max_shift_px", &RigRefinementOptions::max_shift_px)
      .Field("visibility_m", &RigRefinementOptions::visibility_m)
      .Field("relief_warp", &RigRefinementOptions::relief_warp)
      .Field("relief_smoothing_px", &RigRefinementOptions::relief_smoothing_px)
      .Check();
  OptionsClass<BodyFitOptions>(m, "BodyFitOptions", "The body model fit.")
      .Field("max_points", &BodyFitOptions::max_points)
      .Field("silhouette_samples", &BodyFitOptions::silhouette_samples)
      .Field("mask_size_px", &BodyFitOptions::mask_size_px)
      .Field("yaw_starts", &BodyFitOptions::yaw_starts)
      .Field("inside_sigma_m", &BodyFitOptions::inside_sigma_m)
      .Field("outside_sigma_m", &BodyFitOptions::outside_sigma_m)
      .Field("outside_weight", &BodyFitOptions::outside_weight)
      .Field("max_distance_m", &BodyFitOptions::max_distance_m)
      .Field("silhouette_sigma_px", &BodyFitOptions::silhouette_sigma_px)
      .Field("silhouette_weight", &BodyFitOptions::silhouette_weight)
      .Field("contour_samples", &BodyFitOptions::contour_samples)
      .Field("coverage_sigma_px", &BodyFitOptions::coverage_sigma_px)
      .Field("coverage_weight", &BodyFitOptions::coverage_weight)
      .Field("sole_m", &BodyFitOptions::sole_m)
      .Field("floor_weight", &BodyFitOptions::floor_weight)
      .Field("pose_prior_weight", &BodyFitOptions::pose_prior_weight)
      .Field("shape_prior_weight", &BodyFitOptions::shape_prior_weight)
      .Field("max_outside_share", &BodyFitOptions::max_outside_share)
      .Field("max_median_distance_m", &BodyFitOptions::max_median_distance_m)
      .Field("min_near_share", &BodyFitOptions::min_near_share)
      .Field("max_self_penetration_share",
             &BodyFitOptions::max_self_penetration_share)
      .Field("num_threads", &BodyFitOptions::num_threads)
      .Check();
  OptionsClass<ClothedBodyOptions>(m, "ClothedBodyOptions",
                                   "The clothed body: offsets of the fit.")
      .Field("subdivisions", &ClothedBodyOptions::subdivisions)
      .Field("search_m", &ClothedBodyOptions::search_m)
      .Field("min_offset_m", &ClothedBodyOptions::min_offset_m)
      .Field("max_offset_m", &ClothedBodyOptions::max_offset_m)
      .Field("smoothness", &ClothedBodyOptions::smoothness)
      .Check();
  OptionsClass<BodyPriorOptions>(m, "BodyPriorOptions",
                                 "The body prior of the coarse stage.")
      .Field("enabled", &BodyPriorOptions::enabled)
      .Field("model_dir", &BodyPriorOptions::model_dir)
      .Field("given_body", &BodyPriorOptions::given_body)
      .Field("fit", &BodyPriorOptions::fit)
      .Field("clothed", &BodyPriorOptions::clothed)
      .Field("gap_m", &BodyPriorOptions::gap_m)
      .Field("hull_beyond_body_m", &BodyPriorOptions::hull_beyond_body_m)
      .Check();
  OptionsClass<DepthPointsOptions>(m, "DepthPointsOptions",
                                   "Depth maps to oriented points.")
      .Field("erode_px", &DepthPointsOptions::erode_px)
      .Field("min_confidence", &DepthPointsOptions::min_confidence)
      .Field("max_depth_jump_px", &DepthPointsOptions::max_depth_jump_px)
      .Check();
  OptionsClass<NonRigidIcpOptions>(m, "NonRigidIcpOptions",
                                   "Non-rigid ICP between the views.")
      .Field("node_spacing_px", &NonRigidIcpOptions::node_spacing_px)
      .Field("sample_stride_px", &NonRigidIcpOptions::sample_stride_px)
      .Field("radius_start_px", &NonRigidIcpOptions::radius_start_px)
      .Field("radius_end_px", &NonRigidIcpOptions::radius_end_px)
      .Field("max_radius_m", &NonRigidIcpOptions::max_radius_m)
      .Field("min_normal_cos", &NonRigidIcpOptions::min_normal_cos)
      .Field("smoothness", &NonRigidIcpOptions::smoothness)
      .Field("coarse_weight", &NonRigidIcpOptions::coarse_weight)
      .Field("damping", &NonRigidIcpOptions::damping)
      .Field("iterations", &NonRigidIcpOptions::iterations)
      .Field("tolerance_m", &NonRigidIcpOptions::tolerance_m)
      .Check();
  OptionsClass<FuseOptions>(m, "FuseOptions",
                            "Fusion: points, non-rigid ICP, screened Poisson.")
      .Field("points", &FuseOptions::points)
      .Field("icp", &FuseOptions::icp)
      .Field("icp_options", &FuseOptions::icp_options)
      .Field("completion_radius_m", &FuseOptions::completion_radius_m)
      .Field("free_space_margin_m", &FuseOptions::free_space_margin_m)
      .Field("voxel_m", &FuseOptions::voxel_m)
      .Field("coarse_samples", &FuseOptions::coarse_samples)
      .Field("poisson_depth", &FuseOptions::poisson_depth)
      .Field("poisson_scale", &FuseOptions::poisson_scale)
      .Field("trim_distance_m", &FuseOptions::trim_distance_m)
      .Field("remove_hidden_components", &FuseOptions::remove_hidden_components)
      .Field("stray_share", &FuseOptions::stray_share)
      .Field("stray_distance_m", &FuseOptions::stray_distance_m)
      .Check();
  OptionsClass<PhotoGateOptions>(m, "PhotoGateOptions",
                                 "Which refined pixels the images confirm.")
      .Field("window_radius", &PhotoGateOptions::window_radius)
      .Field("margin", &PhotoGateOptions::margin)
      .Field("min_zncc", &PhotoGateOptions::min_zncc)
      .Field("min_texture", &PhotoGateOptions::min_texture)
      .Field("min_residual_px", &PhotoGateOptions::min_residual_px)
      .Check();
  OptionsClass<InferenceOptions>(m, "InferenceOptions",
                                 "The reverse diffusion process.")
      .Field("steps", &InferenceOptions::steps)
      .Field("tile", &InferenceOptions::tile)
      .Field("num_threads", &InferenceOptions::num_threads)
      .Field("seed", &InferenceOptions::seed)
      .Field("deterministic", &InferenceOptions::deterministic)
      .Field("min_confidence", &InferenceOptions::min_confidence);
  OptionsClass<ClassicalOptions>(m, "ClassicalOptions",
                                 "The classical (matching) stereo.")
      .Field("band_m", &ClassicalOptions::band_m)
      .Field("matcher", &ClassicalOptions::matcher)
      .Field("coarse_side_px", &ClassicalOptions::coarse_side_px)
      .Field("fine_band_m", &ClassicalOptions::fine_band_m)
      .Field("fine_window_radius", &ClassicalOptions::fine_window_radius)
      .Check();
  OptionsClass<MeshEvalOptions>(m, "MeshEvalOptions",
                                "Mesh metrics against ground truth.")
      .Field("samples", &MeshEvalOptions::samples)
      .Field("seed", &MeshEvalOptions::seed)
      .Check();
}

void BindStageOptions(py::module_& m) {
  OptionsClass<CoarseOptions>(m, "CoarseOptions", "The coarse stage.")
      .Property(
          "method",
          [](const CoarseOptions& o) { return CoarseMethodName(o.method); },
          [](CoarseOptions& o, const std::string& s) {
            o.method = ParseCoarseMethod(s);
          })
      .Field("hull", &CoarseOptions::hull)
      .Field("mvs", &CoarseOptions::mvs)
      .Field("refine_rig", &CoarseOptions::refine_rig)
      .Field("refine_below_share", &CoarseOptions::refine_below_share)
      .Field("refine_match_scale", &CoarseOptions::refine_match_scale)
      .Field("refinement_side_px", &CoarseOptions::refinement_side_px)
      .Field("refinement", &CoarseOptions::refinement)
      .Field("refinement_dense", &CoarseOptions::refinement_dense)
      .Field("refine_rounds", &CoarseOptions::refine_rounds)
      .Field("feature_fallback", &CoarseOptions::feature_fallback)
      .Field("feature_epipolar_px", &CoarseOptions::feature_epipolar_px)
      .Field("full_scale_rounds", &CoarseOptions::full_scale_rounds)
      .Field("full_scale_min_gain", &CoarseOptions::full_scale_min_gain)
      .Field("body", &CoarseOptions::body)
      .Field("fuse", &CoarseOptions::fuse)
      .Field("carve_with_raw", &CoarseOptions::carve_with_raw)
      .Field("completion_hole_m", &CoarseOptions::completion_hole_m)
      .Field("min_consistent_share", &CoarseOptions::min_consistent_share)
      .Field("completion_min_views", &CoarseOptions::completion_min_views)
      .Field("completion_min_cos", &CoarseOptions::completion_min_cos)
      .Field("coarse_mesh", &CoarseOptions::coarse_mesh)
      .Field("beta_m", &CoarseOptions::beta_m)
      .Field("visibility_tolerance_m", &CoarseOptions::visibility_tolerance_m)
      .Field("write_pair_maps", &CoarseOptions::write_pair_maps)
      .Check();
  OptionsClass<StereoStageOptions>(m, "StereoOptions", "The stereo stage.")
      .Property(
          "method",
          [](const StereoStageOptions& o) {
            return StereoMethodName(o.method);
          },
          [](StereoStageOptions& o, const std::string& s) {
            o.method = ParseStereoMethod(s);
          })
      .Field("model_path", &StereoStageOptions::model_path)
      .Field("inference", &StereoStageOptions::inference)
      .Field("classical", &StereoStageOptions::classical)
      .Field("photo_gate", &StereoStageOptions::photo_gate)
      .Field("gate", &StereoStageOptions::gate)
      .Field("costnet_keeps_classical",
             &StereoStageOptions::costnet_keeps_classical)
      .Field("agreement_m", &StereoStageOptions::agreement_m)
      .Field("agreement_scale_m", &StereoStageOptions::agreement_scale_m)
      .Field("seen_tolerance_m", &StereoStageOptions::seen_tolerance_m)
      .Field("views", &StereoStageOptions::views)
      .Field("resume", &StereoStageOptions::resume)
      .Check();
  OptionsClass<ReconstructOptions>(m, "ReconstructOptions",
                                   "The whole method (reconstruct).")
      .Property(
          "method",
          [](const ReconstructOptions& o) {
            return StereoMethodName(o.method);
          },
          [](ReconstructOptions& o, const std::string& s) {
            o.method = ParseStereoMethod(s);
          })
      .Field("model_path", &ReconstructOptions::model_path)
      .Field("steps", &ReconstructOptions::steps)
      .Field("min_confidence", &ReconstructOptions::min_confidence)
      .Field("photo_gate", &ReconstructOptions::photo_gate)
      .Field("gate", &ReconstructOptions::gate)
      .Field("coarse_mesh", &ReconstructOptions::coarse_mesh)
      .Property(
          "coarse_method",
          [](const ReconstructOptions& o) {
            return CoarseMethodName(o.coarse_method);
          },
          [](ReconstructOptions& o, const std::string& s) {
            o.coarse_method = ParseCoarseMethod(s);
          })
      .Field("body_prior", &ReconstructOptions::body_prior)
      .Field("refine_rig", &ReconstructOptions::refine_rig)
      .Field("refine_intrinsics", &ReconstructOptions::refine_intrinsics)
      .Field("force", &ReconstructOptions::force)
      .Field("report", &ReconstructOptions::report)
      .Field("fuse", &ReconstructOptions::fuse)
      .Field("hull", &ReconstructOptions::hull)
      .Field("eval", &ReconstructOptions::eval)
      .Property(
          "background_dir",
          [](const ReconstructOptions& o) { return o.masks.background_dir; },
          [](ReconstructOptions& o, const std::filesystem::path& p) {
            o.masks.background_dir = p;
          })
      .Property(
          "chroma", [](const ReconstructOptions& o) { return o.masks.chroma; },
          [](ReconstructOptions& o, bool chroma) { o.masks.chroma = chroma; })
      .Field("num_threads", &ReconstructOptions::num_threads)
      .Check();
  OptionsClass<PersonOptions>(m, "PersonOptions", "A generated person.")
      .Field("subdivisions", &PersonOptions::subdivisions)
      .Field("min_height_m", &PersonOptions::min_height_m)
      .Field("max_height_m", &PersonOptions::max_height_m)
      .Field("clothes", &PersonOptions::clothes)
      .Field("pose", &PersonOptions::pose)
      .Field("pose_key", &PersonOptions::pose_key)
      .Field("pose_blend", &PersonOptions::pose_blend)
      .Check();
  OptionsClass<MannequinOptions>(m, "MannequinOptions", "A mannequin.")
      .Field("height_m", &MannequinOptions::height_m)
      .Field("voxel_m", &MannequinOptions::voxel_m)
      .Field("skirt", &MannequinOptions::skirt)
      .Check();
  OptionsClass<SynthOptions>(m, "SynthOptions", "A synthetic capture.")
      .Field("seed", &SynthOptions::seed)
      .Field("views", &SynthOptions::views)
      .Field("resolution", &SynthOptions::resolution)
      .Field("extra_angles_deg", &SynthOptions::extra_angles_deg)
      .Field("mesh_path", &SynthOptions::mesh_path)
      .Field("center_mesh", &SynthOptions::center_mesh)
      .Field("scale_to_height_m", &SynthOptions::scale_to_height_m)
      .Field("mannequin", &SynthOptions::mannequin)
      .Field("mannequin_options", &SynthOptions::mannequin_options)
      .Field("calib_noise_mm", &SynthOptions::calib_noise_mm)
      .Field("calib_noise_deg", &SynthOptions::calib_noise_deg)
      .Field("focal_noise_percent", &SynthOptions::focal_noise_percent)
      .Field("jitter_mm", &SynthOptions::jitter_mm)
      .Field("jitter_deg", &SynthOptions::jitter_deg)
      .Field("supersample", &SynthOptions::supersample)
      .Field("noise_sigma", &SynthOptions::noise_sigma)
      .Field("blur_sigma_px", &SynthOptions::blur_sigma_px)
      .Property(
          "backdrop",
          [](const SynthOptions& o) { return BackdropName(o.backdrop); },
          [](SynthOptions& o, const std::string& s) {
            o.backdrop = ParseBackdrop(s);
          })
      .Field("specular", &SynthOptions::specular)
      .Field("person", &SynthOptions::person)
      .Check();
  OptionsClass<StereoEvalOptions>(m, "StereoEvalOptions",
                                  "The stereo evaluation table.")
      .Field("data", &StereoEvalOptions::data)
      .Field("methods", &StereoEvalOptions::methods)
      .Field("models", &StereoEvalOptions::models)
      .Field("inference", &StereoEvalOptions::inference)
      .Field("hull_voxel_m", &StereoEvalOptions::hull_voxel_m)
      .Field("coarse_matching", &StereoEvalOptions::coarse_matching)
      .Field("reference", &StereoEvalOptions::reference);
}

}  // namespace

void BindOptions(py::module_& m) {
  BindLowLevel(m);
  BindStageOptions(m);
}

}  // namespace diffustereo::python
