
add_library(ds_fusion components.cc fusion.cc nonrigid_icp.cc poisson.cc)
target_link_libraries(ds_fusion
  PUBLIC ds_geometry opencv_core
  PRIVATE ds_render ds_io Open3D::Open3D opencv_imgproc OpenMP::OpenMP_CXX)

ds_add_test(fusion_test SOURCES components_test.cc fusion_test.cc LIBS ds_fusion ds_render ds_eval)
ds_add_test(watertight_test SOURCES watertight_test.cc LIBS ds_fusion ds_render Open3D::Open3D)
