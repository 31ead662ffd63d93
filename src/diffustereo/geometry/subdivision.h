// Loop subdivision of triangle meshes (Loop 1987), with per-vertex
// attributes carried along.
#pragma once

#include <Eigen/Core>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// Each level splits every triangle into 4:
//   new edge point:   3/8 (a + b) + 1/8 (c + d), c and d opposite the edge;
//   old vertex:       (1 - n beta) v + beta * sum(neighbours), with Warren's
//                     beta = 3/16 for n == 3, else 3 / (8 n).
// Edges without exactly 2 faces (boundary or non-manifold) get the midpoint;
// a vertex on exactly 2 such edges moves by 3/4 v + 1/8 (b0 + b1) along them
// (cubic B-spline boundary curve), a vertex on 1 or more than 2 stays put (a
// corner). Every boundary vertex of a manifold disk has 2 boundary neighbours,
// so the corners of e.g. a rectangle are rounded off, not kept.
//
// Output vertex order: the #V old vertices first (same indices), then one new
// vertex per unique edge, in order of (min index, max index). Output faces:
// face f becomes faces 4f..4f+3 with f's orientation.
struct SubdivisionResult {
  TriangleMesh mesh;           // vertices, faces; vertex_colors if present
  Eigen::MatrixXd attributes;  // #V' x K, subdivided like the positions
};

// Subdivides `mesh` `levels` times. `attributes` (#V x K, any K; 0 columns
// allowed, then also 0 rows) are subdivided with the positions' weights, e.g.
// rest-pose positions, colours or per-vertex labels as soft weights. Only
// vertices, faces and vertex_colors (treated as attributes) are filled:
// uvs, face_uvs, texture and vertex_normals are dropped. levels == 0 returns
// the input mesh and attributes unchanged. Throws Error for levels < 0, a
// face index out of range, attribute or colour rows that do not match #V,
// or a result too large for int indices.
SubdivisionResult LoopSubdivide(const TriangleMesh& mesh,
                                const Eigen::MatrixXd& attributes, int levels);

// As above, without attributes.
TriangleMesh LoopSubdivide(const TriangleMesh& mesh, int levels);

}  // namespace diffustereo
