// Topology of triangle meshes, and the repair that makes an isosurface a
// closed 2-manifold: marching cubes and surface nets emit edges shared by
// four faces where two parts of the surface touch, and zero-area faces
// where the surface passes through a grid node. Remeshers, UV unwrappers,
// body-model fitting and 3D printing reject such meshes.
#pragma once

#include <cstdint>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct MeshTopology {
  int64_t boundary_edges = 0;        // edges of one face (holes)
  int64_t nonmanifold_edges = 0;     // edges of more than two faces
  int64_t nonmanifold_vertices = 0;  // faces around it form several fans
  int64_t degenerate_faces = 0;      // repeated index or area below the bound
  int64_t self_intersections = 0;    // crossing face pairs sharing no vertex
  bool IsClosedManifold() const {
    return boundary_edges == 0 && nonmanifold_edges == 0 &&
           nonmanifold_vertices == 0 && degenerate_faces == 0;
  }
  // Open3D's is_watertight(): also no face crosses another.
  bool IsWatertight() const {
    return IsClosedManifold() && self_intersections == 0;
  }
};

// A face is degenerate when its area is below `relative_area` times the
// mesh's mean face area (or it repeats a vertex).
constexpr double kDegenerateRelativeArea = 1e-6;

MeshTopology AnalyzeTopology(const TriangleMesh& mesh,
                             double relative_area = kDegenerateRelativeArea);

struct ManifoldRepairStats {
  int64_t collapsed_edges = 0;  // coincident corners or very short edges
  int64_t flipped_edges = 0;    // degenerate faces with collinear corners
  int64_t dropped_faces = 0;    // faces that repeat a vertex; empty components
  int64_t split_vertices = 0;   // extra copies made where sheets touched
  int64_t split_edges = 0;      // edges still between sheets after that
  int64_t filled_holes = 0;     // boundary loops closed by a fan
  int64_t smoothed_vertices = 0;  // moves that undid crossing faces
  // Edits of every kind (0: the mesh was left as it was).
  int64_t Changes() const {
    return collapsed_edges + flipped_edges + dropped_faces + split_vertices +
           split_edges + filled_holes + smoothed_vertices;
  }
  ManifoldRepairStats& operator+=(const ManifoldRepairStats& o);
};

// Makes a consistently oriented mesh a closed 2-manifold without opening
// holes: boundary loops are closed by a fan from their centroid; degenerate
// faces go by edge collapse (coincident corners, or an
// edge below 1 % of the mean edge) or edge flip (collinear corners); where
// several sheets meet at an edge or a vertex, the faces are grouped into fans
// (pairing at an edge the two faces that bound the same inside wedge) and each
// fan gets its own copy of the vertex, moved `separation_m` into its own
// inside, so the sheets no longer touch. Vertex colours and normals follow;
// meshes with UVs are refused (InternalError): none of ours has them.
ManifoldRepairStats RepairManifold(TriangleMesh* mesh,
                                   double separation_m = 2e-5);

}  // namespace diffustereo
