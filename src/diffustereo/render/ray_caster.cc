#include "diffustereo/render/ray_caster.h"

#include <embree3/rtcore.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>

#include "diffustereo/util/error.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

namespace {

RTCDevice SharedDevice() {
  static RTCDevice device = [] {
    RTCDevice d = rtcNewDevice(nullptr);
    if (!d) throw Error("Embree: cannot create a device");
    rtcSetDeviceErrorFunction(
        d,
        [](void*, RTCError code, const char* message) {
          LogWarning("Embree error {}: {}", static_cast<int>(code),
                     message ? message : "");
        },
        nullptr);
    return d;
  }();
  return device;
}

struct SphereData {
  Eigen::Vector3d center;  // local frame (world - offset)
  double radius;
};

// Embree context carrying the ray in double precision, so that analytic
// spheres are intersected exactly (float rays lose ~1e-5 m near silhouettes).
struct DoubleContext {
  RTCIntersectContext base;
  Eigen::Vector3d origin;     // local frame
  Eigen::Vector3d direction;  // unit
  double sphere_t = 0;        // last accepted sphere hit
};

// Hit distance of a ray and a sphere in double; +inf if none in (t_min,
// t_max).
double RaySphere(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                 const SphereData& s, double t_min, double t_max) {
  const Eigen::Vector3d oc = o - s.center;
  const double tc = -oc.dot(d);  // closest approach (unit d)
  const Eigen::Vector3d q = oc + tc * d;
  const double h2 = s.radius * s.radius - q.squaredNorm();
  const double inf = std::numeric_limits<double>::infinity();
  if (h2 < 0) return inf;
  const double h = std::sqrt(h2);
  if (tc - h > t_min && tc - h < t_max) return tc - h;
  if (tc + h > t_min && tc + h < t_max) return tc + h;
  return inf;
}

void SphereBounds(const RTCBoundsFunctionArguments* args) {
  const auto* s = static_cast<const SphereData*>(args->geometryUserPtr);
  const double pad = 1e-6 * (1 + s->radius + s->center.norm());
  RTCBounds* b = args->bounds_o;
  b->lower_x = static_cast<float>(s->center.x() - s->radius - pad);
  b->lower_y = static_cast<float>(s->center.y() - s->radius - pad);
  b->lower_z = static_cast<float>(s->center.z() - s->radius - pad);
  b->upper_x = static_cast<float>(s->center.x() + s->radius + pad);
  b->upper_y = static_cast<float>(s->center.y() + s->radius + pad);
  b->upper_z = static_cast<float>(s->center.z() + s->radius + pad);
}

void SphereIntersect(const RTCIntersectFunctionNArguments* args) {
  DS_CHECK(args->N == 1);  // only rtcIntersect1 is used
  if (!args->valid[0]) return;
  auto* ctx = reinterpret_cast<DoubleContext*>(args->context);
  const auto* s = static_cast<const SphereData*>(args->geometryUserPtr);
  auto* rayhit = reinterpret_cast<RTCRayHit*>(args->rayhit);
  const double t = RaySphere(ctx->origin, ctx->direction, *s, 0.0,
                             static_cast<double>(rayhit->ray.tfar));
  if (!std::isfinite(t)) return;
  rayhit->ray.tfar = static_cast<float>(t);
  ctx->sphere_t = t;
  const Eigen::Vector3d n =
      (ctx->origin + t * ctx->direction - s->center) / s->radius;
  rayhit->hit.Ng_x = static_cast<float>(n.x());
  rayhit->hit.Ng_y = static_cast<float>(n.y());
  rayhit->hit.Ng_z = static_cast<float>(n.z());
  rayhit->hit.u = 0;
  rayhit->hit.v = 0;
  rayhit->hit.primID = args->primID;
  rayhit->hit.geomID = args->geomID;
  rayhit->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

void SphereOccluded(const RTCOccludedFunctionNArguments* args) {
  DS_CHECK(args->N == 1);
  if (!args->valid[0]) return;
  auto* ctx = reinterpret_cast<DoubleContext*>(args->context);
  const auto* s = static_cast<const SphereData*>(args->geometryUserPtr);
  auto* ray = reinterpret_cast<RTCRay*>(args->ray);
  if (std::isfinite(RaySphere(ctx->origin, ctx->direction, *s, 0.0,
                              static_cast<double>(ray->tfar))))
    ray->tfar = -std::numeric_limits<float>::infinity();
}

// Closest point to p on triangle abc (region test on barycentrics).
Eigen::Vector3d ClosestOnTriangleRegions(const Eigen::Vector3d& p,
                                         const Eigen::Vector3d& a,
                                         const Eigen::Vector3d& b,
                                         const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// The nearest point on the three edges: exact for degenerate triangles.
Eigen::Vector3d ClosestOnEdges(const Eigen::Vector3d& p,
                               const Eigen::Vector3d& a,
                               const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c) {
  auto on_segment = [&](const Eigen::Vector3d& s, const Eigen::Vector3d& e) {
    const Eigen::Vector3d d = e - s;
    const double len2 = d.squaredNorm();
    const double t =
        len2 > 0 ? std::clamp((p - s).dot(d) / len2, 0.0, 1.0) : 0.0;
    return Eigen::Vector3d(s + t * d);
  };
  Eigen::Vector3d best = on_segment(a, b);
  for (const Eigen::Vector3d& q : {on_segment(b, c), on_segment(c, a)})
    if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
  return best;
}

// Zero-area triangles (coincident or collinear vertices, as Poisson meshes
// have) make the region test divide 0 by 0; fall back to the edges.
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p,
                                  const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c) {
  const Eigen::Vector3d q = ClosestOnTriangleRegions(p, a, b, c);
  return q.allFinite() ? q : ClosestOnEdges(p, a, b, c);
}

}  // namespace

struct RayCaster::Impl {
  struct MeshData {
    MatrixX3dR vertices;  // local frame
    MatrixX3iR faces;
    MatrixX3dR face_normals;
    MatrixX3dR vertex_normals;  // may be empty
  };
  struct Geometry {
    bool is_sphere = false;
    int index = 0;  // into meshes or spheres
  };

