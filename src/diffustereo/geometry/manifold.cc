#include "diffustereo/geometry/manifold.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_set>
#include <utility>
#include <vector>

#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace {

using Face = std::array<int, 3>;

uint64_t EdgeKey(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b);
}

bool RepeatsVertex(const Face& f) {
  return f[0] == f[1] || f[1] == f[2] || f[2] == f[0];
}

// Undirected edges and the faces on them, grouped: edges[k] is
// (key, face), sorted by key.
std::vector<std::pair<uint64_t, int>> SortedEdges(
    const std::vector<Face>& faces, const std::vector<char>& alive) {
  std::vector<std::pair<uint64_t, int>> edges;
  edges.reserve(faces.size() * 3);
  for (size_t f = 0; f < faces.size(); ++f) {
    if (!alive[f] || RepeatsVertex(faces[f])) continue;
    for (int k = 0; k < 3; ++k)
      edges.push_back(
          {EdgeKey(faces[f][k], faces[f][(k + 1) % 3]), static_cast<int>(f)});
  }
  std::sort(edges.begin(), edges.end());
  return edges;
}

// Calls body(key, first, last) for every run of equal keys.
template <typename Body>
void ForEachEdge(const std::vector<std::pair<uint64_t, int>>& edges,
                 Body body) {
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    body(edges[i].first, i, j);
    i = j;
  }
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(size_t n) : parent(n) {
    std::iota(parent.begin(), parent.end(), 0);
  }
  int Find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Union(int a, int b) { parent[Find(a)] = Find(b); }
};

int Corner(const Face& f, int v) { return f[0] == v ? 0 : f[1] == v ? 1 : 2; }

// Joins the corners of faces f and g at the ends a, b of their shared edge.
void JoinAcross(const std::vector<Face>& faces, int f, int g, int a, int b,
                UnionFind* corners) {
  corners->Union(3 * f + Corner(faces[f], a), 3 * g + Corner(faces[g], a));
  corners->Union(3 * f + Corner(faces[f], b), 3 * g + Corner(faces[g], b));
}

// Does segment [p, q] cross triangle (a, b, c)? (Moller-Trumbore.)
bool SegmentHitsTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                         const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                         const Eigen::Vector3d& c) {
  const Eigen::Vector3d d = q - p, e1 = b - a, e2 = c - a;
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-30) return false;  // parallel: not counted
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = p - a;
  const double u = s.dot(h) * inv;
  if (u < 0 || u > 1) return false;
  const Eigen::Vector3d qv = s.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < 0 || u + v > 1) return false;
  const double t = e2.dot(qv) * inv;
  return t >= 0 && t <= 1;
}

bool TrianglesIntersect(const std::array<Eigen::Vector3d, 3>& x,
                        const std::array<Eigen::Vector3d, 3>& y) {
  for (int k = 0; k < 3; ++k) {
    if (SegmentHitsTriangle(x[k], x[(k + 1) % 3], y[0], y[1], y[2]))
      return true;
    if (SegmentHitsTriangle(y[k], y[(k + 1) % 3], x[0], x[1], x[2]))
      return true;
  }
  return false;
}

// Can triangles x and y meet? False when y lies strictly on one side of x's
// plane, up to a rounding margin (the exact test below decides the rest).
bool MayIntersect(const std::array<Eigen::Vector3d, 3>& x,
                  const std::array<Eigen::Vector3d, 3>& y) {
  const Eigen::Vector3d n = (x[1] - x[0]).cross(x[2] - x[0]);
  const double scale = n.norm() * ((y[0] - x[0]).norm() + (x[1] - x[0]).norm());
  const double margin = 1e-9 * scale;
  const double d0 = n.dot(y[0] - x[0]), d1 = n.dot(y[1] - x[0]),
               d2 = n.dot(y[2] - x[0]);
  return !((d0 > margin && d1 > margin && d2 > margin) ||
           (d0 < -margin && d1 < -margin && d2 < -margin));
}

