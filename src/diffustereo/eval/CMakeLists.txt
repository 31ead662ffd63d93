# Mesh metrics against ground truth (the stereo table is the stereo module's).
add_library(ds_eval mesh_metrics.cc rig_metrics.cc)
target_link_libraries(ds_eval PUBLIC ds_geometry nlohmann_json::nlohmann_json
                      PRIVATE ds_render)

ds_add_test(eval_test SOURCES mesh_metrics_test.cc rig_metrics_test.cc LIBS ds_eval ds_synth)