  RTCScene scene = nullptr;
  bool committed = false;
  bool has_offset = false;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // world = local + offset
  std::vector<std::unique_ptr<MeshData>> meshes;
  std::vector<std::unique_ptr<SphereData>> spheres;
  std::vector<Geometry> geometries;  // by Embree geometry id

  Impl() {
    scene = rtcNewScene(SharedDevice());
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
  }
  ~Impl() { rtcReleaseScene(scene); }

  void SetOffset(const Eigen::Vector3d& o) {
    if (!has_offset) offset = o;
    has_offset = true;
  }

  RayHit Trace(const Eigen::Vector3d& origin_world, const Eigen::Vector3d& dir,
               double max_distance, bool want_normal, bool smooth) const;
};

RayCaster::RayCaster() : impl_(std::make_unique<Impl>()) {}

RayCaster::RayCaster(const TriangleMesh& mesh) : RayCaster() {
  AddMesh(mesh);
  Commit();
}

RayCaster::~RayCaster() = default;

int RayCaster::AddMesh(const TriangleMesh& mesh) {
  if (impl_->committed) throw InternalError("RayCaster: AddMesh after Commit");
  if (mesh.NumFaces() == 0) Fail("ray caster: mesh has no faces");
  mesh.Check("ray caster mesh");
  impl_->SetOffset(0.5 * (mesh.MinCorner() + mesh.MaxCorner()));
  auto data = std::make_unique<Impl::MeshData>();
  data->vertices = mesh.vertices.rowwise() - impl_->offset.transpose();
  data->faces = mesh.faces;
  TriangleMesh local;
  local.vertices = data->vertices;
  local.faces = data->faces;
  data->face_normals = local.FaceNormals();
  if (mesh.vertex_normals.rows() == mesh.NumVertices())
    data->vertex_normals = mesh.vertex_normals;

  RTCGeometry geom = rtcNewGeometry(SharedDevice(), RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
      mesh.NumVertices()));
  auto* ib = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                              3 * sizeof(unsigned), mesh.NumFaces()));
  if (!vb || !ib) {
    rtcReleaseGeometry(geom);
    Fail("ray caster: out of memory for {} faces", mesh.NumFaces());
  }
  for (int v = 0; v < mesh.NumVertices(); ++v)
    for (int k = 0; k < 3; ++k)
      vb[3 * v + k] = static_cast<float>(data->vertices(v, k));
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      ib[3 * f + k] = static_cast<unsigned>(mesh.faces(f, k));
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  DS_CHECK(id == impl_->geometries.size());
  impl_->geometries.push_back({false, static_cast<int>(impl_->meshes.size())});
  impl_->meshes.push_back(std::move(data));
  return static_cast<int>(id);
}

int RayCaster::AddSphere(const Eigen::Vector3d& center, double radius_m) {
  if (impl_->committed)
    throw InternalError("RayCaster: AddSphere after Commit");
  if (!(radius_m > 0) || !center.allFinite())
    Fail("ray caster: sphere needs a finite centre and positive radius");
  impl_->SetOffset(center);
  auto data = std::make_unique<SphereData>();
  data->center = center - impl_->offset;
  data->radius = radius_m;
  RTCGeometry geom = rtcNewGeometry(SharedDevice(), RTC_GEOMETRY_TYPE_USER);
  rtcSetGeometryUserPrimitiveCount(geom, 1);
  rtcSetGeometryUserData(geom, data.get());
  rtcSetGeometryBoundsFunction(geom, SphereBounds, nullptr);
  rtcSetGeometryIntersectFunction(geom, SphereIntersect);
  rtcSetGeometryOccludedFunction(geom, SphereOccluded);
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  DS_CHECK(id == impl_->geometries.size());
  impl_->geometries.push_back({true, static_cast<int>(impl_->spheres.size())});
  impl_->spheres.push_back(std::move(data));
  return static_cast<int>(id);
}