// Pairs of faces that share no vertex and intersect (what Open3D's
// IsSelfIntersecting counts), sorted. Faces are hashed into cells of twice
// the mean edge by their bounds; a pair is tested once, in the first cell
// both bounds cover, and only if the bounds overlap. With `moved` (per
// vertex), only pairs with a face on a moved vertex are tested: the others
// cross as they did before.
std::vector<std::pair<int, int>> SelfIntersections(
    const std::vector<Face>& faces, const std::vector<char>& alive,
    const std::vector<Eigen::Vector3d>& positions,
    const std::vector<char>* moved = nullptr) {
  double edge_sum = 0;
  int64_t count = 0;
  for (size_t f = 0; f < faces.size(); ++f)
    if (alive[f])
      for (int k = 0; k < 3; ++k, ++count)
        edge_sum +=
            (positions[faces[f][(k + 1) % 3]] - positions[faces[f][k]]).norm();
  if (count == 0) return {};
  const double cell = 2.0 * edge_sum / count;
  auto coord = [&](double v) {
    return static_cast<int64_t>(std::floor(v / cell)) + (1 << 20);
  };
  std::vector<Eigen::Vector3d> lo(faces.size()), hi(faces.size());
  std::vector<char> active(faces.size(), 1);
  for (size_t f = 0; f < faces.size(); ++f) {
    if (!alive[f] || RepeatsVertex(faces[f])) continue;
    lo[f] = hi[f] = positions[faces[f][0]];
    for (int k = 1; k < 3; ++k) {
      lo[f] = lo[f].cwiseMin(positions[faces[f][k]]);
      hi[f] = hi[f].cwiseMax(positions[faces[f][k]]);
    }
    if (moved)
      active[f] = (*moved)[faces[f][0]] || (*moved)[faces[f][1]] ||
                  (*moved)[faces[f][2]];
  }
  // Packed as the cell hash; far from the origin (2^20 cells) cells alias,
  // which costs tests, never a pair: the owner test compares packed keys.
  auto pack = [](int64_t i, int64_t j, int64_t k) {
    return static_cast<uint64_t>(i) << 42 | static_cast<uint64_t>(j) << 21 |
           static_cast<uint64_t>(k);
  };
  auto for_cells = [&](size_t f, auto visit) {
    for (int64_t i = coord(lo[f].x()); i <= coord(hi[f].x()); ++i)
      for (int64_t j = coord(lo[f].y()); j <= coord(hi[f].y()); ++j)
        for (int64_t k = coord(lo[f].z()); k <= coord(hi[f].z()); ++k)
          visit(pack(i, j, k));
  };
  // Cells that an active face covers (all of them without `moved`).
  std::unordered_set<uint64_t> wanted;
  if (moved)
    for (size_t f = 0; f < faces.size(); ++f)
      if (alive[f] && !RepeatsVertex(faces[f]) && active[f])
        for_cells(f, [&](uint64_t key) { wanted.insert(key); });
  std::vector<std::pair<uint64_t, int>> entries;
  for (size_t f = 0; f < faces.size(); ++f) {
    if (!alive[f] || RepeatsVertex(faces[f])) continue;
    for_cells(f, [&](uint64_t key) {
      if (!moved || wanted.count(key))
        entries.push_back({key, static_cast<int>(f)});
    });
  }
  std::sort(entries.begin(), entries.end());
  std::vector<size_t> starts;
  for (size_t i = 0; i < entries.size(); ++i)
    if (i == 0 || entries[i].first != entries[i - 1].first) starts.push_back(i);
  starts.push_back(entries.size());
  std::vector<std::vector<std::pair<int, int>>> found(NumThreads());
  ParallelFor(static_cast<int64_t>(starts.size()) - 1, [&](int64_t c) {
    const size_t i = starts[c], j = starts[c + 1];
    const uint64_t key = entries[i].first;
    std::vector<std::pair<int, int>>& hits = found[ThreadIndex()];
    for (size_t a = i; a < j; ++a)
      for (size_t b = a + 1; b < j; ++b) {
        const int fa = entries[a].second, fb = entries[b].second;
        if (!active[fa] && !active[fb]) continue;
        if ((lo[fa].array() > hi[fb].array()).any() ||
            (lo[fb].array() > hi[fa].array()).any())
          continue;
        const Eigen::Vector3d first = lo[fa].cwiseMax(lo[fb]);
        if (pack(coord(first.x()), coord(first.y()), coord(first.z())) != key)
          continue;  // tested in that cell
        const Face& x = faces[fa];
        const Face& y = faces[fb];
        bool shared = false;
        for (int u : x)
          for (int v : y) shared |= u == v;
        if (shared) continue;
        const std::array<Eigen::Vector3d, 3> px = {
            positions[x[0]], positions[x[1]], positions[x[2]]};
        const std::array<Eigen::Vector3d, 3> py = {
            positions[y[0]], positions[y[1]], positions[y[2]]};
        if (MayIntersect(px, py) && MayIntersect(py, px) &&
            TrianglesIntersect(px, py))
          hits.push_back({std::min(fa, fb), std::max(fa, fb)});
      }
  });
  std::vector<std::pair<int, int>> hits;
  for (const auto& h : found) hits.insert(hits.end(), h.begin(), h.end());
  std::sort(hits.begin(), hits.end());
  hits.erase(std::unique(hits.begin(), hits.end()), hits.end());
  return hits;
}

