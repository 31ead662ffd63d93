// Depth + normals of a ~300k-triangle mesh for 8 cameras at 1024^2, and
// the topology check every written mesh goes through, on the same mesh.
#include <benchmark/benchmark.h>

#include "diffustereo/geometry/manifold.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {
namespace {

// Icosphere level 7 (327,680 triangles), 0.9 m radius at chest height:
// a person-sized silhouette in every view.
const TriangleMesh& BenchMesh() {
  static const TriangleMesh mesh = MakeIcosphere(7, 0.9, {0, 0.95, 0});
  return mesh;
}

Rig BenchRig() {
  RingRigOptions options;
  options.width = options.height = 1024;
  return MakeRingRig(options);
}

void BM_BuildBvh(benchmark::State& state) {
  for (auto _ : state) {
    RayCaster caster(BenchMesh());
    benchmark::DoNotOptimize(caster);
  }
  state.counters["triangles"] = BenchMesh().NumFaces();
}
BENCHMARK(BM_BuildBvh)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Render8Views1024(benchmark::State& state) {
  const RayCaster caster(BenchMesh());
  const Rig rig = BenchRig();
  RenderOptions options;
  options.ids = state.range(0) != 0;
  options.num_threads = NumThreads();
  for (auto _ : state) {
    for (const Camera& camera : rig.cameras) {
      RenderedView view = caster.Render(camera, options);
      benchmark::DoNotOptimize(view.depth_m.data);
    }
  }
  state.counters["Mrays/s"] =
      benchmark::Counter(8.0 * 1024 * 1024 * state.iterations() / 1e6,
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Render8Views1024)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Boundary, manifold and crossing checks (the crossings dominate).
void BM_AnalyzeTopology(benchmark::State& state) {
  for (auto _ : state) {
    const MeshTopology t = AnalyzeTopology(BenchMesh());
    benchmark::DoNotOptimize(t.self_intersections);
  }
  state.counters["triangles"] = BenchMesh().NumFaces();
}
BENCHMARK(BM_AnalyzeTopology)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace diffustereo

BENCHMARK_MAIN();
