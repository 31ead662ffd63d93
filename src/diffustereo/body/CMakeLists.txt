add_library(ds_body body_model.cc macros.cc body_pose.cc body_fit.cc
            clothed_body.cc body_io.cc)
target_link_libraries(ds_body
  PUBLIC ds_geometry opencv_core nlohmann_json::nlohmann_json
  PRIVATE ds_io ds_render opencv_imgproc)

ds_add_test(body_test SOURCES body_test.cc LIBS ds_body ds_render ds_io)
