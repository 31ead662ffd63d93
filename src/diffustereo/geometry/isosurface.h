// Isosurfaces of dense scalar grids (surface nets) and mesh smoothing.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// Values at grid nodes: node (i, j, k) sits at origin + voxel * (i, j, k);
// index i + nx * (j + ny * k).
struct ScalarGrid {
  int nx = 0, ny = 0, nz = 0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // metres
  double voxel_m = 0;
  std::vector<float> values;  // nx * ny * nz

  size_t Index(int i, int j, int k) const {
    return static_cast<size_t>(i) +
           static_cast<size_t>(nx) *
               (static_cast<size_t>(j) + static_cast<size_t>(ny) * k);
  }
  Eigen::Vector3d Node(int i, int j, int k) const {
    return origin + voxel_m * Eigen::Vector3d(i, j, k);
  }
};

// The surface {value = iso} by (naive) surface nets: one vertex per cell the
// surface crosses, at the mean of its edge crossings (linear interpolation,
// so sub-voxel), and two triangles per crossed grid edge. `inside` is
// value > iso; faces are oriented outward. Closed wherever the inside does
// not touch the grid's border (keep a margin of outside nodes).
TriangleMesh ExtractIsosurface(const ScalarGrid& grid, float iso = 0.0f);

// Fills outside nodes (raises them just above iso) until no grid face has
// inside and outside nodes alternating around it and no cell has only two
// diagonally opposite nodes of one kind: the inside is then "well-composed"
// and its surface-nets surface a 2-manifold (sheets that touched
// diagonally are joined by a voxel instead). Returns the nodes filled.
int64_t MakeWellComposed(ScalarGrid* grid, float iso = 0.0f);

// Taubin lambda|mu smoothing (no shrinkage): `iterations` pairs of passes of
// umbrella-operator steps with weights lambda > 0 and mu < -lambda.
void TaubinSmooth(TriangleMesh* mesh, int iterations, double lambda = 0.5,
                  double mu = -0.53);

// Signed volume (positive for an outward-oriented closed mesh), m^3.
double SignedVolume(const TriangleMesh& mesh);

}  // namespace diffustereo
