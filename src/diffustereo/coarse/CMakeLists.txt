add_library(ds_coarse visual_hull.cc sgm.cc mvs.cc patch_alignment.cc rig_refinement.cc
  coarse_stage.cc body_prior.cc)
target_link_libraries(ds_coarse
  PUBLIC ds_geometry ds_io ds_fusion ds_body
  PRIVATE ds_render opencv_imgproc opencv_calib3d opencv_features2d
    Ceres::ceres
    nlohmann_json::nlohmann_json)

ds_add_test(coarse_test SOURCES visual_hull_test.cc sgm_test.cc mvs_test.cc patch_alignment_test.cc
            rig_refinement_test.cc coarse_stage_test.cc body_prior_test.cc
            LIBS ds_coarse ds_render ds_synth ds_synth_testing ds_body_testing ds_io ds_eval)
