#include "diffustereo/geometry/subdivision.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

// Positions, colours and attributes side by side, one row per vertex, so one
// pass applies the same weights to all of them.
using RowMatrixXd =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct HalfEdge {
  int hi;  // larger endpoint (the bucket is the smaller one)
  int he;  // 3 * face + corner; the half-edge runs corner -> corner + 1
};

// Unique edges of a face list. Half-edges are bucketed by their smaller
// endpoint (CSR), so grouping needs only a sort of each tiny bucket.
struct EdgeTable {
  std::vector<int> ends;        // 2E: lo, hi
  std::vector<int> opposite;    // 2E: opposite vertices, -1 unless 2 faces
  std::vector<int> edge_of_he;  // 3F: edge id of each half-edge
  int NumEdges() const { return static_cast<int>(ends.size() / 2); }
  bool IsBoundary(int e) const { return opposite[2 * e + 1] < 0; }
};

EdgeTable BuildEdges(const MatrixX3iR& faces, int num_vertices) {
  const int num_he = 3 * static_cast<int>(faces.rows());
  const int* f = faces.data();
  std::vector<int> start(num_vertices + 1, 0);
  for (int h = 0; h < num_he; ++h) {
    const int a = f[h], b = f[h - h % 3 + (h % 3 + 1) % 3];
    ++start[std::min(a, b) + 1];
  }
  for (int v = 0; v < num_vertices; ++v) start[v + 1] += start[v];
  std::vector<HalfEdge> bucket(num_he);
  {
    std::vector<int> cursor(start.begin(), start.end() - 1);
    for (int h = 0; h < num_he; ++h) {
      const int a = f[h], b = f[h - h % 3 + (h % 3 + 1) % 3];
      bucket[cursor[std::min(a, b)]++] = {std::max(a, b), h};
    }
  }

  EdgeTable table;
  table.edge_of_he.resize(num_he);
  table.ends.reserve(num_he + 6);  // ~3F/2 edges on a closed mesh
  table.opposite.reserve(num_he + 6);
  auto less = [](const HalfEdge& x, const HalfEdge& y) {
    return x.hi < y.hi || (x.hi == y.hi && x.he < y.he);
  };
  for (int lo = 0; lo < num_vertices; ++lo) {
    HalfEdge* begin = bucket.data() + start[lo];
    HalfEdge* end = bucket.data() + start[lo + 1];
    if (end - begin > 16) {
      std::sort(begin, end, less);
    } else {  // typical valence: insertion sort beats std::sort
      for (HalfEdge* i = begin + 1; i < end; ++i) {
        const HalfEdge x = *i;
        HalfEdge* j = i;
        for (; j > begin && less(x, *(j - 1)); --j) *j = *(j - 1);
        *j = x;
      }
    }
    for (HalfEdge* i = begin; i < end;) {
      HalfEdge* run = i;
      while (run < end && run->hi == i->hi) ++run;
      const int e = table.NumEdges();
      table.ends.push_back(lo);
      table.ends.push_back(i->hi);
      int opp[2] = {-1, -1};
      if (run - i == 2) {
        for (int k = 0; k < 2; ++k) {
          const int h = i[k].he;
          opp[k] = f[h - h % 3 + (h % 3 + 2) % 3];
        }
      }
      table.opposite.push_back(opp[0]);
      table.opposite.push_back(opp[1]);
      for (HalfEdge* j = i; j < run; ++j) table.edge_of_he[j->he] = e;
      i = run;
    }
  }
  return table;
}

