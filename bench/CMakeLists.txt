# Benchmarks (Google Benchmark): not part of ctest.
add_executable(bench_ray_caster ray_caster_benchmark.cc)
target_link_libraries(bench_ray_caster PRIVATE ds_render ds_io benchmark::benchmark)
target_include_directories(bench_ray_caster PRIVATE ${CMAKE_SOURCE_DIR}/src)
