add_library(ds_pipeline reconstruct.cc report.cc sequence_report.cc batch.cc)
target_link_libraries(ds_pipeline
  PUBLIC ds_fusion ds_coarse ds_eval ds_io ds_segment ds_texture nlohmann_json::nlohmann_json
  PRIVATE ds_stereo ds_render opencv_imgproc)

ds_add_test(report_test SOURCES report_test.cc LIBS ds_pipeline ds_body_testing ds_synth ds_render)
ds_add_test(reconstruct_test SOURCES reconstruct_test.cc LIBS ds_pipeline ds_body_testing ds_synth ds_io)
