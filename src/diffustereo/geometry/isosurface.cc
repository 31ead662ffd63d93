#include "diffustereo/geometry/isosurface.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>

#include "diffustereo/util/error.h"

namespace diffustereo {

TriangleMesh ExtractIsosurface(const ScalarGrid& g, float iso) {
  DS_CHECK(g.nx >= 2 && g.ny >= 2 && g.nz >= 2);
  DS_CHECK(g.values.size() == static_cast<size_t>(g.nx) * g.ny * g.nz);
  const int cx = g.nx - 1, cy = g.ny - 1, cz = g.nz - 1;
  auto cell_index = [&](int i, int j, int k) {
    return static_cast<size_t>(i) +
           static_cast<size_t>(cx) *
               (static_cast<size_t>(j) + static_cast<size_t>(cy) * k);
  };
  auto inside = [&](size_t n) { return g.values[n] > iso; };

  // Vertices: one per crossed cell.
  std::vector<int32_t> cell_vertex(static_cast<size_t>(cx) * cy * cz, -1);
  std::vector<Eigen::Vector3d> vertices;
  static const int kCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                                    {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
  static const int kEdge[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7},
                                   {0, 2}, {1, 3}, {4, 6}, {5, 7},
                                   {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  for (int k = 0; k < cz; ++k) {
    for (int j = 0; j < cy; ++j) {
      for (int i = 0; i < cx; ++i) {
        float v[8];
        int mask = 0;
        for (int c = 0; c < 8; ++c) {
          v[c] = g.values[g.Index(i + kCorner[c][0], j + kCorner[c][1],
                                  k + kCorner[c][2])];
          mask |= (v[c] > iso) << c;
        }
        if (mask == 0 || mask == 255) continue;
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        int crossings = 0;
        for (const auto& e : kEdge) {
          const bool a = (mask >> e[0]) & 1, b = (mask >> e[1]) & 1;
          if (a == b) continue;
          const double t =
              (iso - v[e[0]]) / static_cast<double>(v[e[1]] - v[e[0]]);
          const Eigen::Vector3d pa(kCorner[e[0]][0], kCorner[e[0]][1],
                                   kCorner[e[0]][2]);
          const Eigen::Vector3d pb(kCorner[e[1]][0], kCorner[e[1]][1],
                                   kCorner[e[1]][2]);
          sum += pa + t * (pb - pa);
          ++crossings;
        }
        cell_vertex[cell_index(i, j, k)] =
            static_cast<int32_t>(vertices.size());
        vertices.push_back(g.Node(i, j, k) + g.voxel_m * sum / crossings);
      }
    }
  }

  // Faces: a quad around every crossed edge between interior nodes, wound so
  // that its normal points from inside to outside.
  std::vector<Eigen::Vector3i> faces;
  auto quad = [&](int32_t a, int32_t b, int32_t c, int32_t d, bool flip) {
    if (a < 0 || b < 0 || c < 0 || d < 0) return;
    if (flip) std::swap(b, d);
    // Split along the shorter diagonal.
    if ((vertices[a] - vertices[c]).squaredNorm() <=
        (vertices[b] - vertices[d]).squaredNorm()) {
      faces.push_back({a, b, c});
      faces.push_back({a, c, d});
    } else {
      faces.push_back({a, b, d});
      faces.push_back({b, c, d});
    }
  };
  auto cv = [&](int i, int j, int k) {
    return cell_vertex[cell_index(i, j, k)];
  };
  for (int k = 0; k < g.nz; ++k) {
    for (int j = 0; j < g.ny; ++j) {
      for (int i = 0; i < g.nx; ++i) {
        const bool here = inside(g.Index(i, j, k));
        // Edge along +x: cells (i, j-1..j, k-1..k).
        if (i + 1 < g.nx && j > 0 && k > 0 && j < cy && k < cz &&
            here != inside(g.Index(i + 1, j, k)))
          quad(cv(i, j - 1, k - 1), cv(i, j, k - 1), cv(i, j, k),
               cv(i, j - 1, k), !here);
        // Edge along +y: cells (i-1..i, j, k-1..k).
        if (j + 1 < g.ny && i > 0 && k > 0 && i < cx && k < cz &&
            here != inside(g.Index(i, j + 1, k)))
          quad(cv(i - 1, j, k - 1), cv(i - 1, j, k), cv(i, j, k),
               cv(i, j, k - 1), !here);
        // Edge along +z: cells (i-1..i, j-1..j, k).
        if (k + 1 < g.nz && i > 0 && j > 0 && i < cx && j < cy &&
            here != inside(g.Index(i, j, k + 1)))
          quad(cv(i - 1, j - 1, k), cv(i, j - 1, k), cv(i, j, k),
               cv(i - 1, j, k), !here);
      }
    }
  }

  TriangleMesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t v = 0; v < vertices.size(); ++v)
    mesh.vertices.row(v) = vertices[v].transpose();
  mesh.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f)
    mesh.faces.row(f) = faces[f].transpose();
  return mesh;
}

void TaubinSmooth(TriangleMesh* mesh, int iterations, double lambda,
                  double mu) {
  const int nv = mesh->NumVertices();
  if (iterations <= 0 || nv == 0) return;
  // Unique neighbours in CSR form.
  std::vector<std::pair<int, int>> pairs;
  pairs.reserve(6 * mesh->NumFaces());
  for (int f = 0; f < mesh->NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh->faces(f, k), b = mesh->faces(f, (k + 1) % 3);
      pairs.push_back({a, b});
      pairs.push_back({b, a});
    }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  std::vector<int> start(nv + 1, 0), nbr(pairs.size());
  for (const auto& p : pairs) ++start[p.first + 1];
  for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
  for (size_t e = 0; e < pairs.size(); ++e) nbr[e] = pairs[e].second;

  MatrixX3dR next(nv, 3);
  auto pass = [&](double w) {
    for (int v = 0; v < nv; ++v) {
      const int n = start[v + 1] - start[v];
      if (n == 0) {
        next.row(v) = mesh->vertices.row(v);
        continue;
      }
      Eigen::RowVector3d mean = Eigen::RowVector3d::Zero();
      for (int e = start[v]; e < start[v + 1]; ++e)
        mean += mesh->vertices.row(nbr[e]);
      mean /= n;
      next.row(v) = mesh->vertices.row(v) + w * (mean - mesh->vertices.row(v));
    }
    mesh->vertices.swap(next);
  };
  for (int it = 0; it < iterations; ++it) {
    pass(lambda);
    pass(mu);
  }
}

double SignedVolume(const TriangleMesh& mesh) {
  double volume = 0;
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0));
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1));
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2));
    volume += a.dot(b.cross(c)) / 6.0;
  }
  return volume;
}

}  // namespace diffustereo