void RayCaster::Commit() {
  if (impl_->geometries.empty()) Fail("ray caster: nothing to cast against");
  rtcCommitScene(impl_->scene);
  impl_->committed = true;
}

RayHit RayCaster::Impl::Trace(const Eigen::Vector3d& origin_world,
                              const Eigen::Vector3d& dir, double max_distance,
                              bool want_normal, bool smooth) const {
  if (!committed) throw InternalError("RayCaster: query before Commit");
  DoubleContext ctx;
  rtcInitIntersectContext(&ctx.base);
  ctx.origin = origin_world - offset;
  ctx.direction = dir;
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(ctx.origin.x());
  rh.ray.org_y = static_cast<float>(ctx.origin.y());
  rh.ray.org_z = static_cast<float>(ctx.origin.z());
  rh.ray.dir_x = static_cast<float>(dir.x());
  rh.ray.dir_y = static_cast<float>(dir.y());
  rh.ray.dir_z = static_cast<float>(dir.z());
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = static_cast<float>(std::min(max_distance, 1e30));
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene, &ctx.base, &rh);

  RayHit hit;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  const Geometry& g = geometries[rh.hit.geomID];
  hit.hit = true;
  hit.geometry_id = static_cast<int>(rh.hit.geomID);
  hit.primitive_id = static_cast<int>(rh.hit.primID);
  Eigen::Vector3d normal;
  if (g.is_sphere) {
    const SphereData& s = *spheres[g.index];
    hit.distance_m = ctx.sphere_t;
    normal = (ctx.origin + ctx.sphere_t * dir - s.center) / s.radius;
  } else {
    // Re-intersect the hit triangle in double: exact depth and barycentrics.
    const MeshData& m = *meshes[g.index];
    const int f = hit.primitive_id;
    const Eigen::Vector3d a = m.vertices.row(m.faces(f, 0));
    const Eigen::Vector3d b = m.vertices.row(m.faces(f, 1));
    const Eigen::Vector3d c = m.vertices.row(m.faces(f, 2));
    const Eigen::Vector3d e1 = b - a, e2 = c - a;
    const Eigen::Vector3d pvec = dir.cross(e2);
    const double det = e1.dot(pvec);
    if (std::abs(det) > 1e-300) {
      const Eigen::Vector3d tvec = ctx.origin - a;
      const Eigen::Vector3d qvec = tvec.cross(e1);
      hit.u = tvec.dot(pvec) / det;
      hit.v = dir.dot(qvec) / det;
      hit.distance_m = e2.dot(qvec) / det;
    } else {
      hit.u = rh.hit.u;
      hit.v = rh.hit.v;
      hit.distance_m = rh.ray.tfar;
    }
    if (want_normal) {
      if (smooth && m.vertex_normals.rows() > 0) {
        normal = (1 - hit.u - hit.v) * m.vertex_normals.row(m.faces(f, 0)) +
                 hit.u * m.vertex_normals.row(m.faces(f, 1)) +
                 hit.v * m.vertex_normals.row(m.faces(f, 2));
        normal.normalize();
      } else {
        normal = m.face_normals.row(f);
      }
    }
  }
  hit.point_in_world = origin_world + hit.distance_m * dir;
  if (want_normal) {
    if (normal.dot(dir) > 0) normal = -normal;
    hit.normal_in_world = normal;
  }
  return hit;
}

RayHit RayCaster::Cast(const Eigen::Vector3d& origin,
                       const Eigen::Vector3d& direction, double max_distance_m,
                       bool smooth_normal) const {
  return impl_->Trace(origin, direction.normalized(), max_distance_m, true,
                      smooth_normal);
}

void RenderOptions::Check() const {
  if (num_threads < 0) Fail("render: threads must not be negative");
}