class Repair {
 public:
  Repair(TriangleMesh* mesh, double separation_m)
      : mesh_(mesh), separation_m_(separation_m) {
    faces_.resize(mesh->NumFaces());
    for (int f = 0; f < mesh->NumFaces(); ++f)
      faces_[f] = {mesh->faces(f, 0), mesh->faces(f, 1), mesh->faces(f, 2)};
    alive_.assign(faces_.size(), 1);
    positions_.resize(mesh->NumVertices());
    for (int v = 0; v < mesh->NumVertices(); ++v)
      positions_[v] = mesh->vertices.row(v).transpose();
  }

  ManifoldRepairStats Run() {
    FillHoles();
    DropEmptyComponents();
    RemoveDegenerateFaces();
    SplitFans();
    SplitEdgesBetweenSheets();
    Untangle();
    if (stats_.Changes() > 0) Write();
    return stats_;
  }

 private:
  Eigen::Vector3d AreaNormal(const Face& f) const {
    return 0.5 * (positions_[f[1]] - positions_[f[0]])
                     .cross(positions_[f[2]] - positions_[f[0]]);
  }

  // Boundary loops (Poisson leaves a few small ones where the surface is
  // clamped onto the hull's soles): a fan from the loop's centroid.
  void FillHoles() {
    const auto edges = SortedEdges(faces_, alive_);
    std::vector<int> next(positions_.size(), -1);
    std::vector<int> starts;
    bool clean = true;
    ForEachEdge(edges, [&](uint64_t, size_t first, size_t last) {
      if (last - first != 1) return;
      const Face& f = faces_[edges[first].second];
      const int a = static_cast<int>(edges[first].first >> 32);
      const int b = static_cast<int>(edges[first].first & 0xffffffffu);
      const int k = Corner(f, a);
      // The hole runs against the face: b -> a if the face has a -> b.
      const int from = f[(k + 1) % 3] == b ? b : a, to = from == b ? a : b;
      if (next[from] >= 0) clean = false;  // two holes meet at a vertex
      next[from] = to;
      starts.push_back(from);
    });
    if (!clean) return;  // leave it to be reported
    std::vector<char> done(positions_.size(), 0);
    for (int start : starts) {
      if (done[start]) continue;
      std::vector<int> loop;
      for (int v = start; v >= 0 && !done[v]; v = next[v]) {
        done[v] = 1;
        loop.push_back(v);
      }
      if (loop.size() < 3 || next[loop.back()] != start) continue;
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      for (int v : loop) centre += positions_[v];
      const int c = static_cast<int>(positions_.size());
      positions_.push_back(centre / loop.size());
      copied_from_.push_back(loop.front());
      for (size_t i = 0; i < loop.size(); ++i) {
        faces_.push_back({loop[i], loop[(i + 1) % loop.size()], c});
        alive_.push_back(1);
      }
      ++stats_.filled_holes;
    }
  }

  // Faces below this area are degenerate (AnalyzeTopology's bound).
  double DegenerateAreaBound() const {
    double total = 0;
    for (const Face& f : faces_) total += AreaNormal(f).norm();
    return kDegenerateRelativeArea * total / std::max<size_t>(1, faces_.size());
  }

