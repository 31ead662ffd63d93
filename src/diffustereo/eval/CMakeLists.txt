# Mesh metrics sit low (fusion and the coarse stage sample surfaces); the
# stereo table needs the stereo module.
add_library(ds_mesh_eval mesh_metrics.cc)
target_link_libraries(ds_mesh_eval PUBLIC ds_geometry PRIVATE ds_render)

add_library(ds_eval stereo_eval.cc)
target_link_libraries(ds_eval PUBLIC ds_mesh_eval ds_geometry ds_stereo nlohmann_json::nlohmann_json
                      PRIVATE ds_render ds_coarse ds_io)

ds_add_test(eval_test SOURCES mesh_metrics_test.cc stereo_eval_test.cc
            LIBS ds_eval ds_synth)
