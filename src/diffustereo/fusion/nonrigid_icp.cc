#include "diffustereo/fusion/nonrigid_icp.h"

#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>

#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void NonRigidIcpOptions::Check() const {
  if (node_spacing_px < 0 || sample_stride_px < 0)
    Fail("icp: node spacing and sample stride must be >= 0");
  if (!(radius_start_px > 0 && radius_end_px > 0))
    Fail("icp: correspondence radii must be positive");
  if (!(smoothness >= 0 && coarse_weight >= 0 && damping > 0))
    Fail("icp: smoothness and coarse weight must be >= 0, damping > 0");
  if (iterations < 1 || iterations > 100)
    Fail("icp: iterations must be within 1..100, got {}", iterations);
  if (!(min_normal_cos >= -1 && min_normal_cos <= 1))
    Fail("icp: normal cosine must be within [-1, 1]");
}

namespace {

// A view's deformation grid and lookup tables.
struct Grid {
  int spacing = 0, nx = 0, ny = 0;
  int offset = 0;            // first unknown node of this view
  std::vector<int> unknown;  // grid node -> global node index or -1
  cv::Mat point_index;       // CV_32S, pixel -> point index or -1
  std::vector<int> samples;  // point indices used in data terms

  // The 4 bilinear nodes (global indices) and weights of a pixel.
  int Nodes(const cv::Point& px, int nodes[4], double weights[4]) const {
    const int ax = std::min(px.x / spacing, nx - 2);
    const int ay = std::min(px.y / spacing, ny - 2);
    const double fx = static_cast<double>(px.x) / spacing - ax;
    const double fy = static_cast<double>(px.y) / spacing - ay;
    const int grid[4] = {ay * nx + ax, ay * nx + ax + 1, (ay + 1) * nx + ax,
                         (ay + 1) * nx + ax + 1};
    const double w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy,
                         fx * fy};
    int k = 0;
    for (int i = 0; i < 4; ++i) {
      if (w[i] <= 0 || unknown[grid[i]] < 0) continue;
      nodes[k] = unknown[grid[i]];
      weights[k] = w[i];
      ++k;
    }
    return k;
  }
};

// One linearised residual: sum_k coef_k * (n . d_node_k) + value.
struct Row {
  int nodes[8];
  double coef[8];
  int count = 0;
  Eigen::Vector3d normal;
  double value = 0;
  double weight = 1;
  bool view_view = true;
};

Eigen::Vector3d Displacement(const Grid& g, const cv::Point& px,
                             const Eigen::VectorXd& x) {
  int nodes[4];
  double w[4];
  const int k = g.Nodes(px, nodes, w);
  Eigen::Vector3d d = Eigen::Vector3d::Zero();
  for (int i = 0; i < k; ++i) d += w[i] * x.segment<3>(3 * nodes[i]);
  return d;
}

}  // namespace

