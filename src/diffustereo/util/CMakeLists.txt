add_library(ds_util file.cc threads.cc log.cc data_dir.cc interrupt.cc)
target_link_libraries(ds_util PUBLIC fmt::fmt PRIVATE OpenMP::OpenMP_CXX)
target_compile_definitions(ds_util PRIVATE
  DIFFUSTEREO_DATA_DIR="${DIFFUSTEREO_DATA_DIR}"
  DIFFUSTEREO_MODELS_DIR="${CMAKE_SOURCE_DIR}/models")

# Test helpers (scratch directories, error capture), linked into every test.
if(NOT DIFFUSTEREO_FUZZ)
  add_library(ds_util_testing STATIC testing.cc)
  target_link_libraries(ds_util_testing PUBLIC ds_util GTest::gtest)
endif()

ds_add_test(util_test SOURCES file_test.cc threads_test.cc interrupt_test.cc LIBS ds_util)
