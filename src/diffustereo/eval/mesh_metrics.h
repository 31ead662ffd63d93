// Mesh accuracy against ground truth (docs/cli.md#eval-mesh): points sampled
// uniformly on both surfaces, point-to-surface distances.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct MeshEvalOptions {
  int samples = 200000;  // per surface (>= 100 k for the protocol)
  uint64_t seed = 0;
  void Check() const;
};

struct MeshMetrics {
  double p2s_mm = 0;      // mean distance, predicted samples -> GT surface
  double s2p_mm = 0;      // mean distance, GT samples -> predicted surface
  double chamfer_mm = 0;  // (p2s + s2p) / 2
  double within_1mm = 0;  // % of predicted samples within 1 mm of GT
  double within_2mm = 0;
  double within_5mm = 0;
  // % of predicted samples (= of its area) further than 20 mm: phantom
  // volume a visual hull keeps.
  double beyond_20mm = 0;
  int samples = 0;
  nlohmann::json ToJson() const;
};

// Edges by how many faces they bound: a closed (watertight) mesh has no
// edge with an odd count; 4 or more is non-manifold.
struct EdgeCounts {
  int edges = 0;
  int boundary = 0;      // odd count (1, 3, ...)
  int non_manifold = 0;  // even count > 2
};
EdgeCounts CountEdges(const TriangleMesh& mesh);

// Throws Error if either mesh has no faces or no area.
MeshMetrics EvaluateMesh(const TriangleMesh& predicted,
                         const TriangleMesh& ground_truth,
                         const MeshEvalOptions& options = {});

// `predicted` with every vertex coloured by its distance to the ground
// truth: green at 0, yellow at 5 mm, red at 20 mm, magenta from 40 mm.
TriangleMesh ColorByError(const TriangleMesh& predicted,
                          const TriangleMesh& ground_truth);

}  // namespace diffustereo