std::vector<MatrixX3dR> NonRigidIcp(const std::vector<IcpView>& views,
                                    const TriangleMesh& coarse,
                                    const NonRigidIcpOptions& options,
                                    NonRigidIcpReport* report) {
  options.Check();
  const int num_views = static_cast<int>(views.size());
  std::vector<Grid> grids(num_views);
  int num_nodes = 0;
  std::vector<double> footprints;
  double total_samples = 0;
  for (int v = 0; v < num_views; ++v) {
    const IcpView& view = views[v];
    DS_CHECK(view.camera && view.points && view.normals && view.pixels);
    DS_CHECK(static_cast<int>(view.pixels->size()) == view.points->rows());
    Grid& g = grids[v];
    const int w = view.size.width, h = view.size.height;
    g.spacing = options.node_spacing_px > 0 ? options.node_spacing_px
                                            : std::max(8, w / 16);
    const int stride = options.sample_stride_px > 0 ? options.sample_stride_px
                                                    : std::max(2, w / 256);
    g.nx = std::max(2, (w - 1) / g.spacing + 2);
    g.ny = std::max(2, (h - 1) / g.spacing + 2);
    g.unknown.assign(g.nx * g.ny, -1);
    g.point_index = cv::Mat(view.size, CV_32S, cv::Scalar(-1));
    g.offset = num_nodes;
    std::vector<double> depths;
    for (int i = 0; i < view.points->rows(); ++i) {
      const cv::Point px = (*view.pixels)[i];
      g.point_index.at<int>(px) = i;
      const int ax = std::min(px.x / g.spacing, g.nx - 2);
      const int ay = std::min(px.y / g.spacing, g.ny - 2);
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx)
          g.unknown[(ay + dy) * g.nx + ax + dx] = 0;
      if (px.x % stride == 0 && px.y % stride == 0) g.samples.push_back(i);
      if (i % 97 == 0)
        depths.push_back(
            view.camera->CamFromWorld(view.points->row(i).transpose()).z());
    }
    for (int& u : g.unknown)
      if (u == 0) u = num_nodes++;
    total_samples += static_cast<double>(g.samples.size());
    if (!depths.empty()) {
      std::nth_element(depths.begin(), depths.begin() + depths.size() / 2,
                       depths.end());
      footprints.push_back(depths[depths.size() / 2] / view.camera->FocalX());
    }
  }
  std::vector<MatrixX3dR> out(num_views);
  for (int v = 0; v < num_views; ++v)
    out[v] = MatrixX3dR::Zero(views[v].points->rows(), 3);
  if (num_nodes == 0 || footprints.empty()) return out;
  std::sort(footprints.begin(), footprints.end());
  const double footprint_m = footprints[footprints.size() / 2];
  // Terms per node, so that smoothness and damping keep their meaning
  // whatever the grid and sampling.
  const double per_node = std::max(1.0, total_samples / num_nodes);

  // Node positions (weighted mean of their points) for the 1/d² weights.
  std::vector<Eigen::Vector3d> node_pos(num_nodes, Eigen::Vector3d::Zero());
  std::vector<double> node_w(num_nodes, 0);
  for (int v = 0; v < num_views; ++v) {
    const IcpView& view = views[v];
    for (int i = 0; i < view.points->rows(); ++i) {
      int nodes[4];
      double w[4];
      const int k = grids[v].Nodes((*view.pixels)[i], nodes, w);
      for (int j = 0; j < k; ++j) {
        node_pos[nodes[j]] += w[j] * view.points->row(i).transpose();
        node_w[nodes[j]] += w[j];
      }
    }
  }
  for (int n = 0; n < num_nodes; ++n)
    if (node_w[n] > 0) node_pos[n] /= node_w[n];

  // Smoothness edges (4-neighbours on each grid) and their weights.
  struct Edge {
    int a, b;
    double weight;
  };
  std::vector<Edge> edges;
  for (int v = 0; v < num_views; ++v) {
    const Grid& g = grids[v];
    const double nominal_m = g.spacing * footprint_m;
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        const int a = g.unknown[y * g.nx + x];
        if (a < 0) continue;
        for (const auto [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
          if (x + dx >= g.nx || y + dy >= g.ny) continue;
          const int b = g.unknown[(y + dy) * g.nx + x + dx];
          if (b < 0 || node_w[a] <= 0 || node_w[b] <= 0) continue;
          const double d = (node_pos[a] - node_pos[b]).norm();
          const double w =
              std::min(1.0, nominal_m * nominal_m / std::max(d * d, 1e-12));
          edges.push_back({a, b, w});
        }
      }
  }

  std::unique_ptr<RayCaster> coarse_caster;
  if (coarse.NumFaces() > 0 && options.coarse_weight > 0)
    coarse_caster = std::make_unique<RayCaster>(coarse);
  MatrixX3dR coarse_normals;
  if (coarse_caster) {
    coarse_normals.resize(coarse.NumFaces(), 3);
    for (int f = 0; f < coarse.NumFaces(); ++f) {
      const Eigen::Vector3d a = coarse.vertices.row(coarse.faces(f, 0));
      const Eigen::Vector3d b = coarse.vertices.row(coarse.faces(f, 1));
      const Eigen::Vector3d c = coarse.vertices.row(coarse.faces(f, 2));
      coarse_normals.row(f) = (b - a).cross(c - a).normalized().transpose();
    }
  }

  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * num_nodes);
  // Collects the residuals at the current displacements.
  auto associate = [&](double radius_m, bool with_coarse) {
    std::vector<std::vector<Row>> per_thread(NumThreads());
    const double sigma = footprint_m;  // robust scale (Cauchy)
    for (int i = 0; i < num_views; ++i) {
      const IcpView& vi = views[i];
      const Grid& gi = grids[i];
      ParallelFor(static_cast<int64_t>(gi.samples.size()), [&](int64_t s) {
        std::vector<Row>& rows = per_thread[ThreadIndex()];
        const int pi = gi.samples[s];
        const cv::Point px = (*vi.pixels)[pi];
        Row base;
        double w[4];
        int nodes[4];
        const int ki = gi.Nodes(px, nodes, w);
        const Eigen::Vector3d p =
            vi.points->row(pi).transpose() + Displacement(gi, px, x);
        const Eigen::Vector3d np = vi.normals->row(pi).transpose();
        for (int j = 0; j < num_views; ++j) {
          if (j == i) continue;
          const IcpView& vj = views[j];
          const Camera& cj = *vj.camera;
          Eigen::Vector2d uv;
          if (!cj.ProjectIfInFront(p, &uv)) continue;
          const int ux = static_cast<int>(std::lround(uv.x()));
          const int uy = static_cast<int>(std::lround(uv.y()));
          if (ux < 0 || uy < 0 || ux >= vj.size.width || uy >= vj.size.height)
            continue;
          const int qi = grids[j].point_index.at<int>(uy, ux);
          if (qi < 0) continue;
          const cv::Point qpx(ux, uy);
          const Eigen::Vector3d q =
              vj.points->row(qi).transpose() + Displacement(grids[j], qpx, x);
          const Eigen::Vector3d nq = vj.normals->row(qi).transpose();
          if (np.dot(nq) < options.min_normal_cos) continue;
          if ((p - q).norm() > radius_m) continue;
          const Eigen::Vector3d n = (np + nq).normalized();
          Row row;
          row.normal = n;
          row.value = n.dot(p - q);
          row.weight = 1.0 / (1.0 + std::pow(row.value / sigma, 2));
          for (int k = 0; k < ki; ++k) {
            row.nodes[row.count] = nodes[k];
            row.coef[row.count++] = w[k];
          }
          int qn[4];
          double qw[4];
          const int kj = grids[j].Nodes(qpx, qn, qw);
          for (int k = 0; k < kj; ++k) {
            row.nodes[row.count] = qn[k];
            row.coef[row.count++] = -qw[k];
          }
          rows.push_back(row);
        }
        if (with_coarse && coarse_caster) {
          const RayCaster::ClosestPoint c = coarse_caster->Closest(p, radius_m);
          if (std::isfinite(c.distance_m) && c.primitive_id >= 0) {
            Eigen::Vector3d n = coarse_normals.row(c.primitive_id).transpose();
            if (n.dot(np) >= options.min_normal_cos) {
              Row row;
              row.view_view = false;
              row.normal = n;
              row.value = n.dot(p - c.point_in_world);
              row.weight = options.coarse_weight /
                           (1.0 + std::pow(row.value / sigma, 2));
              for (int k = 0; k < ki; ++k) {
                row.nodes[row.count] = nodes[k];
                row.coef[row.count++] = w[k];
              }
              rows.push_back(row);
            }
          }
        }
      });
    }
    std::vector<Row> all;
    for (auto& rows : per_thread)
      all.insert(all.end(), rows.begin(), rows.end());
    return all;
  };
  auto rms = [](const std::vector<Row>& rows, int* count) {
    double sum = 0;
    int n = 0;
    for (const Row& r : rows)
      if (r.view_view) {
        sum += r.value * r.value;
        ++n;
      }
    if (count) *count = n;
    return n ? std::sqrt(sum / n) : 0.0;
  };

  // Correspondence radius for a radius in pixel footprints, capped.
  auto radius_for = [&](double px) {
    return std::min(options.max_radius_m, footprint_m * px);
  };
  NonRigidIcpReport rep;
  rep.rms_before_m =
      rms(associate(radius_for(options.radius_end_px), false), nullptr);
  const int iterations = options.iterations;
  for (int it = 0; it < iterations; ++it) {
    const double t =
        iterations > 1 ? static_cast<double>(it) / (iterations - 1) : 1.0;
    const double radius_m =
        radius_for(options.radius_start_px +
                   t * (options.radius_end_px - options.radius_start_px));
    const std::vector<Row> rows = associate(radius_m, true);
    // Normal equations H dx = -g of the weighted least squares.
    std::vector<Eigen::Triplet<double>> jt;
    jt.reserve(rows.size() * 24);
    Eigen::VectorXd r(static_cast<int64_t>(rows.size()));
    for (size_t k = 0; k < rows.size(); ++k) {
      const Row& row = rows[k];
      const double sw = std::sqrt(row.weight);
      r[static_cast<int64_t>(k)] = sw * row.value;
      for (int c = 0; c < row.count; ++c)
        for (int d = 0; d < 3; ++d)
          jt.emplace_back(static_cast<int>(k), 3 * row.nodes[c] + d,
                          sw * row.coef[c] * row.normal[d]);
    }
    Eigen::SparseMatrix<double> J(static_cast<int64_t>(rows.size()),
                                  3 * num_nodes);
    J.setFromTriplets(jt.begin(), jt.end());
    jt.clear();
    jt.shrink_to_fit();
    Eigen::SparseMatrix<double> H = J.transpose() * J;
    Eigen::VectorXd g = J.transpose() * r;
    std::vector<Eigen::Triplet<double>> reg;
    const double ls = options.smoothness * per_node;
    for (const Edge& e : edges) {
      const double w = ls * e.weight;
      for (int d = 0; d < 3; ++d) {
        const int a = 3 * e.a + d, b = 3 * e.b + d;
        reg.emplace_back(a, a, w);
        reg.emplace_back(b, b, w);
        reg.emplace_back(a, b, -w);
        reg.emplace_back(b, a, -w);
        g[a] += w * (x[a] - x[b]);
        g[b] += w * (x[b] - x[a]);
      }
    }
    const double mu = options.damping * per_node;
    for (int k = 0; k < 3 * num_nodes; ++k) {
      reg.emplace_back(k, k, mu);
      g[k] += mu * x[k];
    }
    Eigen::SparseMatrix<double> R(3 * num_nodes, 3 * num_nodes);
    R.setFromTriplets(reg.begin(), reg.end());
    H += R;
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(H);
    if (solver.info() != Eigen::Success)
      Fail("icp: the normal equations could not be factorised");
    const Eigen::VectorXd dx = solver.solve(-g);
    if (!dx.allFinite()) Fail("icp: the solve produced non-finite values");
    x += dx;
    rep.iterations = it + 1;
    double max_step = 0;
    for (int n = 0; n < num_nodes; ++n)
      max_step = std::max(max_step, dx.segment<3>(3 * n).norm());
    if (max_step < options.tolerance_m) break;
  }
  rep.rms_after_m = rms(associate(radius_for(options.radius_end_px), false),
                        &rep.correspondences);
  rep.mean_displacement_m.assign(num_views, 0);
  for (int v = 0; v < num_views; ++v) {
    const IcpView& view = views[v];
    for (int i = 0; i < view.points->rows(); ++i) {
      out[v].row(i) = Displacement(grids[v], (*view.pixels)[i], x).transpose();
      rep.mean_displacement_m[v] += out[v].row(i).norm();
    }
    if (view.points->rows() > 0)
      rep.mean_displacement_m[v] /= static_cast<double>(view.points->rows());
  }
  if (report) *report = rep;
  return out;
}

}  // namespace diffustereo
