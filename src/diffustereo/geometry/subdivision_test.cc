#include "diffustereo/geometry/subdivision.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// Number of faces on each undirected edge.
std::map<std::pair<int, int>, int> EdgeFaceCounts(const TriangleMesh& mesh) {
  std::map<std::pair<int, int>, int> counts;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      ++counts[std::minmax(mesh.faces(f, k), mesh.faces(f, (k + 1) % 3))];
  return counts;
}

int NumEdges(const TriangleMesh& mesh) {
  return static_cast<int>(EdgeFaceCounts(mesh).size());
}

int Euler(const TriangleMesh& mesh) {
  return mesh.NumVertices() - NumEdges(mesh) + mesh.NumFaces();
}

// Plain 1-to-4 split with edge midpoints, no smoothing.
TriangleMesh MidpointSubdivide(const TriangleMesh& mesh) {
  std::map<std::pair<int, int>, int> mid;
  std::vector<Eigen::Vector3d> v;
  for (int i = 0; i < mesh.NumVertices(); ++i)
    v.push_back(mesh.vertices.row(i).transpose());
  auto get = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    v.push_back(0.5 * (v[a] + v[b]));
    const int id = static_cast<int>(v.size()) - 1;
    mid.emplace(key, id);
    return id;
  };
  TriangleMesh out;
  out.faces.resize(4 * mesh.NumFaces(), 3);
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const int a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
    const int ab = get(a, b), bc = get(b, c), ca = get(c, a);
    out.faces.row(4 * f + 0) << a, ab, ca;
    out.faces.row(4 * f + 1) << b, bc, ab;
    out.faces.row(4 * f + 2) << c, ca, bc;
    out.faces.row(4 * f + 3) << ab, bc, ca;
  }
  out.vertices.resize(v.size(), 3);
  for (size_t i = 0; i < v.size(); ++i) out.vertices.row(i) = v[i].transpose();
  return out;
}

double RadiusSpread(const TriangleMesh& mesh, const Eigen::Vector3d& center) {
  const Eigen::VectorXd r =
      (mesh.vertices.rowwise() - center.transpose()).rowwise().norm();
  return r.maxCoeff() - r.minCoeff();
}

// Flat nx x ny grid of squares of side h in the plane through `origin`
// spanned by unit `u`, `v`; every square split along the same diagonal, so
// interior vertices have valence 6. Vertex (i, j) has index j * (nx + 1) + i.
TriangleMesh MakeGrid(int nx, int ny, double h, const Eigen::Vector3d& origin,
                      const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  TriangleMesh mesh;
  mesh.vertices.resize((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i)
      mesh.vertices.row(j * (nx + 1) + i) =
          (origin + i * h * u + j * h * v).transpose();
  mesh.faces.resize(2 * nx * ny, 3);
  int f = 0;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1;
      mesh.faces.row(f++) << a, b, c;
      mesh.faces.row(f++) << a, c, d;
    }
  return mesh;
}

// Vertices on edges with one face.
std::set<int> BoundaryVertices(const TriangleMesh& mesh) {
  std::set<int> out;
  for (const auto& [edge, count] : EdgeFaceCounts(mesh))
    if (count == 1) {
      out.insert(edge.first);
      out.insert(edge.second);
    }
  return out;
}

TEST(SubdivisionTopology, CountsAndEulerCharacteristic) {
  for (const TriangleMesh& input :
       {MakeIcosphere(1, 1.0, {0, 0, 0}),
        MakeRectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 2, 1),
        MakeGrid(3, 2, 0.5, {0, 0, 0}, {1, 0, 0}, {0, 1, 0})}) {
    const int euler = Euler(input);
    TriangleMesh mesh = input;
    for (int level = 1; level <= 3; ++level) {
      const TriangleMesh next = LoopSubdivide(mesh, 1);
      EXPECT_EQ(next.NumFaces(), 4 * mesh.NumFaces());
      EXPECT_EQ(next.NumVertices(), mesh.NumVertices() + NumEdges(mesh));
      EXPECT_EQ(Euler(next), euler);
      // Old vertices keep their indices in the corner triangles.
      for (int f = 0; f < mesh.NumFaces(); ++f)
        for (int k = 0; k < 3; ++k)
          EXPECT_EQ(next.faces(4 * f + k, 0), mesh.faces(f, k));
      mesh = next;
    }
    // Three levels at once equal three single levels, bit for bit.
    const TriangleMesh direct = LoopSubdivide(input, 3);
    EXPECT_EQ(direct.faces, mesh.faces);
    EXPECT_EQ(direct.vertices, mesh.vertices);
  }
  EXPECT_EQ(Euler(LoopSubdivide(MakeIcosphere(1, 1.0, {0, 0, 0}), 2)), 2);
}

