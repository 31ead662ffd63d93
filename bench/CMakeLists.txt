# Benchmarks (Google Benchmark): not part of ctest. Run build/bin/bench_*.
include_directories(${CMAKE_SOURCE_DIR}/src)

add_executable(bench_ray_caster ray_caster_benchmark.cc)
target_link_libraries(bench_ray_caster PRIVATE ds_render benchmark::benchmark)

add_executable(bench_synth synth_benchmark.cc)
target_link_libraries(bench_synth PRIVATE ds_synth benchmark::benchmark)

add_executable(bench_coarse coarse_benchmark.cc)
target_link_libraries(bench_coarse PRIVATE ds_coarse ds_synth ds_render opencv_video
  benchmark::benchmark)

add_executable(bench_stereo stereo_benchmark.cc)
target_link_libraries(bench_stereo PRIVATE ds_stereo ds_coarse ds_synth benchmark::benchmark)
