#include "diffustereo/eval/mesh_metrics.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "diffustereo/geometry/surface_sampling.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

void MeshEvalOptions::Check() const {
  if (samples < 1000 || samples > 50000000)
    Fail("eval-mesh: samples must be within 1000..5e7, got {}", samples);
}

nlohmann::json MeshMetrics::ToJson() const {
  return {{"chamfer_mm", chamfer_mm},   {"p2s_mm", p2s_mm},
          {"s2p_mm", s2p_mm},           {"within_1mm", within_1mm},
          {"within_2mm", within_2mm},   {"within_5mm", within_5mm},
          {"beyond_20mm", beyond_20mm}, {"samples", samples}};
}

MeshMetrics EvaluateMesh(const TriangleMesh& predicted,
                         const TriangleMesh& ground_truth,
                         const MeshEvalOptions& options) {
  options.Check();
  if (predicted.NumFaces() == 0) Fail("eval-mesh: predicted mesh has no faces");
  if (ground_truth.NumFaces() == 0)
    Fail("eval-mesh: ground-truth mesh has no faces");
  if (!(predicted.SurfaceArea() > 0) || !(ground_truth.SurfaceArea() > 0))
    Fail("eval-mesh: a mesh has zero surface area");
  const RayCaster gt(ground_truth), pred(predicted);
  const std::vector<double> to_gt =
      gt.Distances(SampleSurface(predicted, options.samples, options.seed));
  const std::vector<double> to_pred = pred.Distances(
      SampleSurface(ground_truth, options.samples, options.seed + 1));
  MeshMetrics m;
  m.samples = options.samples;
  int w1 = 0, w2 = 0, w5 = 0, b20 = 0;
  for (double d : to_gt) {
    b20 += d > 0.02;
    m.p2s_mm += 1000 * d;
    w1 += d < 0.001;
    w2 += d < 0.002;
    w5 += d < 0.005;
  }
  for (double d : to_pred) m.s2p_mm += 1000 * d;
  m.p2s_mm /= to_gt.size();
  m.s2p_mm /= to_pred.size();
  m.chamfer_mm = 0.5 * (m.p2s_mm + m.s2p_mm);
  m.within_1mm = 100.0 * w1 / to_gt.size();
  m.within_2mm = 100.0 * w2 / to_gt.size();
  m.within_5mm = 100.0 * w5 / to_gt.size();
  m.beyond_20mm = 100.0 * b20 / to_gt.size();
  return m;
}

TriangleMesh ColorByError(const TriangleMesh& predicted,
                          const TriangleMesh& ground_truth) {
  const std::vector<double> d =
      RayCaster(ground_truth).Distances(predicted.vertices);
  TriangleMesh out = predicted;
  out.vertex_colors.resize(predicted.NumVertices(), 3);
  // (distance m, RGB) stops of the ramp, linear in between.
  const double stops[4][4] = {{0.0, 0.1, 0.8, 0.2},
                              {0.005, 1.0, 0.9, 0.1},
                              {0.02, 0.9, 0.1, 0.1},
                              {0.04, 0.9, 0.1, 0.9}};
  for (int v = 0; v < predicted.NumVertices(); ++v) {
    int k = 0;
    while (k < 2 && d[v] > stops[k + 1][0]) ++k;
    const double a = std::clamp(
        (d[v] - stops[k][0]) / (stops[k + 1][0] - stops[k][0]), 0.0, 1.0);
    for (int c = 0; c < 3; ++c)
      out.vertex_colors(v, c) =
          (1 - a) * stops[k][c + 1] + a * stops[k + 1][c + 1];
  }
  return out;
}

EdgeCounts CountEdges(const TriangleMesh& mesh) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(3 * static_cast<size_t>(mesh.NumFaces()));
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.faces(f, k), b = mesh.faces(f, (k + 1) % 3);
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  EdgeCounts counts;
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    const size_t n = j - i;
    ++counts.edges;
    if (n % 2 == 1)
      ++counts.boundary;
    else if (n > 2)
      ++counts.non_manifold;
    i = j;
  }
  return counts;
}

}  // namespace diffustereo