TEST(SubdivisionSphere, StaysClosedAndSmoothsTowardsLimit) {
  const Eigen::Vector3d center(0.3, -0.2, 1.0);
  const double radius = 1.5;
  const TriangleMesh sphere = MakeIcosphere(2, radius, center);
  const TriangleMesh loop = LoopSubdivide(sphere, 2);
  for (const auto& [edge, count] : EdgeFaceCounts(loop)) EXPECT_EQ(count, 2);

  const TriangleMesh midpoint = MidpointSubdivide(MidpointSubdivide(sphere));
  ASSERT_EQ(midpoint.NumVertices(), loop.NumVertices());
  const double loop_spread = RadiusSpread(loop, center);
  const double midpoint_spread = RadiusSpread(midpoint, center);
  EXPECT_LT(loop_spread, 0.5 * midpoint_spread);
  // Loop shrinks convex shapes: everything strictly inside the sphere.
  const Eigen::VectorXd r =
      (loop.vertices.rowwise() - center.transpose()).rowwise().norm();
  EXPECT_LT(r.maxCoeff(), radius);
  EXPECT_GT(r.minCoeff(), 0.95 * radius);
}

TEST(SubdivisionSphere, OrientationPreserved) {
  const Eigen::Vector3d center(-1.0, 0.5, 2.0);
  const TriangleMesh loop = LoopSubdivide(MakeIcosphere(2, 0.7, center), 2);
  const MatrixX3dR normals = loop.FaceNormals();
  for (int f = 0; f < loop.NumFaces(); ++f) {
    const Eigen::Vector3d centroid = (loop.vertices.row(loop.faces(f, 0)) +
                                      loop.vertices.row(loop.faces(f, 1)) +
                                      loop.vertices.row(loop.faces(f, 2)))
                                         .transpose() /
                                     3.0;
    ASSERT_GT(normals.row(f).dot((centroid - center).normalized()), 0.99)
        << "face " << f;
  }
  // Consistently oriented: every directed edge occurs once.
  std::set<std::pair<int, int>> directed;
  for (int f = 0; f < loop.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      EXPECT_TRUE(directed.emplace(loop.faces(f, k), loop.faces(f, (k + 1) % 3))
                      .second);
}

TEST(SubdivisionRules, InteriorWeightsMatchLoop) {
  // Valence 5 (icosahedron): beta = 3/40.
  const TriangleMesh ico = MakeIcosphere(0, 1.0, {0, 0, 0});
  std::set<int> ring;
  for (int f = 0; f < ico.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      if (ico.faces(f, k) == 0) {
        ring.insert(ico.faces(f, (k + 1) % 3));
        ring.insert(ico.faces(f, (k + 2) % 3));
      }
  ASSERT_EQ(ring.size(), 5u);
  Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
  for (int n : ring) sum += ico.vertices.row(n);
  const double beta5 = 3.0 / 40.0;
  const Eigen::RowVector3d expected5 =
      (1 - 5 * beta5) * ico.vertices.row(0) + beta5 * sum;
  EXPECT_LT((LoopSubdivide(ico, 1).vertices.row(0) - expected5).norm(), 1e-15);

  // Valence 3 (tetrahedron): beta = 3/16; edge point 3/8, 3/8, 1/8, 1/8.
  TriangleMesh tet;
  tet.vertices.resize(4, 3);
  tet.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  tet.faces.resize(4, 3);
  tet.faces << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  const TriangleMesh sub = LoopSubdivide(tet, 1);
  const Eigen::RowVector3d v0 =
      (1 - 9.0 / 16.0) * tet.vertices.row(0) +
      3.0 / 16.0 *
          (tet.vertices.row(1) + tet.vertices.row(2) + tet.vertices.row(3));
  EXPECT_LT((sub.vertices.row(0) - v0).norm(), 1e-15);
  // Edges in (min, max) order: (0,1) is the first new vertex.
  const Eigen::RowVector3d e01 =
      0.375 * (tet.vertices.row(0) + tet.vertices.row(1)) +
      0.125 * (tet.vertices.row(2) + tet.vertices.row(3));
  EXPECT_LT((sub.vertices.row(4) - e01).norm(), 1e-15);
}

TEST(SubdivisionRules, BoundaryAndNonManifoldRules) {
  // Single triangle: every vertex on 2 boundary edges -> 3/4, 1/8, 1/8.
  TriangleMesh tri;
  tri.vertices.resize(3, 3);
  tri.vertices << 0, 0, 0, 2, 0, 0, 0, 4, 1;
  tri.faces.resize(1, 3);
  tri.faces << 0, 1, 2;
  const TriangleMesh sub = LoopSubdivide(tri, 1);
  EXPECT_LT((sub.vertices.row(0) -
             (0.75 * tri.vertices.row(0) +
              0.125 * (tri.vertices.row(1) + tri.vertices.row(2))))
                .norm(),
            1e-15);
  EXPECT_LT(
      (sub.vertices.row(3) - 0.5 * (tri.vertices.row(0) + tri.vertices.row(1)))
          .norm(),
      1e-15);

  // Fin: three faces on edge (0, 1). That edge gets its midpoint; vertices 0
  // and 1 have 4 boundary neighbours and stay put.
  TriangleMesh fin;
  fin.vertices.resize(5, 3);
  fin.vertices << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0.2, 0.4, 0.1, 1;
  fin.faces.resize(3, 3);
  fin.faces << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  const TriangleMesh fin_sub = LoopSubdivide(fin, 1);
  EXPECT_EQ(fin_sub.vertices.row(0), fin.vertices.row(0));
  EXPECT_EQ(fin_sub.vertices.row(1), fin.vertices.row(1));
  EXPECT_LT((fin_sub.vertices.row(5) -
             0.5 * (fin.vertices.row(0) + fin.vertices.row(1)))
                .norm(),
            1e-15);

  // Bowtie: two triangles sharing only vertex 0 (4 boundary neighbours).
  TriangleMesh bowtie;
  bowtie.vertices.resize(5, 3);
  bowtie.vertices << 0, 0, 0, 1, 0.2, 0, 1, 1, 0, -1, -0.3, 0, -1, -1, 0.5;
  bowtie.faces.resize(2, 3);
  bowtie.faces << 0, 1, 2, 0, 3, 4;
  const TriangleMesh bowtie_sub = LoopSubdivide(bowtie, 2);
  EXPECT_EQ(bowtie_sub.vertices.row(0), bowtie.vertices.row(0));
}

TEST(SubdivisionBoundary, RectangleStaysPlanarAndFollowsBoundaryCurve) {
  const Eigen::Vector3d center(0.2, 1.0, -0.5);
  const Eigen::Vector3d u = Eigen::Vector3d(1, 2, 0.5).normalized();
  const Eigen::Vector3d v = u.cross(Eigen::Vector3d(0, 0, 1)).normalized();
  const Eigen::Vector3d normal = u.cross(v);
  const double half_u = 0.8, half_v = 0.3;
  const TriangleMesh rect = MakeRectangle(center, u, v, half_u, half_v);
  const int levels = 3;
  const TriangleMesh sub = LoopSubdivide(rect, levels);
  EXPECT_EQ(sub.uvs.rows(), 0);
  EXPECT_EQ(sub.face_uvs.rows(), 0);
  for (int i = 0; i < sub.NumVertices(); ++i) {
    const Eigen::Vector3d d = sub.vertices.row(i).transpose() - center;
    EXPECT_LT(std::abs(normal.dot(d)), 1e-12);
    EXPECT_LE(std::abs(u.dot(d)), half_u + 1e-12);
    EXPECT_LE(std::abs(v.dot(d)), half_v + 1e-12);
  }

  // The boundary is the cubic B-spline subdivision of the outline alone:
  // even points 1/8, 3/4, 1/8, odd points midpoints.
  std::vector<Eigen::Vector3d> curve;
  for (int i = 0; i < 4; ++i) curve.push_back(rect.vertices.row(i));
  for (int l = 0; l < levels; ++l) {
    const int n = static_cast<int>(curve.size());
    std::vector<Eigen::Vector3d> next;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d& prev = curve[(i + n - 1) % n];
      const Eigen::Vector3d& nxt = curve[(i + 1) % n];
      next.push_back(0.125 * prev + 0.75 * curve[i] + 0.125 * nxt);
      next.push_back(0.5 * (curve[i] + nxt));
    }
    curve.swap(next);
  }
  const std::set<int> boundary = BoundaryVertices(sub);
  ASSERT_EQ(boundary.size(), curve.size());
  for (const Eigen::Vector3d& p : curve) {
    double best = 1e9;
    for (int b : boundary)
      best = std::min(best, (sub.vertices.row(b).transpose() - p).norm());
    EXPECT_LT(best, 1e-12);
  }
  // Old corners keep their indices; they are rounded off (the rule fixes only
  // vertices with != 2 boundary neighbours), moving inside the outline.
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT((sub.vertices.row(i).transpose() - curve[i << levels]).norm(),
              1e-12);
    EXPECT_GT((sub.vertices.row(i) - rect.vertices.row(i)).norm(), 1e-3);
  }
}

