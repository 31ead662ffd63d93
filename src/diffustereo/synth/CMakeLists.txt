add_library(ds_synth noise.cc appearance.cc person.cc mannequin.cc
            synth_capture.cc)
target_link_libraries(ds_synth
  PUBLIC ds_render ds_body ds_geometry
  PRIVATE ds_io nlohmann_json::nlohmann_json opencv_imgproc)

# Textured ring scenes for the matching tests.
if(NOT DIFFUSTEREO_FUZZ)
  add_library(ds_synth_testing STATIC test_scene.cc)
  target_link_libraries(ds_synth_testing PUBLIC ds_render ds_geometry
                        PRIVATE ds_synth)
endif()

ds_add_test(synth_test SOURCES synth_test.cc LIBS ds_synth ds_body_testing ds_io)
