#include "diffustereo/texture/view_selection.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void ViewSelectionOptions::Check() const {
  if (!(min_cos >= 0 && min_cos < 1))
    Fail("texture: min_cos must be in [0, 1), got {}", min_cos);
  if (!(depth_tolerance_m > 0))
    Fail("texture: depth tolerance must be > 0 m, got {}", depth_tolerance_m);
  if (mask_erode_px < 0)
    Fail("texture: mask erosion must be >= 0 px, got {}", mask_erode_px);
  if (!(smoothness >= 0))
    Fail("texture: smoothness must be >= 0, got {}", smoothness);
  if (!(relaxed_weight >= 0 && relaxed_weight < 1))
    Fail("texture: relaxed_weight must be in [0, 1), got {}", relaxed_weight);
  if (bp_iterations < 0 || icm_sweeps < 0)
    Fail("texture: iteration counts must be >= 0");
}

FaceAdjacency ComputeFaceAdjacency(const TriangleMesh& mesh) {
  const int nf = mesh.NumFaces();
  // (edge key, face) pairs sorted by key: faces sharing an edge are adjacent.
  std::vector<std::pair<int64_t, int>> edges;
  edges.reserve(3 * static_cast<size_t>(nf));
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int64_t a = mesh.faces(f, k), b = mesh.faces(f, (k + 1) % 3);
      edges.emplace_back(std::min(a, b) << 32 | std::max(a, b), f);
    }
  std::sort(edges.begin(), edges.end());
  std::vector<std::vector<int>> lists(nf);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    for (size_t p = i; p < j; ++p)
      for (size_t q = p + 1; q < j; ++q)
        if (edges[p].second != edges[q].second) {
          lists[edges[p].second].push_back(edges[q].second);
          lists[edges[q].second].push_back(edges[p].second);
        }
    i = j;
  }
  FaceAdjacency adjacency;
  adjacency.start.assign(nf + 1, 0);
  for (int f = 0; f < nf; ++f) {
    std::sort(lists[f].begin(), lists[f].end());
    lists[f].erase(std::unique(lists[f].begin(), lists[f].end()),
                   lists[f].end());
    adjacency.start[f + 1] =
        adjacency.start[f] + static_cast<int>(lists[f].size());
  }
  adjacency.neighbors.reserve(adjacency.start[nf]);
  for (const auto& list : lists)
    adjacency.neighbors.insert(adjacency.neighbors.end(), list.begin(),
                               list.end());
  return adjacency;
}