  // Components with nothing inside: closed with fewer than the four faces
  // of the smallest closed surface, or every face of zero area (a tiny
  // Poisson blob pressed onto the hull becomes two back-to-back faces,
  // which no collapse or flip can mend and whose crossings with the surface
  // no smoothing undoes). A small open patch is kept.
  void DropEmptyComponents() {
    const double bound = DegenerateAreaBound();
    UnionFind vertices(positions_.size());
    for (size_t f = 0; f < faces_.size(); ++f)
      if (alive_[f]) {
        vertices.Union(faces_[f][0], faces_[f][1]);
        vertices.Union(faces_[f][0], faces_[f][2]);
      }
    std::vector<int> faces(positions_.size(), 0), solid(positions_.size(), 0);
    std::vector<char> open(positions_.size(), 0);
    for (size_t f = 0; f < faces_.size(); ++f)
      if (alive_[f]) {
        const int root = vertices.Find(faces_[f][0]);
        ++faces[root];
        solid[root] += AreaNormal(faces_[f]).norm() >= bound;
      }
    const auto edges = SortedEdges(faces_, alive_);
    ForEachEdge(edges, [&](uint64_t, size_t first, size_t last) {
      if (last - first == 1)
        open[vertices.Find(faces_[edges[first].second][0])] = 1;
    });
    for (size_t f = 0; f < faces_.size(); ++f) {
      if (!alive_[f]) continue;
      const int root = vertices.Find(faces_[f][0]);
      if (solid[root] > 0 && (open[root] || faces[root] >= 4)) continue;
      alive_[f] = 0;
      ++stats_.dropped_faces;
    }
  }

  void RemoveDegenerateFaces() {
    const double bound = DegenerateAreaBound();
    double edge_sum = 0;
    for (const Face& f : faces_)
      for (int k = 0; k < 3; ++k)
        edge_sum += (positions_[f[(k + 1) % 3]] - positions_[f[k]]).norm();
    short_edge_ = 0.01 * edge_sum / std::max<size_t>(1, 3 * faces_.size());
    for (int round = 0; round < 64; ++round) {
      std::vector<std::vector<int>> vertex_faces(positions_.size());
      for (size_t f = 0; f < faces_.size(); ++f)
        if (alive_[f])
          for (int v : faces_[f]) vertex_faces[v].push_back(f);
      const auto edges = SortedEdges(faces_, alive_);
      std::vector<char> touched(positions_.size(), 0);
      bool pending = false, changed = false;
      for (size_t f = 0; f < faces_.size(); ++f) {
        if (!alive_[f]) continue;
        if (RepeatsVertex(faces_[f])) {
          alive_[f] = 0;
          ++stats_.dropped_faces;
          changed = true;
          continue;
        }
        const Face face = faces_[f];
        const bool flat = AreaNormal(face).norm() < bound;
        if (!flat && ShortestEdge(face) >= short_edge_) continue;
        if (touched[face[0]] || touched[face[1]] || touched[face[2]]) {
          pending = true;  // next round, with fresh adjacency
          continue;
        }
        if (TryCollapse(face, vertex_faces, &touched) ||
            (flat && TryFlip(static_cast<int>(f), edges, &touched)))
          changed = true;
      }
      if (!changed && !pending) break;
      if (!changed) break;  // what is left cannot be fixed locally
    }
  }