TEST(SubdivisionBoundary, StraightBoundaryStaysOnOutlineAwayFromCorners) {
  const Eigen::Vector3d origin(0.1, -0.4, 0.3);
  const Eigen::Vector3d u = Eigen::Vector3d(1, 0.3, -0.2).normalized();
  const Eigen::Vector3d v = u.cross(Eigen::Vector3d(0, 1, 0)).normalized();
  const int nx = 6, ny = 4;
  const double h = 0.25;
  const TriangleMesh grid = MakeGrid(nx, ny, h, origin, u, v);
  const TriangleMesh sub = LoopSubdivide(grid, 2);
  const std::vector<Eigen::Vector3d> corners = {
      origin, origin + nx * h * u, origin + nx * h * u + ny * h * v,
      origin + ny * h * v};
  int on_outline = 0;
  const std::set<int> boundary = BoundaryVertices(sub);
  for (int b : boundary) {
    const Eigen::Vector3d d = sub.vertices.row(b).transpose() - origin;
    const double s = u.dot(d), t = v.dot(d);
    const bool on_side = std::abs(s) < 1e-12 || std::abs(t) < 1e-12 ||
                         std::abs(s - nx * h) < 1e-12 ||
                         std::abs(t - ny * h) < 1e-12;
    double to_corner = 1e9;
    for (const auto& c : corners)
      to_corner =
          std::min(to_corner, (sub.vertices.row(b).transpose() - c).norm());
    EXPECT_TRUE(on_side || to_corner < h) << "vertex " << b;
    on_outline += on_side;
  }
  // After 2 levels, 5 boundary vertices at each corner leave the outline.
  EXPECT_EQ(on_outline, static_cast<int>(boundary.size()) - 4 * 5);
}