std::vector<float> ComputeFaceViewQuality(const std::vector<TextureView>& views,
                                          const TriangleMesh& mesh,
                                          const ViewSelectionOptions& options) {
  options.Check();
  const int nf = mesh.NumFaces(), nv = static_cast<int>(views.size());
  std::vector<float> quality(static_cast<size_t>(nf) * nv, 0.f);
  if (nf == 0 || nv == 0) return quality;
  // 1 where view v sees face f strictly.
  std::vector<uint8_t> strict_seen(quality.size(), 0);
  const RayCaster caster(mesh);
  const MatrixX3dR normals = mesh.FaceNormals();
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  render.num_threads = options.num_threads;
  for (int v = 0; v < nv; ++v) {
    const TextureView& view = views[v];
    const Camera& cam = view.camera;
    const cv::Mat depth = caster.Render(cam, render).depth_m;
    cv::Mat mask;
    if (!view.mask.empty() && options.mask_erode_px > 0)
      cv::erode(view.mask, mask,
                cv::getStructuringElement(
                    cv::MORPH_RECT, cv::Size(2 * options.mask_erode_px + 1,
                                             2 * options.mask_erode_px + 1)));
    else
      mask = view.mask;
    const Eigen::Vector3d center = cam.Center();
    const double focal = 0.5 * (cam.FocalX() + cam.FocalY());
    ParallelFor(
        nf,
        [&](int64_t f) {
          const Eigen::Vector3d n = normals.row(f).transpose();
          Eigen::Vector3d p[3];
          for (int k = 0; k < 3; ++k)
            p[k] = mesh.vertices.row(mesh.faces(f, k)).transpose();
          const Eigen::Vector3d c = (p[0] + p[1] + p[2]) / 3;
          const Eigen::Vector3d to_cam = center - c;
          const double cos = n.dot(to_cam) / to_cam.norm();
          if (!(cos > options.min_cos)) return;
          Eigen::Vector2d px[3];
          for (int k = 0; k < 3; ++k)
            if (!cam.ProjectIfInFront(p[k], &px[k])) return;
          const double area =
              0.5 * std::abs((px[1] - px[0]).x() * (px[2] - px[0]).y() -
                             (px[1] - px[0]).y() * (px[2] - px[0]).x());
          const double slope = std::sqrt(1 - cos * cos) / cos;
          // Unoccluded and inside `m` at world point s.
          auto passes = [&](const Eigen::Vector3d& s, const cv::Mat& m) {
            const Eigen::Vector3d s_cam = cam.CamFromWorld(s);
            const Eigen::Vector2d q = cam.Project(s);
            // Rejects non-finite projections too, before the casts.
            if (!(q.x() > -0.5 && q.x() < cam.width - 0.5 && q.y() > -0.5 &&
                  q.y() < cam.height - 0.5))
              return false;
            const int x = static_cast<int>(std::lround(q.x()));
            const int y = static_cast<int>(std::lround(q.y()));
            if (x < 0 || y < 0 || x >= cam.width || y >= cam.height)
              return false;
            if (!m.empty() && m.at<uint8_t>(y, x) == 0) return false;
            const double d = depth.at<float>(y, x);
            const double tol =
                options.depth_tolerance_m + s_cam.z() / focal * slope;
            return d > 0 && std::abs(d - s_cam.z()) <= tol;
          };
          // Strict: the centroid and the corners pulled a third towards it
          // (inside the face, so the depth test does not hit the
          // neighbours' edges), in the eroded mask.
          const Eigen::Vector3d samples[4] = {
              c, (2 * p[0] + c) / 3, (2 * p[1] + c) / 3, (2 * p[2] + c) / 3};
          bool strict = true;
          for (const Eigen::Vector3d& s : samples)
            strict = strict && passes(s, mask);
          if (strict) {
            quality[f * nv + v] = static_cast<float>(area * cos);
            strict_seen[f * nv + v] = 1;
          } else if (passes(c, view.mask)) {
            // Relaxed: the centroid alone, in the mask as given. Thin parts
            // (fingers, limbs at low resolution) and mesh borders beyond
            // the silhouette get a colour instead of none; zeroed below
            // where a view sees the face strictly.
            quality[f * nv + v] =
                static_cast<float>(options.relaxed_weight * area * cos);
          }
        },
        options.num_threads);
  }
  // The relaxed tier only paints faces no view sees strictly: a small
  // relaxed quality could still win over a strict one through the Potts
  // term.
  for (int f = 0; f < nf; ++f) {
    const uint8_t* seen = &strict_seen[static_cast<size_t>(f) * nv];
    if (std::find(seen, seen + nv, 1) == seen + nv) continue;
    for (int v = 0; v < nv; ++v)
      if (!seen[v]) quality[static_cast<size_t>(f) * nv + v] = 0.f;
  }
  return quality;
}

namespace {

// Data costs #F x L: 1 - q / max q for the views that see a face, kInfeasible
// for the others.
constexpr float kInfeasible = 1e3f;

std::vector<float> DataCosts(const std::vector<float>& quality, int nv,
                             std::vector<int>* labels) {
  const int nf = static_cast<int>(quality.size() / std::max(nv, 1));
  std::vector<float> cost(quality.size(), kInfeasible);
  labels->assign(nf, -1);
  for (int f = 0; f < nf; ++f) {
    const float* q = &quality[static_cast<size_t>(f) * nv];
    const float best = *std::max_element(q, q + nv);
    if (!(best > 0)) continue;
    for (int v = 0; v < nv; ++v)
      if (q[v] > 0) cost[f * nv + v] = 1.f - q[v] / best;
    (*labels)[f] = static_cast<int>(std::max_element(q, q + nv) - q);
  }
  return cost;
}

}  // namespace

