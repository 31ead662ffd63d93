#include "diffustereo/body/body_fit.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/geometry/image_sampling.h"
#include "diffustereo/geometry/point_grid.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void BodyFitOptions::Check() const {
  if (max_points < 50 || silhouette_samples < 10)
    Fail("fit-body: too few points ({}) or silhouette samples ({})", max_points,
         silhouette_samples);
  if (yaw_starts < 1 || yaw_starts > 36)
    Fail("fit-body: yaw starts must be within 1..36, got {}", yaw_starts);
  if (!(inside_sigma_m > 0 && outside_sigma_m > 0 && outside_weight >= 0 &&
        max_distance_m > 0 && silhouette_sigma_px > 0 &&
        silhouette_weight >= 0 && pose_prior_weight >= 0 &&
        shape_prior_weight >= 0 && mask_size_px >= 32 &&
        max_self_penetration_share >= 0))
    Fail("fit-body: scales must be positive and weights non-negative");
}

const std::vector<std::string>& FittedBones() {
  static const std::vector<std::string> kBones = {
      "spine04",      "spine02",      "neck02",       "head",
      "upperarm01.L", "upperarm01.R", "lowerarm01.L", "lowerarm01.R",
      "wrist.L",      "wrist.R",      "upperleg01.L", "upperleg01.R",
      "lowerleg01.L", "lowerleg01.R", "foot.L",       "foot.R"};
  return kBones;
}

