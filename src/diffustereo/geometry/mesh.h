// Triangle mesh: Eigen matrices (libigl style) plus optional appearance.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace diffustereo {

using MatrixX3dR = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using MatrixX3iR = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;
using MatrixX2dR = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

struct TriangleMesh {
  MatrixX3dR vertices;  // #V x 3, metres (world)
  MatrixX3iR faces;     // #F x 3, vertex indices, counter-clockwise = front
  // Optional appearance; empty matrices when absent.
  MatrixX3dR vertex_colors;   // #V x 3, RGB in [0, 1]
  MatrixX3dR vertex_normals;  // #V x 3, unit
  MatrixX2dR uvs;             // #T x 2, texture coordinates (v up, as OBJ)
  MatrixX3iR face_uvs;        // #F x 3, indices into uvs
  cv::Mat texture;            // texture image, 8-bit BGR (OpenCV order)

  int NumVertices() const { return static_cast<int>(vertices.rows()); }
  int NumFaces() const { return static_cast<int>(faces.rows()); }
  bool HasColors() const { return vertex_colors.rows() > 0; }
  bool HasUvs() const { return face_uvs.rows() > 0; }

  // Throws Error (prefixed with `what`, e.g. the file name) if an index is
  // out of range, a value is not finite, or attribute sizes disagree.
  void Check(const std::string& what) const;

  // #F x 3 unit face normals (zero for degenerate faces).
  MatrixX3dR FaceNormals() const;
  // Area-weighted vertex normals into vertex_normals.
  void ComputeVertexNormals();
  double SurfaceArea() const;
  // Axis-aligned bounds; throws InternalError on an empty mesh.
  Eigen::Vector3d MinCorner() const;
  Eigen::Vector3d MaxCorner() const;
};

// The mesh without vertices no face uses (attributes follow). If given,
// `old_from_new` receives the original index of every kept vertex.
TriangleMesh RemoveUnreferencedVertices(
    const TriangleMesh& mesh, std::vector<int>* old_from_new = nullptr);

}  // namespace diffustereo
