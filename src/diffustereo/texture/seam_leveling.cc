#include "diffustereo/texture/seam_leveling.h"

#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "diffustereo/util/error.h"

namespace diffustereo {

void LevelingOptions::Check() const {
  if (!(smoothness > 0) || !(damping > 0))
    Fail("texture: levelling smoothness and damping must be > 0");
  if (max_samples_per_edge < 2)
    Fail("texture: levelling needs >= 2 samples per seam edge");
}

Eigen::Vector3d SampleBgr(const cv::Mat& image, const Eigen::Vector2d& px) {
  const double x = std::clamp(px.x(), 0.0, image.cols - 1.0);
  const double y = std::clamp(px.y(), 0.0, image.rows - 1.0);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const int x1 = std::min(x0 + 1, image.cols - 1);
  const int y1 = std::min(y0 + 1, image.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const cv::Vec3b& a = image.at<cv::Vec3b>(y0, x0);
  const cv::Vec3b& b = image.at<cv::Vec3b>(y0, x1);
  const cv::Vec3b& c = image.at<cv::Vec3b>(y1, x0);
  const cv::Vec3b& d = image.at<cv::Vec3b>(y1, x1);
  Eigen::Vector3d out;
  for (int k = 0; k < 3; ++k)
    out[k] = (1 - fy) * ((1 - fx) * a[k] + fx * b[k]) +
             fy * ((1 - fx) * c[k] + fx * d[k]);
  return out;
}

ChartVertices MakeChartVertices(const TriangleMesh& mesh,
                                const std::vector<Chart>& charts) {
  ChartVertices cv;
  cv.corner.assign(3 * static_cast<size_t>(mesh.NumFaces()), -1);
  std::unordered_map<int, int> id_of;
  for (int c = 0; c < static_cast<int>(charts.size()); ++c) {
    id_of.clear();
    for (int f : charts[c].faces)
      for (int k = 0; k < 3; ++k) {
        const int v = mesh.faces(f, k);
        auto [it, added] = id_of.emplace(v, cv.Size());
        if (added) {
          cv.vertex.push_back(v);
          cv.chart.push_back(c);
        }
        cv.corner[3 * f + k] = it->second;
      }
  }
  return cv;
}

namespace {

// Chart-vertex id of mesh vertex `v` in face f (which must use it).
int CornerId(const TriangleMesh& mesh, const ChartVertices& cv, int f, int v) {
  for (int k = 0; k < 3; ++k)
    if (mesh.faces(f, k) == v) return cv.corner[3 * f + k];
  DS_CHECK(false);
  return -1;
}

}  // namespace

Eigen::MatrixX3d LevelSeams(const TriangleMesh& mesh,
                            const FaceAdjacency& adjacency,
                            const std::vector<int>& face_chart,
                            const std::vector<Chart>& charts,
                            const ChartVertices& chart_vertices,
                            const std::vector<TextureView>& views,
                            const LevelingOptions& options) {
  options.Check();
  const int n = chart_vertices.Size();
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::MatrixX3d rhs = Eigen::MatrixX3d::Zero(n, 3);
  auto add_pair = [&](int i, int j, double w) {
    triplets.emplace_back(i, i, w);
    triplets.emplace_back(j, j, w);
    triplets.emplace_back(i, j, -w);
    triplets.emplace_back(j, i, -w);
  };
  for (int i = 0; i < n; ++i) triplets.emplace_back(i, i, options.damping);
  // Smooth offsets along every edge inside a chart.
  for (const Chart& chart : charts) {
    if (chart.view < 0) continue;
    for (int f : chart.faces)
      for (int k = 0; k < 3; ++k)
        add_pair(chart_vertices.corner[3 * f + k],
                 chart_vertices.corner[3 * f + (k + 1) % 3],
                 options.smoothness);
  }
  // Seams: both sides of every half of a seam edge get the same colour
  // (x_i + m_i = x_j + m_j for the mean colours m of the half in each view).
  const int nf = mesh.NumFaces();
  for (int f = 0; f < nf; ++f) {
    const Chart& cf = charts[face_chart[f]];
    if (cf.view < 0) continue;
    for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j) {
      const int g = adjacency.neighbors[j];
      const Chart& cg = charts[face_chart[g]];
      if (g < f || cg.view < 0 || face_chart[g] == face_chart[f]) continue;
      int shared[2], count = 0;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          if (count < 2 && mesh.faces(f, a) == mesh.faces(g, b))
            shared[count++] = mesh.faces(f, a);
      if (count < 2) continue;
      const Eigen::Vector3d pa = mesh.vertices.row(shared[0]).transpose();
      const Eigen::Vector3d pb = mesh.vertices.row(shared[1]).transpose();
      const Camera& cam_f = views[cf.view].camera;
      const Camera& cam_g = views[cg.view].camera;
      const double length_px =
          std::max((cam_f.Project(pa) - cam_f.Project(pb)).norm(),
                   (cam_g.Project(pa) - cam_g.Project(pb)).norm());
      const int samples = std::clamp(static_cast<int>(std::ceil(length_px)), 2,
                                     options.max_samples_per_edge);
      Eigen::Vector3d mean_f[2] = {Eigen::Vector3d::Zero(),
                                   Eigen::Vector3d::Zero()};
      Eigen::Vector3d mean_g[2] = {Eigen::Vector3d::Zero(),
                                   Eigen::Vector3d::Zero()};
      int half_count[2] = {0, 0};
      for (int s = 0; s < samples; ++s) {
        const double t = (s + 0.5) / samples;
        const Eigen::Vector3d p = (1 - t) * pa + t * pb;
        const int half = t < 0.5 ? 0 : 1;
        mean_f[half] += SampleBgr(views[cf.view].image, cam_f.Project(p));
        mean_g[half] += SampleBgr(views[cg.view].image, cam_g.Project(p));
        ++half_count[half];
      }
      for (int h = 0; h < 2; ++h) {
        if (half_count[h] == 0) continue;
        const int i = CornerId(mesh, chart_vertices, f, shared[h]);
        const int k = CornerId(mesh, chart_vertices, g, shared[h]);
        const Eigen::Vector3d d = (mean_g[h] - mean_f[h]) / half_count[h];
        add_pair(i, k, 1.0);
        rhs.row(i) += d.transpose();
        rhs.row(k) -= d.transpose();
      }
    }
  }
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(triplets.begin(), triplets.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(a);
  DS_CHECK(solver.info() == Eigen::Success);
  Eigen::MatrixX3d offsets = solver.solve(rhs);
  DS_CHECK(solver.info() == Eigen::Success && offsets.allFinite());
  return offsets;
}

}  // namespace diffustereo