TEST(SubdivisionAttributes, RegularGridReproducesLinearFunctions) {
  const Eigen::Vector3d origin(-0.3, 0.2, 0.7);
  const Eigen::Vector3d u = Eigen::Vector3d(0.2, 1, 0.4).normalized();
  const Eigen::Vector3d v = u.cross(Eigen::Vector3d(1, 0, 0)).normalized();
  const int nx = 5, ny = 5;
  const double h = 0.2;
  const TriangleMesh grid = MakeGrid(nx, ny, h, origin, u, v);
  // Attributes: grid coordinates (i, j), an affine function of position.
  const auto affine = [&](const MatrixX3dR& x) {
    Eigen::MatrixXd a(x.rows(), 3);
    for (int r = 0; r < x.rows(); ++r) {
      const Eigen::Vector3d d = x.row(r).transpose() - origin;
      a(r, 0) = u.dot(d) / h;
      a(r, 1) = v.dot(d) / h;
      a(r, 2) = 0.5 - 2.0 * d.x() + 3.0 * d.z();
    }
    return a;
  };
  const SubdivisionResult sub = LoopSubdivide(grid, affine(grid.vertices), 2);
  ASSERT_EQ(sub.attributes.rows(), sub.mesh.NumVertices());
  ASSERT_EQ(sub.attributes.cols(), 3);
  EXPECT_LT((sub.attributes - affine(sub.mesh.vertices)).cwiseAbs().maxCoeff(),
            1e-12);

  // Linear precision: one level leaves the regular interior and straight
  // boundary on the 2x finer lattice; only the 4 corners move.
  const SubdivisionResult one = LoopSubdivide(grid, affine(grid.vertices), 1);
  const std::set<int> corners = {0, nx, (nx + 1) * ny, (nx + 1) * (ny + 1) - 1};
  for (int i = 0; i < one.mesh.NumVertices(); ++i) {
    if (corners.count(i)) continue;
    for (int k = 0; k < 2; ++k) {
      const double twice = 2 * one.attributes(i, k);
      EXPECT_LT(std::abs(twice - std::round(twice)), 1e-12) << "vertex " << i;
    }
  }
  for (int i = 0; i < grid.NumVertices(); ++i)
    if (!corners.count(i)) {
      EXPECT_LT((one.mesh.vertices.row(i) - grid.vertices.row(i)).norm(),
                1e-12);
    }
}

