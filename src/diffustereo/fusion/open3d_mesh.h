// Open3D mesh -> TriangleMesh, for the few .cc files that include Open3D
// (its headers are heavy: never include this from a public header).
#pragma once

#include <open3d/geometry/TriangleMesh.h>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// Vertices, faces and (when every vertex has one) colours clamped to [0, 1].
inline TriangleMesh FromOpen3d(const open3d::geometry::TriangleMesh& mesh) {
  TriangleMesh out;
  out.vertices.resize(static_cast<int>(mesh.vertices_.size()), 3);
  for (size_t v = 0; v < mesh.vertices_.size(); ++v)
    out.vertices.row(v) = mesh.vertices_[v].transpose();
  out.faces.resize(static_cast<int>(mesh.triangles_.size()), 3);
  for (size_t f = 0; f < mesh.triangles_.size(); ++f)
    out.faces.row(f) = mesh.triangles_[f].transpose();
  if (mesh.vertex_colors_.size() == mesh.vertices_.size()) {
    out.vertex_colors.resize(out.NumVertices(), 3);
    for (size_t v = 0; v < mesh.vertex_colors_.size(); ++v)
      out.vertex_colors.row(v) =
          mesh.vertex_colors_[v].cwiseMax(0.0).cwiseMin(1.0).transpose();
  }
  return out;
}

}  // namespace diffustereo