std::vector<int> SelectViews(const std::vector<float>& quality, int nv,
                             const FaceAdjacency& adjacency,
                             const ViewSelectionOptions& options) {
  options.Check();
  DS_CHECK(nv > 0 && quality.size() % nv == 0);
  const int nf = static_cast<int>(quality.size() / nv);
  DS_CHECK(static_cast<int>(adjacency.start.size()) == nf + 1);
  std::vector<int> labels;
  const std::vector<float> cost = DataCosts(quality, nv, &labels);
  const float lambda = static_cast<float>(options.smoothness);
  const std::vector<int>& nb = adjacency.neighbors;
  const std::vector<int>& start = adjacency.start;

  // Min-sum loopy BP with the O(L) Potts update. msg[j * L + l] is the message
  // into face f from nb[j] (j in f's slots); rev[j] is the slot of f in nb[j].
  if (options.bp_iterations > 0) {
    std::vector<int> rev(nb.size(), -1);
    for (int f = 0; f < nf; ++f)
      for (int j = start[f]; j < start[f + 1]; ++j) {
        const int g = nb[j];
        for (int k = start[g]; k < start[g + 1]; ++k)
          if (nb[k] == f) rev[j] = k;
      }
    std::vector<float> msg(nb.size() * nv, 0.f), belief(nv), h(nv);
    for (int it = 0; it < options.bp_iterations; ++it) {
      const bool forward = it % 2 == 0;  // alternate sweeps spread faster
      for (int i = 0; i < nf; ++i) {
        const int f = forward ? i : nf - 1 - i;
        if (labels[f] < 0) continue;
        for (int l = 0; l < nv; ++l) belief[l] = cost[f * nv + l];
        for (int j = start[f]; j < start[f + 1]; ++j)
          if (labels[nb[j]] >= 0)
            for (int l = 0; l < nv; ++l) belief[l] += msg[j * nv + l];
        for (int j = start[f]; j < start[f + 1]; ++j) {
          if (labels[nb[j]] < 0) continue;
          float lowest = std::numeric_limits<float>::max();
          for (int l = 0; l < nv; ++l) {
            h[l] = belief[l] - msg[j * nv + l];
            lowest = std::min(lowest, h[l]);
          }
          float* out = &msg[static_cast<size_t>(rev[j]) * nv];
          for (int l = 0; l < nv; ++l)
            out[l] = std::min(h[l], lowest + lambda) - lowest;
        }
      }
    }
    for (int f = 0; f < nf; ++f) {
      if (labels[f] < 0) continue;
      for (int l = 0; l < nv; ++l) belief[l] = cost[f * nv + l];
      for (int j = start[f]; j < start[f + 1]; ++j)
        if (labels[nb[j]] >= 0)
          for (int l = 0; l < nv; ++l) belief[l] += msg[j * nv + l];
      const int best = static_cast<int>(
          std::min_element(belief.begin(), belief.end()) - belief.begin());
      if (cost[f * nv + best] < kInfeasible) labels[f] = best;
    }
  }
  // ICM: each face takes its best label given its neighbours'; never worse.
  std::vector<float> local(nv);
  for (int sweep = 0; sweep < options.icm_sweeps; ++sweep) {
    int changed = 0;
    for (int f = 0; f < nf; ++f) {
      if (labels[f] < 0) continue;
      for (int l = 0; l < nv; ++l) local[l] = cost[f * nv + l];
      for (int j = start[f]; j < start[f + 1]; ++j) {
        const int lg = labels[nb[j]];
        if (lg < 0) continue;
        local[lg] -= lambda;  // Potts, up to a constant per face
      }
      const int best = static_cast<int>(
          std::min_element(local.begin(), local.end()) - local.begin());
      if (local[best] < local[labels[f]] && cost[f * nv + best] < kInfeasible) {
        labels[f] = best;
        ++changed;
      }
    }
    if (changed == 0) break;
  }
  return labels;
}

double LabelingEnergy(const std::vector<float>& quality, int nv,
                      const FaceAdjacency& adjacency,
                      const std::vector<int>& labels, double smoothness) {
  std::vector<int> unused;
  const std::vector<float> cost = DataCosts(quality, nv, &unused);
  double energy = 0;
  for (int f = 0; f < static_cast<int>(labels.size()); ++f) {
    if (labels[f] < 0) continue;
    energy += cost[f * nv + labels[f]];
    for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j) {
      const int g = adjacency.neighbors[j];
      if (g > f && labels[g] >= 0 && labels[g] != labels[f])
        energy += smoothness;
    }
  }
  return energy;
}

}  // namespace diffustereo
