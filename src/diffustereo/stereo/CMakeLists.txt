# The model file format, without torch (the fuzz build uses it alone).
add_library(ds_model_file model_file.cc)
target_link_libraries(ds_model_file PUBLIC ds_util nlohmann_json::nlohmann_json)
ds_add_test(model_file_test SOURCES model_file_test.cc LIBS ds_model_file)
if(DIFFUSTEREO_FUZZ)
  return()
endif()

# The only module that includes torch (model_impl.h, in its .cc files only).
find_package(Torch REQUIRED)
add_library(ds_stereo schedule.cc stereo_method.cc pair_data.cc classical.cc
            model.cc inference.cc trainer.cc training.cc distributed.cc
            stereo_stage.cc photo_gate.cc stereo_eval.cc)
target_link_libraries(ds_stereo
  PUBLIC ds_geometry ds_io ds_model_file ds_coarse nlohmann_json::nlohmann_json opencv_core
  PRIVATE ds_synth ds_render ${TORCH_LIBRARIES} opencv_imgproc)
target_compile_options(ds_stereo PRIVATE -Wno-unused-parameter)

ds_add_test(stereo_test SOURCES schedule_test.cc stereo_test.cc stereo_eval_test.cc
            LIBS ds_stereo ds_synth ds_synth_testing ds_body_testing ds_coarse ds_render ds_io)
