// One generated person and one 8-view 1024^2 capture (generation +
// rendering + writing).
#include <benchmark/benchmark.h>

#include <filesystem>

#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"

namespace diffustereo {
namespace {

const BodyModel& Body() {
  static const BodyModel body = BodyModel::Load(DataDir() / "makehuman");
  return body;
}

void BM_GeneratePerson(benchmark::State& state) {
  uint64_t seed = 1000;
  for (auto _ : state) {
    Person person = GeneratePerson(Body(), seed++);
    benchmark::DoNotOptimize(person.mesh.vertices.data());
    state.counters["triangles"] = person.mesh.NumFaces();
  }
}
BENCHMARK(BM_GeneratePerson)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_SynthCapture8x1024(benchmark::State& state) {
  const auto dir = std::filesystem::temp_directory_path() / "ds_bench_synth";
  uint64_t seed = 1000;
  for (auto _ : state) {
    SynthOptions options;
    options.seed = seed++;
    SynthesizeCapture(&Body(), options, dir);
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_SynthCapture8x1024)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(3);

}  // namespace
}  // namespace diffustereo

BENCHMARK_MAIN();
