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

// The views' grids and the scales every term is measured in.
struct IcpSetup {
  std::vector<Grid> grids;
  int num_nodes = 0;
  double footprint_m = 0;  // median pixel footprint at the subject
  double per_node = 1;     // data terms per node
};

// A grid node wherever a view has points, and every stride-th point as a
// data-term sample.
IcpSetup BuildGrids(const std::vector<IcpView>& views,
                    const NonRigidIcpOptions& options) {
  IcpSetup setup;
  setup.grids.resize(views.size());
  std::vector<double> footprints;
  double total_samples = 0;
  for (size_t v = 0; v < views.size(); ++v) {
    const IcpView& view = views[v];
    DS_CHECK(view.camera && view.points && view.normals && view.pixels);
    DS_CHECK(static_cast<int>(view.pixels->size()) == view.points->rows());
    Grid& g = setup.grids[v];
    const int w = view.size.width, h = view.size.height;
    g.spacing = options.node_spacing_px > 0 ? options.node_spacing_px
                                            : std::max(8, w / 16);
    const int stride = options.sample_stride_px > 0 ? options.sample_stride_px
                                                    : std::max(2, w / 256);
    g.nx = std::max(2, (w - 1) / g.spacing + 2);
    g.ny = std::max(2, (h - 1) / g.spacing + 2);
    g.unknown.assign(g.nx * g.ny, -1);
    g.point_index = cv::Mat(view.size, CV_32S, cv::Scalar(-1));
    g.offset = setup.num_nodes;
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
      if (u == 0) u = setup.num_nodes++;
    total_samples += static_cast<double>(g.samples.size());
    if (!depths.empty()) {
      std::nth_element(depths.begin(), depths.begin() + depths.size() / 2,
                       depths.end());
      footprints.push_back(depths[depths.size() / 2] / view.camera->FocalX());
    }
  }
  if (!footprints.empty()) {
    std::sort(footprints.begin(), footprints.end());
    setup.footprint_m = footprints[footprints.size() / 2];
  }
  // Terms per node, so that smoothness and damping keep their meaning
  // whatever the grid and sampling.
  setup.per_node = std::max(1.0, total_samples / std::max(1, setup.num_nodes));
  return setup;
}

struct Edge {
  int a, b;
  double weight;
};

