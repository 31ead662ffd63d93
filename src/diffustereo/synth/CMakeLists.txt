add_library(ds_synth noise.cc appearance.cc person.cc mannequin.cc
            synth_capture.cc)
target_link_libraries(ds_synth
  PUBLIC ds_render ds_body ds_geometry
  PRIVATE ds_io nlohmann_json::nlohmann_json opencv_imgproc)

ds_add_test(synth_test SOURCES synth_test.cc LIBS ds_synth ds_io)
