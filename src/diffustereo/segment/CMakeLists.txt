add_library(ds_segment person_mask.cc capture_masks.cc)
target_link_libraries(ds_segment
  PUBLIC ds_io opencv_core
  PRIVATE opencv_imgproc)

ds_add_test(segment_test SOURCES person_mask_test.cc LIBS ds_segment ds_body_testing ds_render ds_synth ds_io)