// Smoothness edges (4-neighbours on each grid), weighted by (spacing / 3D
// distance)² between the nodes' positions (weighted means of their points):
// nodes across a depth edge barely pull on each other.
std::vector<Edge> SmoothnessEdges(const std::vector<IcpView>& views,
                                  const IcpSetup& setup) {
  std::vector<Eigen::Vector3d> node_pos(setup.num_nodes,
                                        Eigen::Vector3d::Zero());
  std::vector<double> node_w(setup.num_nodes, 0);
  for (size_t v = 0; v < views.size(); ++v) {
    const IcpView& view = views[v];
    for (int i = 0; i < view.points->rows(); ++i) {
      int nodes[4];
      double w[4];
      const int k = setup.grids[v].Nodes((*view.pixels)[i], nodes, w);
      for (int j = 0; j < k; ++j) {
        node_pos[nodes[j]] += w[j] * view.points->row(i).transpose();
        node_w[nodes[j]] += w[j];
      }
    }
  }
  for (int n = 0; n < setup.num_nodes; ++n)
    if (node_w[n] > 0) node_pos[n] /= node_w[n];
  std::vector<Edge> edges;
  for (const Grid& g : setup.grids) {
    const double nominal_m = g.spacing * setup.footprint_m;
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
  return edges;
}

// The coarse mesh as a target: closest points and face normals.
struct CoarseTarget {
  std::unique_ptr<RayCaster> caster;
  MatrixX3dR normals;  // #F x 3
};

CoarseTarget MakeCoarseTarget(const TriangleMesh& coarse, double weight) {
  CoarseTarget target;
  if (coarse.NumFaces() == 0 || weight <= 0) return target;
  target.caster = std::make_unique<RayCaster>(coarse);
  target.normals.resize(coarse.NumFaces(), 3);
  for (int f = 0; f < coarse.NumFaces(); ++f) {
    const Eigen::Vector3d a = coarse.vertices.row(coarse.faces(f, 0));
    const Eigen::Vector3d b = coarse.vertices.row(coarse.faces(f, 1));
    const Eigen::Vector3d c = coarse.vertices.row(coarse.faces(f, 2));
    target.normals.row(f) = (b - a).cross(c - a).normalized().transpose();
  }
  return target;
}

// The residuals at displacements `x`: every sample of every view against
// the point another view sees at its projection (within `radius_m`,
// normals agreeing) and, with `coarse`, against the coarse mesh.
class Associator {
 public:
  Associator(const std::vector<IcpView>& views, const IcpSetup& setup,
             const NonRigidIcpOptions& options)
      : views_(views), setup_(setup), options_(options) {}

  std::vector<Row> Rows(const Eigen::VectorXd& x, double radius_m,
                        const CoarseTarget* coarse) const {
    std::vector<std::vector<Row>> per_thread(NumThreads());
    for (size_t i = 0; i < views_.size(); ++i) {
      const Grid& gi = setup_.grids[i];
      ParallelFor(static_cast<int64_t>(gi.samples.size()), [&](int64_t s) {
        SampleRows(static_cast<int>(i), gi.samples[s], x, radius_m, coarse,
                   per_thread[ThreadIndex()]);
      });
    }
    std::vector<Row> all;
    for (auto& rows : per_thread)
      all.insert(all.end(), rows.begin(), rows.end());
    return all;
  }

 private:
  void SampleRows(int i, int pi, const Eigen::VectorXd& x, double radius_m,
                  const CoarseTarget* coarse, std::vector<Row>& rows) const {
    const IcpView& vi = views_[i];
    const Grid& gi = setup_.grids[i];
    const double sigma = setup_.footprint_m;  // robust scale (Cauchy)
    const cv::Point px = (*vi.pixels)[pi];
    double w[4];
    int nodes[4];
    const int ki = gi.Nodes(px, nodes, w);
    const Eigen::Vector3d p =
        vi.points->row(pi).transpose() + Displacement(gi, px, x);
    const Eigen::Vector3d np = vi.normals->row(pi).transpose();
    for (size_t j = 0; j < views_.size(); ++j) {
      if (static_cast<int>(j) == i) continue;
      const IcpView& vj = views_[j];
      const Grid& gj = setup_.grids[j];
      Eigen::Vector2d uv;
      if (!vj.camera->ProjectIfInFront(p, &uv)) continue;
      const int ux = static_cast<int>(std::lround(uv.x()));
      const int uy = static_cast<int>(std::lround(uv.y()));
      if (ux < 0 || uy < 0 || ux >= vj.size.width || uy >= vj.size.height)
        continue;
      const int qi = gj.point_index.at<int>(uy, ux);
      if (qi < 0) continue;
      const cv::Point qpx(ux, uy);
      const Eigen::Vector3d q =
          vj.points->row(qi).transpose() + Displacement(gj, qpx, x);
      const Eigen::Vector3d nq = vj.normals->row(qi).transpose();
      if (np.dot(nq) < options_.min_normal_cos) continue;
      if ((p - q).norm() > radius_m) continue;
      Row row;
      row.normal = (np + nq).normalized();
      row.value = row.normal.dot(p - q);
      row.weight = 1.0 / (1.0 + std::pow(row.value / sigma, 2));
      for (int k = 0; k < ki; ++k) {
        row.nodes[row.count] = nodes[k];
        row.coef[row.count++] = w[k];
      }
      int qn[4];
      double qw[4];
      const int kj = gj.Nodes(qpx, qn, qw);
      for (int k = 0; k < kj; ++k) {
        row.nodes[row.count] = qn[k];
        row.coef[row.count++] = -qw[k];
      }
      rows.push_back(row);
    }
    if (!coarse || !coarse->caster) return;
    const RayCaster::ClosestPoint c = coarse->caster->Closest(p, radius_m);
    if (!std::isfinite(c.distance_m) || c.primitive_id < 0) return;
    const Eigen::Vector3d n = coarse->normals.row(c.primitive_id).transpose();
    if (n.dot(np) < options_.min_normal_cos) return;
    Row row;
    row.view_view = false;
    row.normal = n;
    row.value = n.dot(p - c.point_in_world);
    row.weight =
        options_.coarse_weight / (1.0 + std::pow(row.value / sigma, 2));
    for (int k = 0; k < ki; ++k) {
      row.nodes[row.count] = nodes[k];
      row.coef[row.count++] = w[k];
    }
    rows.push_back(row);
  }

  const std::vector<IcpView>& views_;
  const IcpSetup& setup_;
  const NonRigidIcpOptions& options_;
};

// RMS of the view-view residuals; `count` gets how many there are.
double ViewViewRms(const std::vector<Row>& rows, int* count) {
  double sum = 0;
  int n = 0;
  for (const Row& r : rows)
    if (r.view_view) {
      sum += r.value * r.value;
      ++n;
    }
  if (count) *count = n;
  return n ? std::sqrt(sum / n) : 0.0;
}

// One Gauss-Newton step of the weighted least squares (data rows,
// smoothness edges, damping) at `x`: the normal equations H dx = -g.
Eigen::VectorXd SolveStep(const std::vector<Row>& rows,
                          const std::vector<Edge>& edges,
                          const Eigen::VectorXd& x, const IcpSetup& setup,
                          const NonRigidIcpOptions& options) {
  const int unknowns = 3 * setup.num_nodes;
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
  Eigen::SparseMatrix<double> J(static_cast<int64_t>(rows.size()), unknowns);
  J.setFromTriplets(jt.begin(), jt.end());
  jt.clear();
  jt.shrink_to_fit();
  Eigen::SparseMatrix<double> H = J.transpose() * J;
  Eigen::VectorXd g = J.transpose() * r;
  std::vector<Eigen::Triplet<double>> reg;
  const double ls = options.smoothness * setup.per_node;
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
  const double mu = options.damping * setup.per_node;
  for (int k = 0; k < unknowns; ++k) {
    reg.emplace_back(k, k, mu);
    g[k] += mu * x[k];
  }
  Eigen::SparseMatrix<double> R(unknowns, unknowns);
  R.setFromTriplets(reg.begin(), reg.end());
  H += R;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(H);
  if (solver.info() != Eigen::Success)
    Fail("icp: the normal equations could not be factorised");
  const Eigen::VectorXd dx = solver.solve(-g);
  if (!dx.allFinite()) Fail("icp: the solve produced non-finite values");
  return dx;
}

// Per view, the #P x 3 displacement of each point at `x`, and its mean.
std::vector<MatrixX3dR> PointDisplacements(const std::vector<IcpView>& views,
                                           const IcpSetup& setup,
                                           const Eigen::VectorXd& x,
                                           std::vector<double>* mean_m) {
  std::vector<MatrixX3dR> out(views.size());
  mean_m->assign(views.size(), 0);
  for (size_t v = 0; v < views.size(); ++v) {
    const IcpView& view = views[v];
    out[v] = MatrixX3dR::Zero(view.points->rows(), 3);
    for (int i = 0; i < view.points->rows(); ++i) {
      out[v].row(i) =
          Displacement(setup.grids[v], (*view.pixels)[i], x).transpose();
      (*mean_m)[v] += out[v].row(i).norm();
    }
    if (view.points->rows() > 0)
      (*mean_m)[v] /= static_cast<double>(view.points->rows());
  }
  return out;
}

}  // namespace

