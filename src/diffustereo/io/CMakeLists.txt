add_library(ds_io npy.cc image.cc float_tiff.cc capture.cc capture_info.cc colmap.cc diffustereo_layout.cc
            mesh_io.cc ply_io.cc obj_io.cc assimp_io.cc)
target_link_libraries(ds_io
  PUBLIC ds_geometry opencv_core nlohmann_json::nlohmann_json
  PRIVATE opencv_imgcodecs opencv_imgproc opencv_calib3d
          assimp::assimp TIFF::TIFF)

ds_add_test(io_test SOURCES npy_test.cc capture_test.cc capture_info_test.cc colmap_test.cc
            diffustereo_layout_test.cc mesh_io_test.cc ply_io_test.cc obj_io_test.cc
            assimp_io_test.cc image_test.cc LIBS ds_io)