namespace {

using Eigen::Vector3d;
using Eigen::VectorXd;

// Parameter vector: log scale, rotation (axis-angle, applied after the
// start's), translation, macros (male, african, asian, caucasian, muscle,
// weight, height), then an axis-angle per fitted bone.
constexpr int kScale = 0, kRot = 1, kTrans = 4, kMacros = 7, kNumMacros = 7,
              kBones = kMacros + kNumMacros;

// Prior spread (radians) of a fitted bone's rotation in its own frame:
// twist about the bone, then the hinge axis, then the third axis. Limbs
// swing far but twist little; elbows and knees bend about their hinge.
Vector3d BoneSigma(const std::string& bone) {
  auto starts = [&](const char* p) { return bone.rfind(p, 0) == 0; };
  if (starts("spine")) return {0.2, 0.2, 0.2};
  if (starts("neck")) return {0.35, 0.3, 0.3};
  if (bone == "head") return {0.5, 0.3, 0.3};
  if (starts("upperarm")) return {0.35, 1.0, 1.0};
  if (starts("lowerarm")) return {0.35, 1.2, 0.2};
  if (starts("wrist")) return {0.4, 0.4, 0.4};
  if (starts("upperleg")) return {0.3, 0.6, 0.6};
  if (starts("lowerleg")) return {0.15, 1.2, 0.15};
  if (starts("foot")) return {0.3, 0.35, 0.35};
  return {0.5, 0.5, 0.5};
}

Eigen::Matrix3d AxisAngle(const Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// Signed distance to a mask (pixels, > 0 outside), CV_32F.
cv::Mat SignedDistance(const cv::Mat& mask) {
  cv::Mat inside = mask > 127, outside = mask <= 127, d_out, d_in;
  cv::distanceTransform(outside, d_out, cv::DIST_L2, 3);  // 0 inside
  cv::distanceTransform(inside, d_in, cv::DIST_L2, 3);    // 0 outside
  return d_out - d_in;
}

double Bilinear(const cv::Mat& map, const Eigen::Vector2d& uv) {
  const double x = std::clamp(uv.x(), 0.0, map.cols - 1.0);
  const double y = std::clamp(uv.y(), 0.0, map.rows - 1.0);
  double v = 0;
  SampleBilinear(map, x, y, &v);
  // Beyond the image: outside by at least the distance to it.
  return v + std::hypot(uv.x() - x, uv.y() - y);
}

BodyMacros MacrosOf(const VectorXd& x) {
  BodyMacros m;
  m.male = x[kMacros];
  m.african = x[kMacros + 1];
  m.asian = x[kMacros + 2];
  m.caucasian = x[kMacros + 3];
  m.muscle = x[kMacros + 4];
  m.weight = x[kMacros + 5];
  m.height = x[kMacros + 6];
  return m;
}

void SetMacros(const BodyMacros& m, VectorXd* x) {
  (*x)[kMacros] = m.male;
  (*x)[kMacros + 1] = m.african;
  (*x)[kMacros + 2] = m.asian;
  (*x)[kMacros + 3] = m.caucasian;
  (*x)[kMacros + 4] = m.muscle;
  (*x)[kMacros + 5] = m.weight;
  (*x)[kMacros + 6] = m.height;
}

struct Problem {
  const BodyModel& model;
  const BodyFitOptions& options;
  std::vector<int> bone_ids;
  // Per fitted bone: its frame (columns: twist axis, hinge axis, third;
  // rest pose) and the prior spread along each.
  std::vector<Eigen::Matrix3d> bone_frame;
  std::vector<Vector3d> bone_sigma;
  std::vector<double> bone_min_bend;  // radians about the hinge; -pi: none
  Eigen::Matrix3d R0 = Eigen::Matrix3d::Identity();
  double s0 = 0.1;
  std::vector<int> body_vertices;  // vertices of the body faces
  // Data: points, their normals, correspondences (body vertex or -1) and
  // the body normal there.
  std::vector<Vector3d> points, point_normals, corr_normal;
  std::vector<int> corr;
  std::vector<int> silhouette_vertices;
  std::vector<Camera> cameras;  // at the mask test size
  std::vector<cv::Mat> sdf;
  // Silhouette coverage: samples of each mask's contours (pixels at the
  // test size), each pulling its nearest projected body vertex.
  std::vector<std::vector<Eigen::Vector2d>> contour;
  std::vector<std::vector<int>> contour_corr;
  // The rig's vertical, the lowest point of the person along it, and the
  // body vertex lowest along it (per round).
  Vector3d up = Vector3d::UnitY();
  double floor_up = 0;
  int sole_vertex = -1;
  bool macros_free = false;
  // Early rounds: a symmetric robust distance with a long reach (the body
  // is still far off); later the one-sided clothing term.
  bool symmetric = true;
  double max_distance_m = 0.15;
  MatrixX3dR rest_fixed;  // the rest shape while the macros are fixed

  int NumParams() const {
    return kBones + 3 * static_cast<int>(bone_ids.size());
  }

  BodyParams Decode(const VectorXd& x) const {
    BodyParams p;
    p.scale = s0 * std::exp(x[kScale]);
    p.R = AxisAngle(x.segment<3>(kRot)) * R0;
    p.t = x.segment<3>(kTrans);
    p.macros = MacrosOf(x);
    p.bone_rotation.assign(model.bones().size(), Eigen::Matrix3d::Identity());
    for (size_t k = 0; k < bone_ids.size(); ++k)
      p.bone_rotation[bone_ids[k]] = AxisAngle(x.segment<3>(kBones + 3 * k));
    return p;
  }

  MatrixX3dR Rest(const BodyParams& p) const {
    return macros_free ? model.Shape(MacroTargetWeights(p.macros)) : rest_fixed;
  }

  int NumContour() const {
    int n = 0;
    for (const auto& c : contour) n += static_cast<int>(c.size());
    return n;
  }

  int NumResiduals() const {
    return static_cast<int>(
        points.size() + silhouette_vertices.size() * cameras.size() +
        2 * NumContour() + 1 + 4 * bone_ids.size() + kNumMacros);
  }

  void Residuals(const VectorXd& x, VectorXd* r) const {
    const BodyParams p = Decode(x);
    const MatrixX3dR rest = Rest(p);
    const std::vector<Eigen::Isometry3d> global =
        model.BoneTransforms(rest, p.bone_rotation);
    const Eigen::Matrix3d sR = p.scale * p.R;
    auto position = [&](int v) {
      return Vector3d(sR * model.SkinVertex(rest, v, global) + p.t);
    };
    r->resize(NumResiduals());
    int k = 0;
    // One-sided data term, as a mean over the points.
    const double wd = 1.0 / std::sqrt(std::max<size_t>(1, points.size()));
    const double w_out = std::sqrt(options.outside_weight);
    const double unmatched = w_out * 3.0;  // the outside term's ceiling
    for (size_t i = 0; i < points.size(); ++i) {
      double res = symmetric ? 5.0 : unmatched;
      if (corr[i] >= 0 && symmetric) {
        const double s = (points[i] - position(corr[i])).dot(corr_normal[i]);
        const double u = s / 0.02;
        res = u / std::sqrt(1 + u * u / 25);
      } else if (corr[i] >= 0) {
        const double s = (points[i] - position(corr[i])).dot(corr_normal[i]);
        if (s < 0) {
          res = s / options.inside_sigma_m;
        } else {
          const double u = s / options.outside_sigma_m;
          res = w_out * u / std::sqrt(1 + u * u / 9);
        }
      }
      (*r)[k++] = wd * res;
    }
    // Silhouette containment, as a mean over samples and views.
    const double ws = std::sqrt(
        options.silhouette_weight /
        std::max<size_t>(1, silhouette_vertices.size() * cameras.size()));
    for (int v : silhouette_vertices) {
      const Vector3d q = position(v);
      for (size_t c = 0; c < cameras.size(); ++c) {
        Eigen::Vector2d uv;
        double res = 0;
        if (cameras[c].ProjectIfInFront(q, &uv))
          res =
              std::max(0.0, Bilinear(sdf[c], uv)) / options.silhouette_sigma_px;
        (*r)[k++] = ws * res;
      }
    }
    // Silhouette coverage, as a mean over the contour samples.
    const double wc =
        std::sqrt(options.coverage_weight / std::max(1, NumContour()));
    for (size_t c = 0; c < cameras.size(); ++c)
      for (size_t i = 0; i < contour[c].size(); ++i) {
        Eigen::Vector2d d = Eigen::Vector2d::Zero();
        Eigen::Vector2d uv;
        if (contour_corr[c][i] >= 0 &&
            cameras[c].ProjectIfInFront(position(contour_corr[c][i]), &uv)) {
          const Eigen::Vector2d u =
              (uv - contour[c][i]) / options.coverage_sigma_px;
          d = u / std::sqrt(1 + u.squaredNorm() / 900);
        }
        (*r)[k++] = wc * d.x();
        (*r)[k++] = wc * d.y();
      }
    // Standing: the lowest body vertex rests on the lowest point of the
    // person (the shoe's sole) plus a sole's thickness. Hair and shoes
    // otherwise let the body float up inside its silhouettes.
    (*r)[k++] =
        sole_vertex >= 0 && !symmetric
            ? std::sqrt(options.floor_weight) *
                  (position(sole_vertex).dot(up) - floor_up - options.sole_m) /
                  0.003
            : 0.0;
    // Priors: rotations towards the rest pose, macros towards the middle.
    const double wp = std::sqrt(0.05 * options.pose_prior_weight);
    for (size_t b = 0; b < bone_ids.size(); ++b) {
      const Vector3d local =
          bone_frame[b].transpose() * x.segment<3>(kBones + 3 * b);
      for (int a = 0; a < 3; ++a) (*r)[k++] = wp * local[a] / bone_sigma[b][a];
      // Elbows and knees bend one way only (positive about their hinge).
      (*r)[k++] = bone_min_bend[b] > -M_PI
                      ? std::min(0.0, local[1] - bone_min_bend[b]) / 0.03
                      : 0.0;
    }
    const double wm = std::sqrt(0.01 * options.shape_prior_weight);
    for (int m = 0; m < kNumMacros; ++m) {
      const bool ethnic = m >= 1 && m <= 3;
      (*r)[k++] = wm * (x[kMacros + m] - (ethnic ? 1.0 / 3 : 0.5)) / 0.5;
    }
    DS_CHECK(k == r->size());
  }

  // Posed body vertices (world) and area-weighted normals.
  void Posed(const VectorXd& x, MatrixX3dR* vertices,
             MatrixX3dR* normals) const {
    TriangleMesh mesh = PoseBody(model, Decode(x)).mesh;
    mesh.ComputeVertexNormals();
    *vertices = mesh.vertices;
    *normals = mesh.vertex_normals;
  }

  // Nearest body vertex of every point within max_distance_m whose normal
  // faces the same way.
  void Correspond(const VectorXd& x) {
    MatrixX3dR vertices, normals;
    Posed(x, &vertices, &normals);
    MatrixX3dR body(body_vertices.size(), 3);
    for (size_t i = 0; i < body_vertices.size(); ++i)
      body.row(i) = vertices.row(body_vertices[i]);
    const PointGrid grid(body, max_distance_m);
    corr.assign(points.size(), -1);
    corr_normal.assign(points.size(), Vector3d::Zero());
    ParallelFor(
        static_cast<int64_t>(points.size()),
        [&](int64_t i) {
          const int j = grid.Nearest(points[i], max_distance_m, [&](int j) {
            return normals.row(body_vertices[j]).dot(point_normals[i]) > 0.3;
          });
          if (j < 0) return;
          corr[i] = body_vertices[j];
          corr_normal[i] = normals.row(body_vertices[j]).transpose();
        },
        options.num_threads);
    sole_vertex = -1;
    double lowest = 1e30;
    for (int v : body_vertices) {
      const double h = vertices.row(v).dot(up);
      if (h < lowest) {
        lowest = h;
        sole_vertex = v;
      }
    }
    // Each contour sample: the nearest projected silhouette vertex.
    contour_corr.assign(cameras.size(), {});
    ParallelFor(
        static_cast<int64_t>(cameras.size()),
        [&](int64_t c) {
          std::vector<Eigen::Vector2d> uv(silhouette_vertices.size());
          std::vector<char> ok(silhouette_vertices.size(), 0);
          for (size_t s = 0; s < silhouette_vertices.size(); ++s)
            ok[s] = cameras[c].ProjectIfInFront(
                vertices.row(silhouette_vertices[s]).transpose(), &uv[s]);
          contour_corr[c].assign(contour[c].size(), -1);
          for (size_t i = 0; i < contour[c].size(); ++i) {
            double best = 1e30;
            for (size_t s = 0; s < uv.size(); ++s) {
              const double d2 = (uv[s] - contour[c][i]).squaredNorm();
              if (ok[s] && d2 < best) {
                best = d2;
                contour_corr[c][i] = silhouette_vertices[s];
              }
            }
          }
        },
        options.num_threads);
  }
};

// Levenberg-Marquardt over the `free` parameters, forward-difference
// Jacobian columns in parallel. Returns the iterations taken.
int Minimize(const Problem& problem, const std::vector<int>& free,
             const VectorXd& lower, const VectorXd& upper, int iterations,
             VectorXd* x, double* final_cost, int num_threads) {
  VectorXd r;
  problem.Residuals(*x, &r);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  const int m = static_cast<int>(free.size());
  int it = 0;
  for (; it < iterations; ++it) {
    ThrowIfInterrupted();
    Eigen::MatrixXd J(r.size(), m);
    ParallelFor(
        m,
        [&](int64_t c) {
          const int p = free[c];
          const double h = p < kMacros ? 1e-5 : (p < kBones ? 1e-4 : 1e-5);
          VectorXd xc = *x;
          xc[p] += h;
          VectorXd rc;
          problem.Residuals(xc, &rc);
          J.col(c) = (rc - r) / h;
        },
        num_threads);
    const Eigen::MatrixXd A = J.transpose() * J;
    const VectorXd g = J.transpose() * r;
    bool accepted = false;
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      Eigen::MatrixXd D = A;
      D.diagonal().array() += lambda * (A.diagonal().array() + 1e-9);
      const VectorXd step = D.ldlt().solve(-g);
      VectorXd xn = *x;
      for (int c = 0; c < m; ++c)
        xn[free[c]] =
            std::clamp(xn[free[c]] + step[c], lower[free[c]], upper[free[c]]);
      VectorXd rn;
      problem.Residuals(xn, &rn);
      const double cn = rn.squaredNorm();
      if (cn < cost) {
        accepted = true;
        const double gain = cost - cn;
        *x = xn;
        r = rn;
        cost = cn;
        lambda = std::max(lambda / 3, 1e-7);
        if (gain < 1e-7 * cost) it = iterations;  // converged
      } else {
        lambda *= 6;
      }
    }
    if (!accepted) break;
  }
  *final_cost = cost;
  return it;
}

// Initial placement: the rest body standing on the lowest extent point,
// centred on the extent, as tall as it, facing `yaw` about `up`.
void InitialPose(const BodyModel& model, const BodyFitInput& input,
                 double yaw_rad, Problem* problem, VectorXd* x) {
  const Vector3d up = input.up.normalized();
  Vector3d a = up.unitOrthogonal(), b = up.cross(a);
  const MatrixX3dR& extent =
      input.extent.rows() > 0 ? input.extent : input.points;
  double lo = 1e30, hi = -1e30, alo = 1e30, ahi = -1e30, blo = 1e30,
         bhi = -1e30;
  for (int i = 0; i < extent.rows(); ++i) {
    const Vector3d p = extent.row(i).transpose();
    lo = std::min(lo, p.dot(up));
    hi = std::max(hi, p.dot(up));
    alo = std::min(alo, p.dot(a));
    ahi = std::max(ahi, p.dot(a));
    blo = std::min(blo, p.dot(b));
    bhi = std::max(bhi, p.dot(b));
  }
  const MatrixX3dR& rest = problem->rest_fixed;
  Vector3d rlo = Vector3d::Constant(1e30), rhi = Vector3d::Constant(-1e30);
  for (int v : problem->body_vertices) {
    rlo = rlo.cwiseMin(rest.row(v).transpose());
    rhi = rhi.cwiseMax(rest.row(v).transpose());
  }
  // Hair and shoes make a person about 2 % taller than the body.
  problem->s0 = 0.98 * (hi - lo) / (rhi.y() - rlo.y());
  problem->up = up;
  problem->floor_up = lo;
  const Vector3d forward = std::cos(yaw_rad) * a + std::sin(yaw_rad) * b;
  Eigen::Matrix3d R0;
  R0.col(1) = up;
  R0.col(2) = forward;
  R0.col(0) = up.cross(forward);
  problem->R0 = R0;
  const Vector3d base_model(0.5 * (rlo.x() + rhi.x()), rlo.y(),
                            0.5 * (rlo.z() + rhi.z()));
  const Vector3d base_world =
      0.5 * (alo + ahi) * a + 0.5 * (blo + bhi) * b + (lo - 0.01) * up;
  *x = VectorXd::Zero(problem->NumParams());
  SetMacros(BodyMacros{}, x);
  x->segment<3>(kTrans) = base_world - problem->s0 * R0 * base_model;
}

// Rendered body pixels that fall outside the masks (> 1 px off).
double OutsideShare(const Problem& problem, const TriangleMesh& body) {
  TriangleMesh mesh = body;
  mesh = RemoveUnreferencedVertices(mesh);
  const RayCaster caster(mesh);
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  int64_t outside = 0, total = 0;
  for (size_t c = 0; c < problem.cameras.size(); ++c) {
    const cv::Mat depth = caster.Render(problem.cameras[c], render).depth_m;
    for (int y = 0; y < depth.rows; ++y)
      for (int x = 0; x < depth.cols; ++x) {
        if (depth.at<float>(y, x) <= 0) continue;
        ++total;
        if (problem.sdf[c].at<float>(y, x) > 1.0f) ++outside;
      }
  }
  return total > 0 ? static_cast<double>(outside) / total : 1.0;
}

void CheckInput(const BodyFitInput& input) {
  if (input.cameras.empty()) Fail("fit-body: no cameras");
  if (input.masks.size() != input.cameras.size())
    Fail("fit-body: {} masks for {} cameras", input.masks.size(),
         input.cameras.size());
  for (size_t c = 0; c < input.cameras.size(); ++c)
    if (input.masks[c].cols != input.cameras[c].width ||
        input.masks[c].rows != input.cameras[c].height ||
        input.masks[c].type() != CV_8U)
      Fail("fit-body: the mask of camera '{}' is not {}x{} 8-bit",
           input.cameras[c].name, input.cameras[c].width,
           input.cameras[c].height);
  if (input.points.rows() < 20)
    Fail("fit-body: only {} surface points to fit to", input.points.rows());
  if (input.normals.rows() != input.points.rows())
    Fail("fit-body: {} normals for {} points", input.normals.rows(),
         input.points.rows());
  if (!input.points.allFinite() || !input.normals.allFinite())
    Fail("fit-body: the surface points are not finite");
}

Problem MakeProblem(const BodyModel& model, const BodyFitInput& input,
                    const BodyFitOptions& options) {
  Problem problem{model, options};
  problem.rest_fixed = model.Shape(MacroTargetWeights(BodyMacros{}));
  const MatrixX3dR& rest = problem.rest_fixed;
  for (const std::string& name : FittedBones()) {
    const int b = model.BoneIndex(name);
    if (b < 0) Fail("body model: skeleton has no bone '{}'", name);
    problem.bone_ids.push_back(b);
    problem.bone_sigma.push_back(BoneSigma(name));
    const Vector3d axis =
        (model.BoneTail(rest, b) - model.BoneHead(rest, b)).normalized();
    // Hinge: knees bend about the body's left-right axis; elbows about the
    // normal of the arm's plane with the forward axis.
    Vector3d hinge = name.rfind("lowerarm", 0) == 0
                         ? Vector3d(axis.cross(Vector3d::UnitZ()))
                         : Vector3d::UnitX();
    hinge = (hinge - hinge.dot(axis) * axis).normalized();
    Eigen::Matrix3d frame;
    frame.col(0) = axis;
    frame.col(1) = hinge;
    frame.col(2) = axis.cross(hinge);
    problem.bone_frame.push_back(frame);
    // Hinges: flexion is positive about the hinge axis for both (forearm
    // forward, shin back); a little hyperextension is allowed.
    problem.bone_min_bend.push_back(name.rfind("lowerleg", 0) == 0   ? -0.05
                                    : name.rfind("lowerarm", 0) == 0 ? -0.2
                                                                     : -M_PI);
  }
  std::vector<char> used(model.base().NumVertices(), 0);
  for (int f = 0; f < model.base().NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) used[model.base().faces(f, k)] = 1;
  for (size_t v = 0; v < used.size(); ++v)
    if (used[v]) problem.body_vertices.push_back(static_cast<int>(v));
  const int nb = static_cast<int>(problem.body_vertices.size());
  const int step_s = std::max(1, nb / options.silhouette_samples);
  for (int i = 0; i < nb; i += step_s)
    problem.silhouette_vertices.push_back(problem.body_vertices[i]);
  const int np = static_cast<int>(input.points.rows());
  const int step_p = std::max(1, np / options.max_points);
  for (int i = 0; i < np; i += step_p) {
    problem.points.push_back(input.points.row(i).transpose());
    problem.point_normals.push_back(input.normals.row(i).transpose());
  }
  for (size_t c = 0; c < input.cameras.size(); ++c) {
    const Camera& full = input.cameras[c];
    const double s =
        std::min(1.0, options.mask_size_px / std::max(full.width, full.height));
    const Camera cam = ScaledCamera(full, s);
    cv::Mat mask;
    cv::resize(input.masks[c], mask, cv::Size(cam.width, cam.height), 0, 0,
               cv::INTER_AREA);
    problem.cameras.push_back(cam);
    problem.sdf.push_back(SignedDistance(mask));
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask > 127, contours, cv::RETR_LIST,
                     cv::CHAIN_APPROX_NONE);
    size_t total = 0;
    for (const auto& c : contours) total += c.size();
    const size_t every =
        std::max<size_t>(1, total / std::max(1, options.contour_samples));
    std::vector<Eigen::Vector2d> samples;
    size_t k = 0;
    for (const auto& c : contours)
      for (const cv::Point& p : c)
        if (k++ % every == 0) samples.push_back(Eigen::Vector2d(p.x, p.y));
    problem.contour.push_back(std::move(samples));
  }
  return problem;
}