  double ShortestEdge(const Face& f) const {
    double shortest = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k)
      shortest = std::min(
          shortest, (positions_[f[(k + 1) % 3]] - positions_[f[k]]).norm());
    return shortest;
  }

  // Coincident corners, or an edge far shorter than the others (Poisson's
  // marching cubes leaves near-duplicate vertices whose slivers other tools
  // count as self-intersections): merge the shortest edge's ends if that
  // keeps the neighbourhood a disk (the link condition).
  bool TryCollapse(const Face& face,
                   const std::vector<std::vector<int>>& vertex_faces,
                   std::vector<char>* touched) {
    double len[3];
    for (int k = 0; k < 3; ++k)
      len[k] = (positions_[face[(k + 1) % 3]] - positions_[face[k]]).norm();
    const int s = static_cast<int>(std::min_element(len, len + 3) - len);
    const double longest = *std::max_element(len, len + 3);
    if (len[s] > std::max(1e-3 * longest, short_edge_)) return false;
    const int u = face[s], v = face[(s + 1) % 3];
    auto neighbours = [&](int x) {
      std::vector<int> out;
      for (int g : vertex_faces[x])
        for (int w : faces_[g])
          if (w != x) out.push_back(w);
      std::sort(out.begin(), out.end());
      out.erase(std::unique(out.begin(), out.end()), out.end());
      return out;
    };
    const std::vector<int> nu = neighbours(u), nv = neighbours(v);
    std::vector<int> common;
    std::set_intersection(nu.begin(), nu.end(), nv.begin(), nv.end(),
                          std::back_inserter(common));
    int shared_faces = 0;
    for (int g : vertex_faces[u])
      shared_faces += std::count(faces_[g].begin(), faces_[g].end(), v) > 0;
    if (shared_faces != 2 || common.size() != 2) return false;
    positions_[u] = 0.5 * (positions_[u] + positions_[v]);
    for (int g : vertex_faces[v]) {
      for (int& w : faces_[g])
        if (w == v) w = u;
      if (RepeatsVertex(faces_[g])) {
        alive_[g] = 0;
        ++stats_.dropped_faces;
      }
    }
    for (int x : {u, v}) {
      for (int g : vertex_faces[x])
        for (int w : faces_[g]) (*touched)[w] = 1;
      (*touched)[x] = 1;
    }
    ++stats_.collapsed_edges;
    return true;
  }

  // Collinear corners: flip the longest edge with the face across it.
  bool TryFlip(int f, const std::vector<std::pair<uint64_t, int>>& edges,
               std::vector<char>* touched) {
    const Face face = faces_[f];
    double len[3];
    for (int k = 0; k < 3; ++k)
      len[k] = (positions_[face[(k + 1) % 3]] - positions_[face[k]]).norm();
    const int k = static_cast<int>(std::max_element(len, len + 3) - len);
    const int a = face[k], b = face[(k + 1) % 3], c = face[(k + 2) % 3];
    auto faces_on = [&](int x, int y) {
      std::vector<int> out;
      auto it = std::lower_bound(edges.begin(), edges.end(),
                                 std::make_pair(EdgeKey(x, y), -1));
      for (; it != edges.end() && it->first == EdgeKey(x, y); ++it)
        if (alive_[it->second]) out.push_back(it->second);
      return out;
    };
    const std::vector<int> on = faces_on(a, b);
    if (on.size() != 2) return false;
    const int g = on[0] == f ? on[1] : on[0];
    const Face other = faces_[g];
    const int ka = Corner(other, a);
    if (other[(ka + 2) % 3] != b) return false;  // not b -> a: misoriented
    const int d = other[(ka + 1) % 3];
    if (d == c || !faces_on(c, d).empty()) return false;
    faces_[f] = {c, a, d};
    faces_[g] = {c, d, b};
    for (int x : {a, b, c, d}) (*touched)[x] = 1;
    ++stats_.flipped_edges;
    return true;
  }

  // Pairs the faces around a non-manifold edge (a, b) that bound the same
  // inside wedge: neighbours in angle around the edge that run along it in
  // opposite directions, choosing, of the two ways to pair them, the one
  // whose wedges lie inside by the faces' normals. Empty if neither works.
  std::vector<std::pair<int, int>> PairAroundEdge(
      int a, int b, const std::vector<int>& around) const {
    const Eigen::Vector3d e = (positions_[b] - positions_[a]).normalized();
    const Eigen::Vector3d u = e.unitOrthogonal(), w = e.cross(u);
    struct Wing {
      double angle;
      int face;
      bool forward;         // the face runs a -> b
      bool normal_forward;  // outward normal towards increasing angle
    };
    std::vector<Wing> wings;
    for (int f : around) {
      const Face& face = faces_[f];
      const int ka = Corner(face, a);
      const int c = face[0] != a && face[0] != b   ? face[0]
                    : face[1] != a && face[1] != b ? face[1]
                                                   : face[2];
      Eigen::Vector3d r = positions_[c] - positions_[a];
      r -= r.dot(e) * e;
      const double angle = std::atan2(r.dot(w), r.dot(u));
      const Eigen::Vector3d tangent = e.cross(r.normalized());
      wings.push_back({angle, f, face[(ka + 1) % 3] == b,
                       AreaNormal(face).dot(tangent) > 0});
    }
    std::sort(wings.begin(), wings.end(),
              [](const Wing& x, const Wing& y) { return x.angle < y.angle; });
    const size_t n = wings.size();
    if (n % 2) return {};
    std::vector<std::pair<int, int>> best;
    int best_inside = -1;
    for (size_t offset = 0; offset < 2; ++offset) {
      std::vector<std::pair<int, int>> pairs;
      int inside = 0;
      for (size_t i = offset; i < n + offset; i += 2) {
        const Wing& x = wings[i % n];
        const Wing& y = wings[(i + 1) % n];
        if (x.forward == y.forward) break;
        inside += !x.normal_forward && y.normal_forward;
        pairs.push_back({x.face, y.face});
      }
      if (pairs.size() == n / 2 && inside > best_inside) {
        best = pairs;
        best_inside = inside;
      }
    }
    return best;
  }

  void SplitFans() {
    const auto edges = SortedEdges(faces_, alive_);
    UnionFind corners(faces_.size() * 3);
    ForEachEdge(edges, [&](uint64_t key, size_t first, size_t last) {
      const int a = static_cast<int>(key >> 32);
      const int b = static_cast<int>(key & 0xffffffffu);
      if (last - first == 2) {
        JoinAcross(faces_, edges[first].second, edges[first + 1].second, a, b,
                   &corners);
      } else if (last - first > 2) {
        std::vector<int> around;
        for (size_t i = first; i < last; ++i) around.push_back(edges[i].second);
        for (const auto& [f, g] : PairAroundEdge(a, b, around))
          JoinAcross(faces_, f, g, a, b, &corners);
      }
    });
    // Per vertex, one copy per fan of corners.
    std::vector<std::vector<int>> vertex_corners(positions_.size());
    for (size_t f = 0; f < faces_.size(); ++f)
      if (alive_[f])
        for (int k = 0; k < 3; ++k)
          vertex_corners[faces_[f][k]].push_back(static_cast<int>(3 * f + k));
    const size_t original = positions_.size();
    for (size_t v = 0; v < original; ++v) {
      std::vector<std::pair<int, int>> fans;  // (root, corner)
      for (int c : vertex_corners[v]) fans.push_back({corners.Find(c), c});
      std::sort(fans.begin(), fans.end());
      if (fans.empty() || fans.front().first == fans.back().first) continue;
      const Eigen::Vector3d p = positions_[v];
      for (size_t i = 0; i < fans.size();) {
        size_t j = i;
        Eigen::Vector3d normal = Eigen::Vector3d::Zero();
        while (j < fans.size() && fans[j].first == fans[i].first)
          normal += AreaNormal(faces_[fans[j++].second / 3]);
        int index = static_cast<int>(v);
        if (i > 0) {
          index = static_cast<int>(positions_.size());
          positions_.push_back(p);
          copied_from_.push_back(static_cast<int>(v));
          ++stats_.split_vertices;
        }
        if (normal.norm() > 0)
          positions_[index] = p - separation_m_ * normal.normalized();
        for (size_t k = i; k < j; ++k)
          faces_[fans[k].second / 3][fans[k].second % 3] = index;
        i = j;
      }
    }
  }

  // Where two sheets still share an edge after the vertex split (their fans
  // are joined around both ends), every sheet but one gets a vertex of its
  // own in the middle of the edge, moved into its inside.
  void SplitEdgesBetweenSheets() {
    const auto edges = SortedEdges(faces_, alive_);
    std::vector<std::pair<int, int>> splits;  // (face, face) per sheet
    std::vector<std::pair<int, int>> ends;
    ForEachEdge(edges, [&](uint64_t key, size_t first, size_t last) {
      if (last - first <= 2) return;
      const int a = static_cast<int>(key >> 32);
      const int b = static_cast<int>(key & 0xffffffffu);
      std::vector<int> around;
      for (size_t i = first; i < last; ++i) around.push_back(edges[i].second);
      const auto pairs = PairAroundEdge(a, b, around);
      for (size_t p = 1; p < pairs.size(); ++p) {
        splits.push_back(pairs[p]);
        ends.push_back({a, b});
      }
    });
    std::vector<char> changed(faces_.size(), 0);
    for (size_t i = 0; i < splits.size(); ++i) {
      const auto [f, g] = splits[i];
      if (changed[f] || changed[g]) continue;  // one split per face per pass
      const auto [a, b] = ends[i];
      const Eigen::Vector3d normal =
          AreaNormal(faces_[f]) + AreaNormal(faces_[g]);
      const int m = static_cast<int>(positions_.size());
      positions_.push_back(0.5 * (positions_[a] + positions_[b]) -
                           separation_m_ * normal.normalized());
      copied_from_.push_back(a);
      for (int h : {f, g}) {
        const Face face = faces_[h];
        const int ka = Corner(face, a);
        // Rotate so the shared edge is (x, y) = (face[j], face[j + 1]).
        const int j = face[(ka + 1) % 3] == b ? ka : (ka + 2) % 3;
        const int x = face[j], y = face[(j + 1) % 3], z = face[(j + 2) % 3];
        faces_[h] = {x, m, z};
        faces_.push_back({m, y, z});
        alive_.push_back(1);
        changed[h] = 1;
      }
      ++stats_.split_edges;
    }
  }

  // Where faces cross (folds left by clamping onto the hull, a hole's fan
  // over a concave loop), the vertices of the crossing faces move half-way
  // to their neighbours' mean until nothing crosses.
  void Untangle() {
    std::vector<std::vector<int>> neighbours;
    std::vector<char> mark;  // the vertices moved in the last round
    for (int round = 0; round < 60; ++round) {
      // Only faces on moved vertices can cross anew or stop crossing, and
      // every crossing face's vertices move: later rounds test only those.
      const auto hits = SelfIntersections(faces_, alive_, positions_,
                                          round > 0 ? &mark : nullptr);
      if (hits.empty()) return;
      if (neighbours.empty()) {
        neighbours.resize(positions_.size());
        for (size_t f = 0; f < faces_.size(); ++f)
          if (alive_[f])
            for (int k = 0; k < 3; ++k) {
              neighbours[faces_[f][k]].push_back(faces_[f][(k + 1) % 3]);
              neighbours[faces_[f][(k + 1) % 3]].push_back(faces_[f][k]);
            }
      }
      mark.assign(positions_.size(), 0);
      for (const auto& [f, g] : hits)
        for (int h : {f, g})
          for (int v : faces_[h]) mark[v] = 1;
      std::vector<Eigen::Vector3d> moved = positions_;
      for (size_t v = 0; v < positions_.size(); ++v) {
        if (!mark[v] || neighbours[v].empty()) continue;
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (int w : neighbours[v]) mean += positions_[w];
        mean /= neighbours[v].size();
        moved[v] = positions_[v] + 0.5 * (mean - positions_[v]);
        ++stats_.smoothed_vertices;
      }
      positions_ = moved;
    }
  }

  void Write() {
    TriangleMesh out;
    const int nv = static_cast<int>(positions_.size());
    out.vertices.resize(nv, 3);
    for (int v = 0; v < nv; ++v) out.vertices.row(v) = positions_[v];
    auto extend = [&](const MatrixX3dR& in, MatrixX3dR* to) {
      if (in.rows() == 0) return;
      to->resize(nv, 3);
      to->topRows(in.rows()) = in;
      for (size_t i = 0; i < copied_from_.size(); ++i)
        to->row(in.rows() + i) = in.row(copied_from_[i]);
    };
    extend(mesh_->vertex_colors, &out.vertex_colors);
    extend(mesh_->vertex_normals, &out.vertex_normals);
    int alive = 0;
    for (char a : alive_) alive += a;
    out.faces.resize(alive, 3);
    int row = 0;
    for (size_t f = 0; f < faces_.size(); ++f)
      if (alive_[f])
        out.faces.row(row++) << faces_[f][0], faces_[f][1], faces_[f][2];
    *mesh_ = RemoveUnreferencedVertices(out);
  }

  TriangleMesh* mesh_;
  double separation_m_;
  double short_edge_ = 0;  // edges below this are collapsed
  std::vector<Face> faces_;
  std::vector<char> alive_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<int> copied_from_;  // source of each vertex past the original
  ManifoldRepairStats stats_;
};

}  // namespace

