// The texture module's only file that includes Open3D (heavy headers).
#include "diffustereo/texture/decimate.h"

#include <open3d/geometry/TriangleMesh.h>
#include <open3d/utility/Logging.h>

#include <limits>

#include "diffustereo/fusion/open3d_mesh.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

TriangleMesh DecimateMesh(const TriangleMesh& mesh, int target_faces) {
  if (target_faces < 4)
    Fail("texture: --texture-faces must be >= 4, got {}", target_faces);
  if (mesh.NumFaces() <= target_faces) {
    TriangleMesh out;
    out.vertices = mesh.vertices;
    out.faces = mesh.faces;
    out.vertex_colors = mesh.vertex_colors;
    return out;
  }
  open3d::geometry::TriangleMesh in;
  in.vertices_.resize(mesh.NumVertices());
  for (int v = 0; v < mesh.NumVertices(); ++v)
    in.vertices_[v] = mesh.vertices.row(v).transpose();
  in.triangles_.resize(mesh.NumFaces());
  for (int f = 0; f < mesh.NumFaces(); ++f)
    in.triangles_[f] = mesh.faces.row(f).transpose();
  if (mesh.HasColors()) {
    in.vertex_colors_.resize(mesh.NumVertices());
    for (int v = 0; v < mesh.NumVertices(); ++v)
      in.vertex_colors_[v] = mesh.vertex_colors.row(v).transpose();
  }
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);
  // No error bound; boundary weight 1 (our meshes are closed).
  const auto reduced = in.SimplifyQuadricDecimation(
      target_faces, std::numeric_limits<double>::infinity(), 1.0);
  reduced->RemoveUnreferencedVertices();
  reduced->RemoveDegenerateTriangles();
  if (reduced->triangles_.empty()) Fail("texture: decimation left no faces");
  return FromOpen3d(*reduced);
}

}  // namespace diffustereo