// One level: `data` (#V x C) and `faces` (#F x 3) -> (#V + #E) x C, 4#F x 3.
void SubdivideOnce(const MatrixX3iR& faces, const RowMatrixXd& data,
                   MatrixX3iR* out_faces, RowMatrixXd* out_data) {
  const int nv = static_cast<int>(data.rows());
  const int nf = static_cast<int>(faces.rows());
  const int c = static_cast<int>(data.cols());
  const EdgeTable edges = BuildEdges(faces, nv);
  const int ne = edges.NumEdges();

  // Vertex rule from the valence and the number of boundary edges.
  std::vector<int> valence(nv, 0), boundary(nv, 0);
  for (int e = 0; e < ne; ++e) {
    const int a = edges.ends[2 * e], b = edges.ends[2 * e + 1];
    ++valence[a];
    ++valence[b];
    if (edges.IsBoundary(e)) {
      ++boundary[a];
      ++boundary[b];
    }
  }
  // Weight of self; of every neighbour (interior); of boundary neighbours.
  std::vector<double> w_self(nv), w_all(nv), w_boundary(nv);
  for (int v = 0; v < nv; ++v) {
    const int n = valence[v];
    w_self[v] = 1;
    w_all[v] = 0;
    w_boundary[v] = 0;
    if (boundary[v] == 0 && n > 0) {
      const double beta = n == 3 ? 3.0 / 16.0 : 3.0 / (8.0 * n);
      w_self[v] = 1 - n * beta;
      w_all[v] = beta;
    } else if (boundary[v] == 2) {
      w_self[v] = 0.75;
      w_boundary[v] = 0.125;
    }
  }

  out_data->resize(static_cast<Eigen::Index>(nv) + ne, c);
  const double* in = data.data();
  double* out = out_data->data();
  for (int v = 0; v < nv; ++v) {
    const double w = w_self[v];
    for (int j = 0; j < c; ++j) out[v * c + j] = w * in[v * c + j];
  }
  for (int e = 0; e < ne; ++e) {
    const int a = edges.ends[2 * e], b = edges.ends[2 * e + 1];
    const bool is_boundary = edges.IsBoundary(e);
    const double wa = w_all[a] + (is_boundary ? w_boundary[a] : 0);
    const double wb = w_all[b] + (is_boundary ? w_boundary[b] : 0);
    const double* pa = in + static_cast<std::ptrdiff_t>(a) * c;
    const double* pb = in + static_cast<std::ptrdiff_t>(b) * c;
    double* qa = out + static_cast<std::ptrdiff_t>(a) * c;
    double* qb = out + static_cast<std::ptrdiff_t>(b) * c;
    double* qe = out + (static_cast<std::ptrdiff_t>(nv) + e) * c;
    if (wa != 0)
      for (int j = 0; j < c; ++j) qa[j] += wa * pb[j];
    if (wb != 0)
      for (int j = 0; j < c; ++j) qb[j] += wb * pa[j];
    if (is_boundary) {
      for (int j = 0; j < c; ++j) qe[j] = 0.5 * (pa[j] + pb[j]);
    } else {
      const double* pc =
          in + static_cast<std::ptrdiff_t>(edges.opposite[2 * e]) * c;
      const double* pd =
          in + static_cast<std::ptrdiff_t>(edges.opposite[2 * e + 1]) * c;
      for (int j = 0; j < c; ++j)
        qe[j] = 0.375 * (pa[j] + pb[j]) + 0.125 * (pc[j] + pd[j]);
    }
  }

  // Corner triangles keep the parent's orientation: (v0, m01, m20), ...
  out_faces->resize(4 * static_cast<Eigen::Index>(nf), 3);
  const int* f = faces.data();
  int* g = out_faces->data();
  for (int t = 0; t < nf; ++t) {
    const int v0 = f[3 * t], v1 = f[3 * t + 1], v2 = f[3 * t + 2];
    const int m0 = nv + edges.edge_of_he[3 * t];      // v0 v1
    const int m1 = nv + edges.edge_of_he[3 * t + 1];  // v1 v2
    const int m2 = nv + edges.edge_of_he[3 * t + 2];  // v2 v0
    const int quad[12] = {v0, m0, m2, v1, m1, m0, v2, m2, m1, m0, m1, m2};
    std::copy(quad, quad + 12, g + 12 * static_cast<std::ptrdiff_t>(t));
  }
}

}  // namespace

SubdivisionResult LoopSubdivide(const TriangleMesh& mesh,
                                const Eigen::MatrixXd& attributes, int levels) {
  if (levels < 0) Fail("subdivision levels must be >= 0, got {}", levels);
  const int nv = mesh.NumVertices();
  const int k = static_cast<int>(attributes.cols());
  if (k > 0 && attributes.rows() != nv)
    Fail("subdivision: {} attribute rows for {} vertices", attributes.rows(),
         nv);
  if (mesh.faces.rows() > 0 &&
      (mesh.faces.minCoeff() < 0 || mesh.faces.maxCoeff() >= nv))
    Fail("subdivision: a face refers to a vertex outside [0, {})", nv);
  const bool colors = mesh.HasColors();
  if (colors && mesh.vertex_colors.rows() != nv)
    Fail("subdivision: {} vertex colours for {} vertices",
         mesh.vertex_colors.rows(), nv);

  SubdivisionResult result;
  if (levels == 0) {
    result.mesh = mesh;
    result.attributes = attributes;
    return result;
  }

  // Sizes grow 4x per level; half-edge ids 3 * #F must fit an int.
  {
    int64_t v = nv, f = mesh.faces.rows();
    for (int l = 0; l < levels; ++l) {
      v += 3 * f;  // upper bound on #E
      f *= 4;
      if (3 * f > std::numeric_limits<int>::max() ||
          v > std::numeric_limits<int>::max())
        Fail("subdivision: {} faces subdivided {} times exceeds {} faces",
             mesh.faces.rows(), levels, std::numeric_limits<int>::max() / 3);
    }
  }

  const int cc = colors ? 3 : 0;
  RowMatrixXd data(nv, 3 + cc + k);
  data.leftCols(3) = mesh.vertices;
  if (colors) data.middleCols(3, 3) = mesh.vertex_colors;
  if (k > 0) data.rightCols(k) = attributes;

  MatrixX3iR faces = mesh.faces;
  RowMatrixXd next_data;
  MatrixX3iR next_faces;
  for (int l = 0; l < levels; ++l) {
    SubdivideOnce(faces, data, &next_faces, &next_data);
    faces.swap(next_faces);
    data.swap(next_data);
  }

  result.mesh.vertices = data.leftCols(3);
  if (colors) result.mesh.vertex_colors = data.middleCols(3, 3);
  result.mesh.faces = std::move(faces);
  result.attributes = data.rightCols(k);
  return result;
}

TriangleMesh LoopSubdivide(const TriangleMesh& mesh, int levels) {
  return LoopSubdivide(mesh, Eigen::MatrixXd(mesh.NumVertices(), 0), levels)
      .mesh;
}

}  // namespace diffustereo