namespace diffustereo {

namespace {

// Corner c of a cell (bit 0: +x, bit 1: +y, bit 2: +z).
size_t CornerIndex(const ScalarGrid& g, int i, int j, int k, int c) {
  return g.Index(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
}

// The cell's faces as corner cycles.
constexpr int kFaces[6][4] = {{0, 2, 6, 4}, {1, 3, 7, 5}, {0, 1, 5, 4},
                              {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 5, 7, 6}};

}  // namespace

int64_t MakeWellComposed(ScalarGrid* grid, float iso) {
  ScalarGrid& g = *grid;
  DS_CHECK(g.nx >= 2 && g.ny >= 2 && g.nz >= 2);
  const int di[6] = {1, -1, 0, 0, 0, 0}, dj[6] = {0, 0, 1, -1, 0, 0},
            dk[6] = {0, 0, 0, 0, 1, -1};
  // Raised half-way to its highest inside neighbour: the surface passes
  // between the two, not through the node (no zero-area faces).
  auto fill = [&](int i, int j, int k) {
    float best = iso;
    for (int n = 0; n < 6; ++n) {
      const int a = i + di[n], b = j + dj[n], c = k + dk[n];
      if (a < 0 || b < 0 || c < 0 || a >= g.nx || b >= g.ny || c >= g.nz)
        continue;
      best = std::max(best, g.values[g.Index(a, b, c)]);
    }
    const float v = best > iso ? iso + 0.5f * (best - iso)
                               : std::nextafter(iso, iso + 1.0f);
    g.values[g.Index(i, j, k)] = std::max(v, std::nextafter(iso, iso + 1.0f));
  };
  int64_t filled = 0;
  for (bool changed = true; changed;) {
    changed = false;
    for (int k = 0; k + 1 < g.nz; ++k)
      for (int j = 0; j + 1 < g.ny; ++j)
        for (int i = 0; i + 1 < g.nx; ++i) {
          int bits = 0;
          for (int c = 0; c < 8; ++c)
            bits |= (g.values[CornerIndex(g, i, j, k, c)] > iso) << c;
          if (bits == 0 || bits == 255) continue;
          auto at = [&](int c) { return g.values[CornerIndex(g, i, j, k, c)]; };
          auto fill_corner = [&](int c) {
            fill(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
            ++filled;
            changed = true;
          };
          int target = -1;
          for (const auto& face : kFaces) {
            const bool a = bits >> face[0] & 1, b = bits >> face[1] & 1,
                       c = bits >> face[2] & 1, d = bits >> face[3] & 1;
            if (a == c && b == d && a != b) {  // checkerboard face
              const int o1 = a ? face[1] : face[0], o2 = a ? face[3] : face[2];
              target = at(o1) > at(o2) ? o1 : o2;
              break;
            }
          }
          const int count = __builtin_popcount(bits);
          if (target < 0 && (count == 2 || count == 6)) {
            for (int c = 0; c < 4 && target < 0; ++c) {
              const int o = 7 - c;
              const bool in_c = bits >> c & 1, in_o = bits >> o & 1;
              if (in_c != in_o) continue;
              if (count == 6 && !in_c) {  // two opposite outside nodes
                target = at(c) > at(o) ? c : o;
              } else if (count == 2 && in_c) {  // two opposite inside nodes
                int best = -1;
                for (int axis = 0; axis < 3; ++axis) {
                  const int n = c ^ (1 << axis);
                  if (best < 0 || at(n) > at(best)) best = n;
                }
                target = best;
              }
            }
          }
          if (target >= 0) fill_corner(target);
        }
  }
  return filled;
}

}  // namespace diffustereo