TEST(SubdivisionAttributes, ColoursAndAttributesFollowPositions) {
  TriangleMesh sphere = MakeIcosphere(1, 1.0, {0, 0, 0});
  sphere.vertex_colors = MatrixX3dR::Constant(sphere.NumVertices(), 3, 0.25);
  sphere.ComputeVertexNormals();
  Eigen::MatrixXd attributes(sphere.NumVertices(), 4);
  attributes.leftCols(3) = sphere.vertices;
  attributes.col(3).setConstant(7.0);
  const SubdivisionResult sub = LoopSubdivide(sphere, attributes, 2);
  const int nv = sub.mesh.NumVertices();
  ASSERT_EQ(sub.mesh.vertex_colors.rows(), nv);
  EXPECT_LT((sub.mesh.vertex_colors.array() - 0.25).abs().maxCoeff(), 1e-15);
  EXPECT_EQ(sub.mesh.vertex_normals.rows(), 0);
  ASSERT_EQ(sub.attributes.rows(), nv);
  EXPECT_EQ(Eigen::MatrixXd(sub.attributes.leftCols(3)),
            Eigen::MatrixXd(sub.mesh.vertices));
  EXPECT_LT((sub.attributes.col(3).array() - 7.0).abs().maxCoeff(), 1e-14);

  // Zero columns are fine, with #V or 0 rows.
  for (int rows : {sphere.NumVertices(), 0}) {
    const SubdivisionResult none =
        LoopSubdivide(sphere, Eigen::MatrixXd(rows, 0), 1);
    EXPECT_EQ(none.attributes.cols(), 0);
    EXPECT_EQ(none.mesh.NumFaces(), 4 * sphere.NumFaces());
  }
}

TEST(SubdivisionArgs, ZeroLevelsAndErrors) {
  const TriangleMesh rect =
      MakeRectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 1, 1);
  const TriangleMesh same = LoopSubdivide(rect, 0);
  EXPECT_EQ(same.vertices, rect.vertices);
  EXPECT_EQ(same.faces, rect.faces);
  EXPECT_EQ(same.uvs, rect.uvs);
  EXPECT_THROW(LoopSubdivide(rect, -1), Error);
  EXPECT_THROW(LoopSubdivide(rect, Eigen::MatrixXd(3, 2), 1), Error);
  TriangleMesh bad = rect;
  bad.faces(1, 2) = 4;
  EXPECT_THROW(LoopSubdivide(bad, 1), Error);
  bad = rect;
  bad.vertex_colors = MatrixX3dR::Zero(3, 3);
  EXPECT_THROW(LoopSubdivide(bad, 1), Error);
  // Too large for int indices.
  EXPECT_THROW(LoopSubdivide(MakeIcosphere(2, 1.0, {0, 0, 0}), 12), Error);
}

}  // namespace
}  // namespace diffustereo
