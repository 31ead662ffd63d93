#include "diffustereo/geometry/mesh.h"

#include <Eigen/Geometry>

#include "diffustereo/util/error.h"

namespace diffustereo {

void TriangleMesh::Check(const std::string& what) const {
  const int nv = NumVertices();
  if (!vertices.allFinite())
    Fail("{}: vertex coordinates contain NaN or Inf", what);
  if (faces.rows() > 0 && (faces.minCoeff() < 0 || faces.maxCoeff() >= nv))
    Fail("{}: a face refers to a vertex outside [0, {})", what, nv);
  if (vertex_colors.rows() != 0 && vertex_colors.rows() != nv)
    Fail("{}: {} vertex colours for {} vertices", what, vertex_colors.rows(),
         nv);
  if (vertex_normals.rows() != 0 && vertex_normals.rows() != nv)
    Fail("{}: {} vertex normals for {} vertices", what, vertex_normals.rows(),
         nv);
  if (face_uvs.rows() != 0) {
    if (face_uvs.rows() != faces.rows())
      Fail("{}: {} UV faces for {} faces", what, face_uvs.rows(), faces.rows());
    if (face_uvs.minCoeff() < 0 || face_uvs.maxCoeff() >= uvs.rows())
      Fail("{}: a face refers to a texture coordinate outside [0, {})", what,
           uvs.rows());
  }
  if (!uvs.allFinite()) Fail("{}: texture coordinates are not finite", what);
}

MatrixX3dR TriangleMesh::FaceNormals() const {
  MatrixX3dR normals(faces.rows(), 3);
  for (int f = 0; f < faces.rows(); ++f) {
    const Eigen::Vector3d a = vertices.row(faces(f, 0));
    const Eigen::Vector3d b = vertices.row(faces(f, 1));
    const Eigen::Vector3d c = vertices.row(faces(f, 2));
    Eigen::Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    if (len > 0) n /= len;
    normals.row(f) = n.transpose();
  }
  return normals;
}

void TriangleMesh::ComputeVertexNormals() {
  vertex_normals = MatrixX3dR::Zero(vertices.rows(), 3);
  for (int f = 0; f < faces.rows(); ++f) {
    const Eigen::Vector3d a = vertices.row(faces(f, 0));
    const Eigen::Vector3d b = vertices.row(faces(f, 1));
    const Eigen::Vector3d c = vertices.row(faces(f, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a).transpose();  // 2*area
    for (int k = 0; k < 3; ++k) vertex_normals.row(faces(f, k)) += n;
  }
  for (int v = 0; v < vertex_normals.rows(); ++v) {
    const double len = vertex_normals.row(v).norm();
    if (len > 0) vertex_normals.row(v) /= len;
  }
}

double TriangleMesh::SurfaceArea() const {
  double area = 0;
  for (int f = 0; f < faces.rows(); ++f) {
    const Eigen::Vector3d a = vertices.row(faces(f, 0));
    const Eigen::Vector3d b = vertices.row(faces(f, 1));
    const Eigen::Vector3d c = vertices.row(faces(f, 2));
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

Eigen::Vector3d TriangleMesh::MinCorner() const {
  DS_CHECK(vertices.rows() > 0);
  return vertices.colwise().minCoeff().transpose();
}

Eigen::Vector3d TriangleMesh::MaxCorner() const {
  DS_CHECK(vertices.rows() > 0);
  return vertices.colwise().maxCoeff().transpose();
}

TriangleMesh RemoveUnreferencedVertices(const TriangleMesh& mesh,
                                        std::vector<int>* old_from_new) {
  std::vector<int> new_from_old(mesh.NumVertices(), -1);
  std::vector<int> kept;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      int& id = new_from_old[mesh.faces(f, k)];
      if (id < 0) {
        id = static_cast<int>(kept.size());
        kept.push_back(mesh.faces(f, k));
      }
    }
  TriangleMesh out = mesh;
  const int n = static_cast<int>(kept.size());
  out.vertices.resize(n, 3);
  if (mesh.HasColors()) out.vertex_colors.resize(n, 3);
  if (mesh.vertex_normals.rows() > 0) out.vertex_normals.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    out.vertices.row(i) = mesh.vertices.row(kept[i]);
    if (mesh.HasColors())
      out.vertex_colors.row(i) = mesh.vertex_colors.row(kept[i]);
    if (mesh.vertex_normals.rows() > 0)
      out.vertex_normals.row(i) = mesh.vertex_normals.row(kept[i]);
  }
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      out.faces(f, k) = new_from_old[mesh.faces(f, k)];
  if (old_from_new) *old_from_new = kept;
  return out;
}

}  // namespace diffustereo
