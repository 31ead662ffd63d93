add_library(ds_util file.cc threads.cc log.cc)
target_link_libraries(ds_util PUBLIC fmt::fmt PRIVATE OpenMP::OpenMP_CXX)

ds_add_test(util_test SOURCES file_test.cc threads_test.cc LIBS ds_util)
