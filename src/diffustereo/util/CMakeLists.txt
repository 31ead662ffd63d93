add_library(ds_util file.cc threads.cc log.cc data_dir.cc interrupt.cc)
target_link_libraries(ds_util PUBLIC fmt::fmt PRIVATE OpenMP::OpenMP_CXX)
target_compile_definitions(ds_util PRIVATE
  DIFFUSTEREO_DATA_DIR="${DIFFUSTEREO_DATA_DIR}"
  DIFFUSTEREO_MODELS_DIR="${CMAKE_SOURCE_DIR}/models")

ds_add_test(util_test SOURCES file_test.cc threads_test.cc interrupt_test.cc LIBS ds_util)
