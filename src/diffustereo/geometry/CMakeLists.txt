add_library(ds_geometry camera.cc rig.cc mesh.cc primitives.cc isosurface.cc pair_geometry.cc
            subdivision.cc manifold.cc point_grid.cc surface_sampling.cc
            image_sampling.cc winding_number.cc)
target_link_libraries(ds_geometry PUBLIC ds_util Eigen3::Eigen opencv_core
                      PRIVATE opencv_imgproc)
target_include_directories(ds_geometry PUBLIC ${OpenCV_INCLUDE_DIRS})

ds_add_test(geometry_test SOURCES camera_test.cc rig_test.cc mesh_test.cc
            subdivision_test.cc isosurface_test.cc pair_geometry_test.cc manifold_test.cc
            image_sampling_test.cc winding_number_test.cc LIBS ds_geometry)
