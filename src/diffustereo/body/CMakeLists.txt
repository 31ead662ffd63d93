add_library(ds_body body_model.cc macros.cc body_pose.cc body_fit.cc
            clothed_body.cc body_io.cc)
target_link_libraries(ds_body
  PUBLIC ds_geometry opencv_core nlohmann_json::nlohmann_json
  PRIVATE ds_io ds_render opencv_imgproc)

# The bundled body for the tests.
if(NOT DIFFUSTEREO_FUZZ)
  add_library(ds_body_testing STATIC test_body.cc)
  target_link_libraries(ds_body_testing PUBLIC ds_body)
  target_compile_definitions(ds_body_testing PRIVATE
    DIFFUSTEREO_TEST_DATA_DIR="${DIFFUSTEREO_DATA_DIR}")
endif()

ds_add_test(body_test SOURCES body_test.cc LIBS ds_body ds_body_testing ds_render ds_io)
