find_package(TinyGLTF REQUIRED)

add_library(ds_texture view_selection.cc atlas.cc seam_leveling.cc
            texture_mesh.cc glb_writer.cc decimate.cc texture_eval.cc
            texture_stage.cc)
target_link_libraries(ds_texture
  PUBLIC ds_geometry ds_io opencv_core
  PRIVATE ds_fusion ds_render opencv_imgproc opencv_imgcodecs Open3D::Open3D
          TinyGLTF::TinyGLTF OpenMP::OpenMP_CXX)

ds_add_test(texture_test SOURCES view_selection_test.cc texture_mesh_test.cc
            LIBS ds_texture ds_render ds_io opencv_imgproc)
ds_add_test(texture_open3d_test SOURCES open3d_load_test.cc
            LIBS ds_texture Open3D::Open3D)