RenderedView RayCaster::Render(const Camera& camera,
                               const RenderOptions& options) const {
  camera.Check();
  options.Check();
  const int w = camera.width, h = camera.height;
  RenderedView view;
  view.depth_m = cv::Mat::zeros(h, w, CV_32F);
  view.mask = cv::Mat::zeros(h, w, CV_8U);
  if (options.normals) view.normal_in_world = cv::Mat::zeros(h, w, CV_32FC3);
  if (options.ids) {
    view.triangle_id = cv::Mat(h, w, CV_32S, cv::Scalar(-1));
    view.barycentric = cv::Mat::zeros(h, w, CV_32FC2);
  }
  const Eigen::Vector3d center = camera.Center();
  const Eigen::Vector3d axis = camera.ViewDirection();
  const Eigen::Matrix3d world_from_cam = camera.R.transpose();
  const bool distorted = camera.HasDistortion();
  ParallelFor(
      h,
      [&](int64_t y) {
        float* depth = view.depth_m.ptr<float>(y);
        uint8_t* mask = view.mask.ptr<uint8_t>(y);
        for (int x = 0; x < w; ++x) {
          Eigen::Vector2d n;
          if (distorted) {
            n = camera.NormalizedFromPixel(
                Eigen::Vector2d(x, static_cast<double>(y)));
          } else {
            const double ny = (y - camera.K(1, 2)) / camera.K(1, 1);
            n = {(x - camera.K(0, 2) - camera.K(0, 1) * ny) / camera.K(0, 0),
                 ny};
          }
          const Eigen::Vector3d dir =
              (world_from_cam * Eigen::Vector3d(n.x(), n.y(), 1.0))
                  .normalized();
          const RayHit hit = impl_->Trace(center, dir, 1e30, options.normals,
                                          options.smooth_normals);
          if (!hit.hit) continue;
          const double z = hit.distance_m * dir.dot(axis);
          if (!(z > 0)) continue;
          depth[x] = static_cast<float>(z);
          mask[x] = 255;
          if (options.normals)
            view.normal_in_world.at<cv::Vec3f>(y, x) =
                cv::Vec3f(hit.normal_in_world.x(), hit.normal_in_world.y(),
                          hit.normal_in_world.z());
          if (options.ids) {
            view.triangle_id.at<int>(y, x) = hit.primitive_id;
            view.barycentric.at<cv::Vec2f>(y, x) = cv::Vec2f(hit.u, hit.v);
          }
        }
      },
      options.num_threads);
  return view;
}

RayCaster::ClosestPoint RayCaster::Closest(const Eigen::Vector3d& point,
                                           double max_distance_m) const {
  struct ClosestQuery {
    const Impl* impl;
    Eigen::Vector3d point;  // local frame
    ClosestPoint best;
  };
  if (!impl_->committed) throw InternalError("RayCaster: query before Commit");
  ClosestQuery q{impl_.get(), point - impl_->offset, {}};
  q.best.distance_m = std::numeric_limits<double>::infinity();
  RTCPointQuery query;
  query.x = static_cast<float>(q.point.x());
  query.y = static_cast<float>(q.point.y());
  query.z = static_cast<float>(q.point.z());
  query.time = 0;
  query.radius = static_cast<float>(std::min(max_distance_m, 1e30));
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  rtcPointQuery(
      impl_->scene, &query, &context,
      [](RTCPointQueryFunctionArguments* args) -> bool {
        auto* q = static_cast<ClosestQuery*>(args->userPtr);
        const auto& g = q->impl->geometries[args->geomID];
        Eigen::Vector3d closest;
        if (g.is_sphere) {
          const SphereData& s = *q->impl->spheres[g.index];
          Eigen::Vector3d dirv = q->point - s.center;
          if (dirv.norm() < 1e-300) dirv = Eigen::Vector3d::UnitX();
          closest = s.center + s.radius * dirv.normalized();
        } else {
          const auto& m = *q->impl->meshes[g.index];
          const int f = static_cast<int>(args->primID);
          closest = ClosestOnTriangle(q->point, m.vertices.row(m.faces(f, 0)),
                                      m.vertices.row(m.faces(f, 1)),
                                      m.vertices.row(m.faces(f, 2)));
        }
        const double d = (closest - q->point).norm();
        if (d >= q->best.distance_m) return false;
        q->best.distance_m = d;
        q->best.point_in_world = closest;
        q->best.geometry_id = static_cast<int>(args->geomID);
        q->best.primitive_id = static_cast<int>(args->primID);
        // Shrink the search, padded for float rounding of the query.
        const float radius = static_cast<float>(d * (1 + 1e-6) + 1e-7);
        if (radius < args->query->radius) {
          args->query->radius = radius;
          return true;
        }
        return false;
      },
      &q);
  if (std::isfinite(q.best.distance_m)) q.best.point_in_world += impl_->offset;
  return q.best;
}

std::vector<double> RayCaster::Distances(const MatrixX3dR& points,
                                         int num_threads) const {
  std::vector<double> out(points.rows());
  ParallelFor(
      points.rows(),
      [&](int64_t i) {
        out[i] = Closest(points.row(i).transpose()).distance_m;
      },
      num_threads);
  return out;
}

}  // namespace diffustereo
