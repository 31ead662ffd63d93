add_library(ds_render ray_caster.cc capture_writer.cc)
target_link_libraries(ds_render PUBLIC ds_geometry PRIVATE ds_io embree OpenMP::OpenMP_CXX)

ds_add_test(render_test SOURCES ray_caster_test.cc LIBS ds_render)