// A stage: `rounds` of correspondences, each followed by `iterations` LM
// steps over `free`.
double RunStage(Problem* problem, const std::vector<int>& free,
                const VectorXd& lower, const VectorXd& upper, int rounds,
                int iterations, VectorXd* x, int* total_iterations) {
  double cost = 0;
  for (int round = 0; round < rounds; ++round) {
    problem->Correspond(*x);
    *total_iterations += Minimize(*problem, free, lower, upper, iterations, x,
                                  &cost, problem->options.num_threads);
  }
  return cost;
}

Vector3d ToAxisAngle(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// Cost of `x` with correspondences made for it.
double FreshCost(Problem* problem, const VectorXd& x) {
  problem->Correspond(x);
  VectorXd r;
  problem->Residuals(x, &r);
  return r.squaredNorm();
}

// Limbs caught in a wrong basin (a forearm folded across the chest while
// the photos show it raised, a foot turned back): each limb restarts from a
// few other bends and keeps the best after a short refit of the limb.
void SearchLimbs(Problem* problem, const VectorXd& lower, const VectorXd& upper,
                 VectorXd* x, int* iterations) {
  // Index of a fitted bone (its parameters start at kBones + 3 * index).
  auto index = [&](const std::string& bone) {
    const auto& bones = FittedBones();
    const int k = static_cast<int>(std::find(bones.begin(), bones.end(), bone) -
                                   bones.begin());
    DS_CHECK(k < static_cast<int>(bones.size()));
    return k;
  };
  auto param = [&](const std::string& bone) {
    return kBones + 3 * index(bone);
  };
  auto frame = [&](const std::string& bone) {
    return problem->bone_frame[index(bone)];
  };
  double cost = FreshCost(problem, *x);
  for (const char* side : {"L", "R"})
    for (const bool arm : {true, false}) {
      const std::string upper_bone =
          fmt::format(arm ? "upperarm01.{}" : "upperleg01.{}", side);
      const std::string lower_bone =
          fmt::format(arm ? "lowerarm01.{}" : "lowerleg01.{}", side);
      const std::string end_bone =
          fmt::format(arm ? "wrist.{}" : "foot.{}", side);
      const int pu = param(upper_bone), pl = param(lower_bone),
                pe = param(end_bone);
      std::vector<int> free;
      for (int p : {pu, pl, pe})
        for (int a = 0; a < 3; ++a) free.push_back(p + a);
      // Candidates: (turn of the upper bone in its frame, bend of the lower
      // bone about its hinge or NaN to keep it, reset the end bone).
      struct Candidate {
        Vector3d upper_turn;
        double bend_deg;
        bool reset_end;
      };
      const double keep = std::nan("");
      std::vector<Candidate> candidates;
      const double big = arm ? 90 : 60;
      // The upper bone kept, twisted either way (the plane the lower bone
      // folds in) or swung, each with the lower bone kept or bent.
      std::vector<Vector3d> turns = {Vector3d::Zero()};
      for (int axis : {0, 1, 2})
        for (double sign : {1.0, -1.0}) {
          if (axis == 0 && !arm) continue;  // hips hardly twist
          Vector3d turn = Vector3d::Zero();
          turn[axis] = sign * (axis == 0 ? 90 : arm ? 60 : 35) * M_PI / 180;
          turns.push_back(turn);
        }
      for (const Vector3d& turn : turns)
        for (double bend : {keep, 0.0, big})
          if (!(turn.isZero() && std::isnan(bend)))
            candidates.push_back({turn, bend, false});
      candidates.push_back({Vector3d::Zero(), keep, true});
      double best_cost = 1e300;
      VectorXd best;
      for (const Candidate& c : candidates) {
        VectorXd xc = *x;
        const Eigen::Matrix3d fu = frame(upper_bone);
        xc.segment<3>(pu) = ToAxisAngle(AxisAngle(fu * c.upper_turn) *
                                        AxisAngle(x->segment<3>(pu)));
        if (!std::isnan(c.bend_deg))
          xc.segment<3>(pl) =
              frame(lower_bone).col(1) * c.bend_deg * M_PI / 180;
        if (c.reset_end) xc.segment<3>(pe).setZero();
        RunStage(problem, free, lower, upper, 1, 3, &xc, iterations);
        const double cc = FreshCost(problem, xc);
        if (cc < best_cost) {
          best_cost = cc;
          best = xc;
        }
      }
      // The winner, refined once more, replaces the limb if it is better.
      if (best.size() == 0) continue;
      RunStage(problem, free, lower, upper, 1, 3, &best, iterations);
      const double cb = FreshCost(problem, best);
      if (cb < 0.98 * cost) {
        cost = cb;
        *x = best;
      }
    }
}

// The fit's quality and whether it is good enough to use.
void Assess(const BodyModel& model, const VectorXd& x,
            const BodyFitOptions& options, Problem* problem_ptr,
            BodyFit* fit_ptr) {
  Problem& problem = *problem_ptr;
  BodyFit& fit = *fit_ptr;
  fit.params = problem.Decode(x);
  fit.body = PoseBody(model, fit.params);
  problem.Correspond(x);
  std::vector<double> distances;
  double inside2 = 0;
  int inside = 0, near = 0;
  for (size_t i = 0; i < problem.points.size(); ++i) {
    if (problem.corr[i] < 0) continue;
    ++near;
    const Vector3d q = fit.body.mesh.vertices.row(problem.corr[i]).transpose();
    const double s = (problem.points[i] - q).dot(problem.corr_normal[i]);
    distances.push_back(std::abs(s));
    if (s < 0) {
      inside2 += s * s;
      ++inside;
    }
  }
  fit.near_share = static_cast<double>(near) / problem.points.size();
  if (!distances.empty()) {
    std::nth_element(distances.begin(),
                     distances.begin() + distances.size() / 2, distances.end());
    fit.median_distance_m = distances[distances.size() / 2];
  } else {
    fit.median_distance_m = 1e9;
  }
  fit.inside_rms_m = inside > 0 ? std::sqrt(inside2 / inside) : 0;
  fit.outside_share = OutsideShare(problem, fit.body.mesh);
  fit.self_penetration_share =
      SelfPenetrationShare(fit.body, 1500, options.num_threads);
  fit.used = true;
  if (fit.outside_share > options.max_outside_share) {
    fit.used = false;
    fit.reason = fmt::format(
        "{:.1f} % of the fitted body's pixels lie outside the masks (at most "
        "{:.1f} %)",
        100 * fit.outside_share, 100 * options.max_outside_share);
  } else if (fit.near_share < options.min_near_share) {
    fit.used = false;
    fit.reason = fmt::format(
        "only {:.0f} % of the surface points lie near the fitted body (at "
        "least {:.0f} %)",
        100 * fit.near_share, 100 * options.min_near_share);
  } else if (fit.self_penetration_share > options.max_self_penetration_share) {
    fit.used = false;
    fit.reason = fmt::format(
        "{:.2f} % of the fitted body lies inside itself (a limb through the "
        "torso; at most {:.2f} %)",
        100 * fit.self_penetration_share,
        100 * options.max_self_penetration_share);
  } else if (fit.median_distance_m > options.max_median_distance_m) {
    fit.used = false;
    fit.reason = fmt::format(
        "the surface points lie {:.1f} mm from the fitted body (median; at "
        "most {:.1f})",
        1e3 * fit.median_distance_m, 1e3 * options.max_median_distance_m);
  }
}

}  // namespace