namespace {

// `crossings`: also count self-intersections, the costly part.
MeshTopology Topology(const TriangleMesh& mesh, double relative_area,
                      bool crossings) {
  MeshTopology t;
  std::vector<Face> faces(mesh.NumFaces());
  double total = 0;
  std::vector<double> area(mesh.NumFaces());
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    faces[f] = {mesh.faces(f, 0), mesh.faces(f, 1), mesh.faces(f, 2)};
    const Eigen::Vector3d p0 = mesh.vertices.row(faces[f][0]).transpose();
    area[f] = 0.5 * (mesh.vertices.row(faces[f][1]).transpose() - p0)
                        .cross(mesh.vertices.row(faces[f][2]).transpose() - p0)
                        .norm();
    total += area[f];
  }
  const double bound = relative_area * total / std::max(1, mesh.NumFaces());
  for (int f = 0; f < mesh.NumFaces(); ++f)
    t.degenerate_faces += RepeatsVertex(faces[f]) || area[f] < bound;
  const std::vector<char> alive(faces.size(), 1);
  const auto edges = SortedEdges(faces, alive);
  UnionFind corners(faces.size() * 3);
  ForEachEdge(edges, [&](uint64_t key, size_t first, size_t last) {
    const size_t n = last - first;
    t.boundary_edges += n == 1;
    t.nonmanifold_edges += n > 2;
    if (n == 2)
      JoinAcross(faces, edges[first].second, edges[first + 1].second,
                 static_cast<int>(key >> 32),
                 static_cast<int>(key & 0xffffffffu), &corners);
  });
  std::vector<Eigen::Vector3d> positions(mesh.NumVertices());
  for (int v = 0; v < mesh.NumVertices(); ++v)
    positions[v] = mesh.vertices.row(v).transpose();
  if (crossings)
    t.self_intersections =
        static_cast<int64_t>(SelfIntersections(faces, alive, positions).size());
  std::vector<int> root(mesh.NumVertices(), -1);
  std::vector<char> counted(mesh.NumVertices(), 0);
  for (size_t f = 0; f < faces.size(); ++f) {
    if (RepeatsVertex(faces[f])) continue;
    for (int k = 0; k < 3; ++k) {
      const int v = faces[f][k], r = corners.Find(static_cast<int>(3 * f + k));
      if (root[v] < 0) {
        root[v] = r;
      } else if (root[v] != r && !counted[v]) {
        counted[v] = 1;
        ++t.nonmanifold_vertices;
      }
    }
  }
  return t;
}

}  // namespace