std::vector<MatrixX3dR> NonRigidIcp(const std::vector<IcpView>& views,
                                    const TriangleMesh& coarse,
                                    const NonRigidIcpOptions& options,
                                    NonRigidIcpReport* report) {
  options.Check();
  const IcpSetup setup = BuildGrids(views, options);
  NonRigidIcpReport rep;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * setup.num_nodes);
  if (setup.num_nodes == 0 || !(setup.footprint_m > 0)) {
    std::vector<MatrixX3dR> zero(views.size());
    for (size_t v = 0; v < views.size(); ++v)
      zero[v] = MatrixX3dR::Zero(views[v].points->rows(), 3);
    return zero;
  }
  const std::vector<Edge> edges = SmoothnessEdges(views, setup);
  const CoarseTarget target = MakeCoarseTarget(coarse, options.coarse_weight);
  const Associator associator(views, setup, options);
  // Correspondence radius for a radius in pixel footprints, capped.
  auto radius_for = [&](double px) {
    return std::min(options.max_radius_m, setup.footprint_m * px);
  };
  rep.rms_before_m = ViewViewRms(
      associator.Rows(x, radius_for(options.radius_end_px), nullptr), nullptr);
  const int iterations = options.iterations;
  for (int it = 0; it < iterations; ++it) {
    const double t =
        iterations > 1 ? static_cast<double>(it) / (iterations - 1) : 1.0;
    const double radius_m =
        radius_for(options.radius_start_px +
                   t * (options.radius_end_px - options.radius_start_px));
    const Eigen::VectorXd dx = SolveStep(associator.Rows(x, radius_m, &target),
                                         edges, x, setup, options);
    x += dx;
    rep.iterations = it + 1;
    double max_step = 0;
    for (int n = 0; n < setup.num_nodes; ++n)
      max_step = std::max(max_step, dx.segment<3>(3 * n).norm());
    if (max_step < options.tolerance_m) break;
  }
  rep.rms_after_m = ViewViewRms(
      associator.Rows(x, radius_for(options.radius_end_px), nullptr),
      &rep.correspondences);
  std::vector<MatrixX3dR> out =
      PointDisplacements(views, setup, x, &rep.mean_displacement_m);
  if (report) *report = rep;
  return out;
}

}  // namespace diffustereo