namespace {

// The muscle/weight targets meet at 0.5 with zero slope: the shape starts
// from the best corner of a small grid of (male, muscle, weight) instead.
VectorXd BestShapeCorner(Problem* problem, const VectorXd& x) {
  problem->Correspond(x);
  double best_cost = 1e300;
  VectorXd best_x = x;
  for (double male : {0.15, 0.85})
    for (double muscle : {0.3, 0.7})
      for (double weight : {0.3, 0.7}) {
        VectorXd xs = x;
        BodyMacros m = MacrosOf(x);
        m.male = male;
        m.muscle = muscle;
        m.weight = weight;
        SetMacros(m, &xs);
        VectorXd r;
        problem->Residuals(xs, &r);
        if (r.squaredNorm() < best_cost) {
          best_cost = r.squaredNorm();
          best_x = xs;
        }
      }
  return best_x;
}

}  // namespace

BodyFit FitBody(const BodyModel& model, const BodyFitInput& input,
                const BodyFitOptions& options) {
  options.Check();
  CheckInput(input);
  const auto start = std::chrono::steady_clock::now();
  auto last = start;
  auto say = [&](const std::string& s) {
    const auto now = std::chrono::steady_clock::now();
    const double step = std::chrono::duration<double>(now - last).count();
    last = now;
    if (options.progress)
      options.progress(s + (step > 0.05
                                ? fmt::format(" (previous step {:.1f} s)", step)
                                : ""));
  };
  Problem problem = MakeProblem(model, input, options);
  const int n = problem.NumParams();
  VectorXd lower = VectorXd::Constant(n, -1e9),
           upper = VectorXd::Constant(n, 1e9);
  lower[kScale] = -0.1;  // the height gives the scale within a few %
  upper[kScale] = 0.1;
  for (int m = 0; m < kNumMacros; ++m) {
    lower[kMacros + m] = m >= 1 && m <= 3 ? 0.02 : 0;  // ethnic mix
    upper[kMacros + m] = 1;
  }
  for (int p = kBones; p < n; ++p) {
    lower[p] = -2.5;
    upper[p] = 2.5;
  }
  std::vector<int> global, posed, all;
  for (int p = 0; p < kMacros; ++p) global.push_back(p);
  posed = global;
  for (int p = kBones; p < n; ++p) posed.push_back(p);
  for (int p = 0; p < n; ++p) all.push_back(p);

  BodyFit fit;
  fit.points = static_cast<int>(problem.points.size());
  // 1. Global pose from several headings, at the height's scale.
  say(fmt::format("body fit: global pose from {} headings, {} points",
                  options.yaw_starts, fit.points));
  struct Start {
    double cost, yaw_deg, s0;
    Eigen::Matrix3d R0;
    VectorXd x;
  };
  std::vector<Start> starts;
  std::vector<int> rigid(global.begin() + kRot, global.end());
  problem.symmetric = true;
  problem.max_distance_m = 0.15;
  for (int k = 0; k < options.yaw_starts; ++k) {
    const double yaw = 2 * M_PI * k / options.yaw_starts;
    VectorXd x;
    InitialPose(model, input, yaw, &problem, &x);
    const double cost =
        RunStage(&problem, rigid, lower, upper, 3, 4, &x, &fit.iterations);
    starts.push_back(
        {cost, 360.0 * k / options.yaw_starts, problem.s0, problem.R0, x});
  }
  std::sort(starts.begin(), starts.end(),
            [](const Start& a, const Start& b) { return a.cost < b.cost; });
  // 2. The joints, from the best heading and the best one facing the other
  // way (front and back are the usual confusion).
  std::vector<Start> candidates = {starts[0]};
  for (const Start& s : starts)
    if (std::abs(std::remainder(s.yaw_deg - starts[0].yaw_deg, 360.0)) > 120) {
      candidates.push_back(s);
      break;
    }
  say("body fit: joints");
  Start best{1e300, 0, 0, Eigen::Matrix3d::Identity(), VectorXd()};
  for (Start& c : candidates) {
    problem.R0 = c.R0;
    problem.s0 = c.s0;
    problem.symmetric = true;
    problem.max_distance_m = 0.15;
    RunStage(&problem, posed, lower, upper, 3, 4, &c.x, &fit.iterations);
    problem.symmetric = false;
    problem.max_distance_m = options.max_distance_m;
    c.cost =
        RunStage(&problem, posed, lower, upper, 2, 4, &c.x, &fit.iterations);
    if (c.cost < best.cost) best = c;
  }
  problem.R0 = best.R0;
  problem.s0 = best.s0;
  fit.start_yaw_deg = best.yaw_deg;
  VectorXd x = best.x;
  say("body fit: limb restarts");
  SearchLimbs(&problem, lower, upper, &x, &fit.iterations);
  // 3. The shape too.
  say("body fit: joints and shape");
  problem.symmetric = false;
  problem.max_distance_m = options.max_distance_m;
  problem.macros_free = true;
  x = BestShapeCorner(&problem, x);
  RunStage(&problem, all, lower, upper, 8, 6, &x, &fit.iterations);

  Assess(model, x, options, &problem, &fit);
  fit.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  say(fmt::format(
      "body fit: {} iterations in {:.1f} s; median distance {:.1f} mm, {:.1f} "
      "% of its pixels outside the masks: {}",
      fit.iterations, fit.seconds, 1e3 * fit.median_distance_m,
      100 * fit.outside_share, fit.used ? "used" : "not used"));
  return fit;
}

}  // namespace diffustereo