MeshTopology AnalyzeTopology(const TriangleMesh& mesh, double relative_area) {
  return Topology(mesh, relative_area, true);
}

ManifoldRepairStats& ManifoldRepairStats::operator+=(
    const ManifoldRepairStats& o) {
  collapsed_edges += o.collapsed_edges;
  flipped_edges += o.flipped_edges;
  dropped_faces += o.dropped_faces;
  split_vertices += o.split_vertices;
  split_edges += o.split_edges;
  filled_holes += o.filled_holes;
  smoothed_vertices += o.smoothed_vertices;
  return *this;
}

ManifoldRepairStats RepairManifold(TriangleMesh* mesh, double separation_m) {
  DS_CHECK(!mesh->HasUvs());
  ManifoldRepairStats total;
  // A pass can leave work for the next (a collapse next to a split), so
  // repeat while it changes something and the mesh is not yet clean.
  for (int pass = 0; pass < 4 && mesh->NumFaces() > 0; ++pass) {
    if (pass > 0 &&
        Topology(*mesh, kDegenerateRelativeArea, false).IsClosedManifold())
      break;
    const ManifoldRepairStats s = Repair(mesh, separation_m).Run();
    total += s;
    if (s.Changes() == 0) break;
  }
  return total;
}

}  // namespace diffustereo
