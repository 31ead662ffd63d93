#include "diffustereo/synth/person.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "diffustereo/body/macros.h"
#include "diffustereo/geometry/subdivision.h"
#include "diffustereo/synth/noise.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/random.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void PersonOptions::Check() const {
  if (subdivisions < 0 || subdivisions > 3)
    Fail("person: subdivisions must be within 0..3, got {}", subdivisions);
  if (!(min_height_m > 0.5 && max_height_m >= min_height_m &&
        max_height_m < 2.5))
    Fail("person: height range [{}, {}] m is not plausible", min_height_m,
         max_height_m);
  if (pose_key < -1 || !(pose_blend >= 0 && pose_blend <= 1))
    Fail("person: pose key must be >= -1 and the blend within [0, 1]");
}

namespace {

double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Body parts that garments are defined on (skinning-weight groups).
enum Part { kTorso, kNeck, kHead, kArm, kHand, kHips, kLeg, kFoot, kNumParts };

// Part of each bone: that of its nearest "key" ancestor.
std::vector<int> BoneParts(const BodyModel& body) {
  const std::vector<std::pair<std::string, Part>> keys = {
      {"root", kTorso},       {"neck01", kNeck},      {"head", kHead},
      {"shoulder01.L", kArm}, {"shoulder01.R", kArm}, {"wrist.L", kHand},
      {"wrist.R", kHand},     {"pelvis.L", kHips},    {"pelvis.R", kHips},
      {"upperleg01.L", kLeg}, {"upperleg01.R", kLeg}, {"foot.L", kFoot},
      {"foot.R", kFoot}};
  std::vector<int> key_part(body.bones().size(), -1);
  for (const auto& [name, part] : keys) {
    const int b = body.BoneIndex(name);
    if (b < 0) Fail("body model: skeleton has no bone '{}'", name);
    key_part[b] = part;
  }
  std::vector<int> parts(body.bones().size(), kTorso);
  for (size_t b = 0; b < body.bones().size(); ++b) {
    int a = static_cast<int>(b);
    while (a >= 0 && key_part[a] < 0) a = body.bones()[a].parent;
    parts[b] = a >= 0 ? key_part[a] : kTorso;
  }
  return parts;
}

// Position along a joint chain j0 -> j1 -> j2 in [0, 2] (0 at j0).
double ChainCoordinate(const Eigen::Vector3d& p, const Eigen::Vector3d& j0,
                       const Eigen::Vector3d& j1, const Eigen::Vector3d& j2) {
  auto along = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                   double* dist) {
    const Eigen::Vector3d ab = b - a;
    const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
    *dist = (a + t * ab - p).norm();
    return t;
  };
  double d0, d1;
  const double t0 = along(j0, j1, &d0), t1 = along(j1, j2, &d1);
  return d0 <= d1 ? t0 : 1.0 + t1;
}

struct Garment {
  bool present = false;
  std::string kind;
  double thickness_m = 0;       // offset of the garment from the skin
  double fold_amplitude_m = 0;  // large folds
  double fold_wavelength_m = 0.05;
  double wrinkle_amplitude_m = 0.001;
  double wrinkle_wavelength_m = 0.01;
  uint32_t seed = 0;
};

// Fold displacement (metres) at rest point p: ridged anisotropic noise whose
// short wavelength runs along `axis` (limbs: rings around the limb) or across
// it (torso: vertical drapes).
double Folds(const Garment& g, const Eigen::Vector3d& p,
             const Eigen::Vector3d& axis, bool rings, double bunching) {
  const Eigen::Vector3d along = axis * p.dot(axis);
  const Eigen::Vector3d across = p - along;
  const double short_scale = 1.0 / g.fold_wavelength_m;
  const double long_scale = short_scale / 3.5;
  const Eigen::Vector3d q = rings ? along * short_scale + across * long_scale
                                  : along * long_scale + across * short_scale;
  const double ridge = 1.0 - std::abs(GradientNoise(q, g.seed));
  const double big = g.fold_amplitude_m * bunching * (ridge * ridge - 0.45);
  const double small =
      g.wrinkle_amplitude_m *
      GradientNoise(p / g.wrinkle_wavelength_m + Eigen::Vector3d(3.1, 0, 0),
                    g.seed + 1);
  return big + small;
}

Eigen::Matrix3d Rotation(const Eigen::Vector3d& axis, double degrees) {
  return Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized())
      .toRotationMatrix();
}

// Signed axis such that a positive rotation moves `bone_dir` towards
// `toward`.
Eigen::Vector3d OrientAxis(Eigen::Vector3d axis, const Eigen::Vector3d& dir,
                           const Eigen::Vector3d& toward) {
  axis.normalize();
  return axis.cross(dir).dot(toward) >= 0 ? axis : -axis;
}

// The rest pose's bones and joints, looked up by name.
struct RestSkeleton {
  const BodyModel& body;
  const MatrixX3dR& rest;

  // Error when the skeleton has no bone `name`.
  int Bone(const std::string& name) const {
    const int b = body.BoneIndex(name);
    if (b < 0) Fail("body model: skeleton has no bone '{}'", name);
    return b;
  }
  Eigen::Vector3d Head(const std::string& name) const {
    return body.BoneHead(rest, Bone(name));
  }
  Eigen::Vector3d Dir(int b) const {
    return Eigen::Vector3d(
        (body.BoneTail(rest, b) - body.BoneHead(rest, b)).normalized());
  }
  // Head of b0 to head of b1.
  Eigen::Vector3d DirBetween(int b0, int b1) const {
    return Eigen::Vector3d(
        (body.BoneHead(rest, b1) - body.BoneHead(rest, b0)).normalized());
  }
};

// Shape: sex, ethnicity mix, muscle, weight, height (the shape stream's first
// draws; the standing height in metres is drawn after the subdivision).
BodyMacros DrawShape(Random& shape_rng) {
  const double male = shape_rng.Bernoulli(0.5) ? shape_rng.Uniform(0.75, 1.0)
                                               : shape_rng.Uniform(0.0, 0.25);
  double eth[3] = {shape_rng.Uniform(), shape_rng.Uniform(),
                   shape_rng.Uniform()};
  BodyMacros macros;
  macros.male = male;
  macros.african = eth[0];
  macros.asian = eth[1];
  macros.caucasian = eth[2];
  macros.muscle = shape_rng.Uniform(0.2, 0.8);
  macros.weight = shape_rng.Uniform(0.15, 0.85);
  macros.height = shape_rng.Uniform();
  return macros;
}

// Every angle is one uniform draw; a sequence blends the draws of two
// keyframes, so that the pose moves smoothly between them.
struct PoseDraw {
  Random& own;
  Random& a;
  Random& b;
  bool keyed;
  double blend;
  double Uniform(double lo, double hi) {
    if (!keyed) return own.Uniform(lo, hi);
    const double ua = a.Uniform(lo, hi), ub = b.Uniform(lo, hi);
    return (1 - blend) * ua + blend * ub;
  }
};

// The arm and the leg of one side ("L" or "R"), in this order of draws.
void PoseLimbs(const RestSkeleton& skeleton, const char* side, PoseDraw& r,
               std::vector<Eigen::Matrix3d>* rotation) {
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(),
                        Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  const double s = std::string(side) == "L" ? 1.0 : -1.0;
  const int upper = skeleton.Bone(fmt::format("upperarm01.{}", side));
  const int lower = skeleton.Bone(fmt::format("lowerarm01.{}", side));
  const int wrist = skeleton.Bone(fmt::format("wrist.{}", side));
  const Eigen::Vector3d d_upper = skeleton.DirBetween(upper, lower);
  const Eigen::Vector3d d_lower = skeleton.DirBetween(lower, wrist);
  // Abduction (raise sideways) then flexion (swing forward).
  const Eigen::Matrix3d abduct =
      Rotation(OrientAxis(Z, d_upper, Y), r.Uniform(-12, 50));
  const Eigen::Matrix3d flex =
      Rotation(OrientAxis(X, d_upper, Z), r.Uniform(-20, 55));
  (*rotation)[upper] = flex * abduct;
  const Eigen::Vector3d hinge = d_upper.cross(d_lower);
  (*rotation)[lower] =
      Rotation(OrientAxis(hinge, d_lower, -d_upper), r.Uniform(-10, 65));
  (*rotation)[wrist] =
      Rotation(X, r.Uniform(-20, 20)) * Rotation(Z, r.Uniform(-15, 15));
  const int thigh = skeleton.Bone(fmt::format("upperleg01.{}", side));
  const int shin = skeleton.Bone(fmt::format("lowerleg01.{}", side));
  const int foot = skeleton.Bone(fmt::format("foot.{}", side));
  const Eigen::Vector3d d_thigh = skeleton.DirBetween(thigh, shin);
  const double hip_flex = r.Uniform(-18, 32);
  (*rotation)[thigh] =
      Rotation(OrientAxis(X, d_thigh, Z), hip_flex) *
      Rotation(OrientAxis(Z, d_thigh, s * X), r.Uniform(-2, 12));
  const double knee =
      std::max(0.0, hip_flex) * r.Uniform(0.3, 1.2) + r.Uniform(0, 10);
  (*rotation)[shin] =
      Rotation(OrientAxis(X, skeleton.DirBetween(shin, foot), -Z), knee);
  (*rotation)[foot] = Rotation(X, r.Uniform(-8, 8));
}

// Pose: random rotations within natural limits, per bone; all identity
// (MakeHuman's rest A-pose) without options.pose.
std::vector<Eigen::Matrix3d> DrawPose(const RestSkeleton& skeleton,
                                      uint64_t seed,
                                      const PersonOptions& options,
                                      Random& pose_rng) {
  const auto& bones = skeleton.body.bones();
  std::vector<Eigen::Matrix3d> rotation(bones.size(),
                                        Eigen::Matrix3d::Identity());
  if (!options.pose) return rotation;
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(),
                        Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  Random key_a(seed * 0x9E3779B97F4A7C15ull + 2 * options.pose_key + 1);
  Random key_b(seed * 0x9E3779B97F4A7C15ull + 2 * options.pose_key + 3);
  const bool keyed = options.pose_key >= 0;
  const double blend = options.pose_blend;
  PoseDraw r{pose_rng, key_a, key_b, keyed, blend};
  for (const char* side : {"L", "R"}) PoseLimbs(skeleton, side, r, &rotation);
  rotation[skeleton.Bone("spine03")] =
      Rotation(Y, r.Uniform(-15, 15)) * Rotation(Z, r.Uniform(-6, 6)) *
      Rotation(OrientAxis(X, Y, Z), r.Uniform(-4, 10));
  rotation[skeleton.Bone("neck02")] =
      Rotation(Y, r.Uniform(-15, 15)) *
      Rotation(OrientAxis(X, Y, Z), r.Uniform(-5, 10));
  rotation[skeleton.Bone("head")] =
      Rotation(Y, r.Uniform(-25, 25)) *
      Rotation(OrientAxis(X, skeleton.Dir(skeleton.Bone("head")), Z),
               r.Uniform(-10, 15)) *
      Rotation(Z, r.Uniform(-8, 8));
  return rotation;
}

// Columns of the per-vertex attributes: rest xyz (3), part weights
// (kNumParts), arm coord, leg coord, fold axis (3).
constexpr int kRest = 0, kParts = 3, kArmCoord = kParts + kNumParts,
              kLegCoord = kArmCoord + 1, kAxis = kLegCoord + 1,
              kNumAttributes = kAxis + 3;

// Per-vertex attributes on the base mesh (rest frame, decimetres).
Eigen::MatrixXd RestAttributes(const RestSkeleton& skeleton) {
  const BodyModel& body = skeleton.body;
  const MatrixX3dR& rest = skeleton.rest;
  const Eigen::Vector3d Y = Eigen::Vector3d::UnitY();
  const std::vector<int> bone_part = BoneParts(body);
  const int nv = body.base().NumVertices();
  const Eigen::Vector3d shoulder[2] = {skeleton.Head("upperarm01.L"),
                                       skeleton.Head("upperarm01.R")};
  const Eigen::Vector3d elbow[2] = {skeleton.Head("lowerarm01.L"),
                                    skeleton.Head("lowerarm01.R")};
  const Eigen::Vector3d wrist_j[2] = {skeleton.Head("wrist.L"),
                                      skeleton.Head("wrist.R")};
  const Eigen::Vector3d hip[2] = {skeleton.Head("upperleg01.L"),
                                  skeleton.Head("upperleg01.R")};
  const Eigen::Vector3d knee_j[2] = {skeleton.Head("lowerleg01.L"),
                                     skeleton.Head("lowerleg01.R")};
  const Eigen::Vector3d ankle[2] = {skeleton.Head("foot.L"),
                                    skeleton.Head("foot.R")};
  Eigen::MatrixXd attributes = Eigen::MatrixXd::Zero(nv, kNumAttributes);
  for (int v = 0; v < nv; ++v) {
    const Eigen::Vector3d p = rest.row(v).transpose();
    attributes.block<1, 3>(v, kRest) = p.transpose();
    Eigen::Vector3d axis = Eigen::Vector3d::Zero();
    double limb = 0;
    for (const auto& [b, w] : body.Weights(v)) {
      const int part = bone_part[b];
      attributes(v, kParts + part) += w;
      if (part == kArm || part == kLeg) {
        Eigen::Vector3d d = skeleton.Dir(b);
        if (d.y() < 0) d = -d;
        axis += w * d;
        limb += w;
      }
    }
    if (limb < 1) axis += (1 - limb) * Y;
    attributes.block<1, 3>(v, kAxis) = axis.normalized().transpose();
    const int side = p.x() >= 0 ? 0 : 1;
    attributes(v, kArmCoord) =
        ChainCoordinate(p, shoulder[side], elbow[side], wrist_j[side]);
    attributes(v, kLegCoord) =
        ChainCoordinate(p, hip[side], knee_j[side], ankle[side]);
  }
  return attributes;
}

// Subdivide the posed body (body faces only) with its attributes. Sets
// `rest_height` to the rest pose's standing height (file units), which gives
// the metric scale.
SubdivisionResult SubdivideBody(const BodyModel& body, const MatrixX3dR& posed,
                                const Eigen::MatrixXd& attributes, int levels,
                                double* rest_height) {
  TriangleMesh base;
  base.vertices = posed;
  base.faces = body.base().faces;
  std::vector<int> old_from_new;
  base = RemoveUnreferencedVertices(base, &old_from_new);
  Eigen::MatrixXd base_attributes(base.NumVertices(), kNumAttributes);
  for (int v = 0; v < base.NumVertices(); ++v)
    base_attributes.row(v) = attributes.row(old_from_new[v]);
  SubdivisionResult sub = LoopSubdivide(base, base_attributes, levels);
  *rest_height = base_attributes.col(kRest + 1).maxCoeff() -
                 base_attributes.col(kRest + 1).minCoeff();
  return sub;
}

// What the person wears, and where (metres in the scaled rest frame; sleeve
// and leg_len are chain coordinates in [0, 2]).
struct Outfit {
  Garment top, bottom, shoes, hair;
  double sleeve = 0, hem_y = 0, neck_y = 0, leg_len = 0, waist_y = 0;
  bool tucked = false;  // the top goes inside the bottom
  bool has_hair = false;
  double brow_y = 0, nape_y = 0;  // the hairline in front and at the nape
  double z_head = 0;              // the head joint's depth
};

// A garment of `kind`: thickness in [t0, t1], fold amplitude in [a0, a1].
Garment DrawGarment(Random& c, const std::string& kind, double t0, double t1,
                    double a0, double a1) {
  Garment g;
  g.present = true;
  g.kind = kind;
  g.thickness_m = c.Uniform(t0, t1);
  g.fold_amplitude_m = c.Uniform(a0, a1);
  g.fold_wavelength_m = c.Uniform(0.03, 0.08);
  g.wrinkle_amplitude_m = c.Uniform(0.0005, 0.002);
  g.wrinkle_wavelength_m = c.Uniform(0.006, 0.015);
  g.seed = static_cast<uint32_t>(c.Next());
  return g;
}

// Top, bottom and shoes, and where they end (joint heights in metres).
void DrawClothes(double y_hip, double y_neck, double y_spine, Random& c,
                 Outfit* o) {
  const double t = c.Uniform();
  if (t < 0.15) {
    o->top = DrawGarment(c, "tank top", 0.002, 0.005, 0.001, 0.004);
    o->sleeve = 0.0;
  } else if (t < 0.5) {
    o->top = DrawGarment(c, "t-shirt", 0.003, 0.010, 0.002, 0.008);
    o->sleeve = c.Uniform(0.3, 0.55);
  } else if (t < 0.8) {
    o->top = DrawGarment(c, "long-sleeve shirt", 0.004, 0.012, 0.003, 0.010);
    o->sleeve = c.Uniform(1.7, 1.95);
  } else {
    o->top = DrawGarment(c, "jacket", 0.012, 0.028, 0.006, 0.015);
    o->sleeve = c.Uniform(1.75, 1.95);
  }
  o->neck_y = y_neck - c.Uniform(0.0, 0.07);
  const double b = c.Uniform();
  if (b < 0.25) {
    o->bottom = DrawGarment(c, "shorts", 0.003, 0.012, 0.002, 0.008);
    o->leg_len = c.Uniform(0.35, 0.8);
  } else if (b < 0.45) {
    o->bottom = DrawGarment(c, "wide trousers", 0.012, 0.03, 0.006, 0.015);
    o->leg_len = c.Uniform(1.85, 1.97);
  } else {
    o->bottom = DrawGarment(c, "trousers", 0.003, 0.010, 0.002, 0.010);
    o->leg_len = c.Uniform(1.8, 1.97);
  }
  o->waist_y = c.Uniform(y_hip + 0.04, y_spine + 0.03);
  o->hem_y = c.Uniform(y_hip - 0.06, o->waist_y - 0.01);  // overlaps the waist
  o->shoes = DrawGarment(c, "shoes", 0.004, 0.010, 0.0005, 0.0015);
  o->tucked = o->top.kind != "jacket" && c.Bernoulli(0.3);
}

// Garments (clothes only with `clothes`) and hair; `scale` takes the rest
// pose's file units to metres.
Outfit DrawOutfit(const RestSkeleton& skeleton, double scale, bool clothes,
                  Random& cloth_rng) {
  auto& c = cloth_rng;
  Outfit o;
  const double y_hip =
      scale * 0.5 *
      (skeleton.Head("upperleg01.L").y() + skeleton.Head("upperleg01.R").y());
  const double y_neck = scale * skeleton.Head("neck01").y();
  const double y_spine = scale * skeleton.Head("spine03").y();
  const double y_eye = scale * skeleton.Head("eye.L").y();
  o.z_head = scale * skeleton.Head("head").z();
  if (clothes) DrawClothes(y_hip, y_neck, y_spine, c, &o);
  o.has_hair = c.Bernoulli(0.9);
  if (o.has_hair) o.hair = DrawGarment(c, "hair", 0.005, 0.03, 0.002, 0.006);
  o.brow_y = y_eye + scale * c.Uniform(0.25, 0.5);
  o.nape_y = y_eye - scale * c.Uniform(0.3, 1.0);
  return o;
}

// How far the garments at a vertex lie outside the skin (metres, along the
// normal), and the region the outermost covering one gives it.
struct VertexDress {
  double offset_m = 0;
  Region region = Region::kSkin;
};

// The garments of `o` at subdivided vertex v (rest point p, metres).
VertexDress DressVertex(const Outfit& o, const Eigen::MatrixXd& attr, int64_t v,
                        const Eigen::Vector3d& p) {
  const double ramp = 0.008;  // hem softness, metres
  auto part = [&](Part k) { return attr(v, kParts + k); };
  const double arm = attr(v, kArmCoord), leg = attr(v, kLegCoord);
  const Eigen::Vector3d axis =
      attr.block<1, 3>(v, kAxis).transpose().normalized();
  const double arm_w = part(kArm), hand_w = part(kHand), leg_w = part(kLeg),
               foot_w = part(kFoot), head_w = part(kHead) + part(kNeck);
  const double bunch_arm = 1 + 1.5 * std::exp(-std::pow(arm - 1, 2) / 0.02);
  const double bunch_leg = 1 + 1.2 * std::exp(-std::pow(leg - 1, 2) / 0.02);
  double best = 0;
  Region region = Region::kSkin;
  // Garments are offered inner layer first; a covering layer lies at least
  // 1.5 mm outside the ones below it and gives the region.
  auto offer = [&](double cover, const Garment& g, Region r, bool rings,
                   double bunching, double thickness_gain) {
    if (!g.present || cover <= 0) return;
    double d = cover * (thickness_gain * g.thickness_m +
                        Folds(g, p, axis, rings, bunching));
    if (cover > 0.5) {
      d = std::max(d, best + 0.0015);
      region = r;
    }
    best = std::max(best, d);
  };
  // Top: above the hem, below the neckline, arms up to the sleeve length.
  const double on_arm = Smoothstep(0.3, 0.6, arm_w + hand_w);
  const double top_cover =
      Smoothstep(o.hem_y - ramp, o.hem_y + ramp, p.y()) *
      (1 - Smoothstep(o.neck_y - ramp, o.neck_y + ramp, p.y()) * (1 - on_arm)) *
      (1 - Smoothstep(0.4, 0.6, head_w)) *
      (1 - Smoothstep(0.3, 0.6, leg_w + foot_w)) *
      (1 - on_arm * Smoothstep(o.sleeve - 0.04, o.sleeve + 0.04, arm)) *
      (1 - Smoothstep(0.3, 0.6, hand_w));
  // Bottom: below the waist, legs up to the leg length, never the arms.
  const double on_leg = Smoothstep(0.3, 0.6, leg_w + foot_w);
  const double bottom_cover =
      (1 - Smoothstep(o.waist_y - ramp, o.waist_y + ramp, p.y())) *
      (1 - on_arm) * (1 - Smoothstep(0.3, 0.6, hand_w)) *
      (1 - on_leg * Smoothstep(o.leg_len - 0.04, o.leg_len + 0.04, leg)) *
      (1 - Smoothstep(0.3, 0.6, foot_w));
  if (o.tucked) {
    offer(top_cover, o.top, Region::kTop, on_arm > 0.5, bunch_arm, 1.0);
    offer(bottom_cover, o.bottom, Region::kBottom, on_leg > 0.5, bunch_leg,
          1.0);
  } else {
    offer(bottom_cover, o.bottom, Region::kBottom, on_leg > 0.5, bunch_leg,
          1.0);
    offer(top_cover, o.top, Region::kTop, on_arm > 0.5, bunch_arm, 1.0);
  }
  offer(Smoothstep(0.35, 0.65, foot_w), o.shoes, Region::kShoes, false, 1.0,
        1.0);
  // Hair: the scalp above the brow in front, down to the nape behind.
  const double front = Smoothstep(o.z_head - 0.02, o.z_head + 0.04, p.z());
  const double hairline = o.nape_y + front * (o.brow_y - o.nape_y);
  const double hair_cover = Smoothstep(0.5, 0.8, part(kHead)) *
                            Smoothstep(hairline - ramp, hairline + ramp, p.y());
  offer(hair_cover, o.hair, Region::kHair, false, 1.0,
        0.4 + 0.8 * Smoothstep(o.brow_y - 0.02, o.brow_y + 0.08, p.y()));
  return {best, region};
}

// Coverage and displacement per subdivided vertex: moves each vertex out
// along its normal by its garments; returns the vertices' regions.
std::vector<uint8_t> DressMesh(const Outfit& outfit,
                               const Eigen::MatrixXd& attr,
                               const MatrixX3dR& texture_points,
                               TriangleMesh* mesh) {
  const int n = mesh->NumVertices();
  mesh->ComputeVertexNormals();
  const MatrixX3dR normals = mesh->vertex_normals;
  std::vector<uint8_t> vertex_region(n, static_cast<uint8_t>(Region::kSkin));
  ParallelFor(n, [&](int64_t v) {
    const Eigen::Vector3d p = texture_points.row(v).transpose();
    const VertexDress dress = DressVertex(outfit, attr, v, p);
    vertex_region[v] = static_cast<uint8_t>(dress.region);
    mesh->vertices.row(v) += dress.offset_m * normals.row(v);
  });
  return vertex_region;
}

std::vector<uint8_t> FaceRegions(const TriangleMesh& mesh,
                                 const std::vector<uint8_t>& vertex_region) {
  std::vector<uint8_t> face_region(mesh.NumFaces());
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    uint8_t r[3] = {vertex_region[mesh.faces(f, 0)],
                    vertex_region[mesh.faces(f, 1)],
                    vertex_region[mesh.faces(f, 2)]};
    // Majority, ties to the first vertex.
    face_region[f] = (r[1] == r[2]) ? r[1] : r[0];
  }
  return face_region;
}

// Moves the feet onto y = 0 and the bounding box's centre onto x = z = 0;
// returns the offset subtracted.
Eigen::RowVector3d PlaceOnFloor(TriangleMesh* mesh) {
  const Eigen::Vector3d lo = mesh->MinCorner(), hi = mesh->MaxCorner();
  const Eigen::RowVector3d placement(0.5 * (lo.x() + hi.x()), lo.y(),
                                     0.5 * (lo.z() + hi.z()));
  mesh->vertices.rowwise() -= placement;
  return placement;
}

// Materials: the look stream's draws, in region order.
void DrawMaterials(Random& look_rng,
                   std::array<Material, kNumRegions>* materials) {
  auto& l = look_rng;
  (*materials)[static_cast<int>(Region::kSkin)] = RandomSkin(l);
  (*materials)[static_cast<int>(Region::kTop)] = RandomFabric(l, true);
  (*materials)[static_cast<int>(Region::kBottom)] = RandomFabric(l, true);
  (*materials)[static_cast<int>(Region::kShoes)] = RandomShoes(l);
  (*materials)[static_cast<int>(Region::kHair)] = RandomHair(l);
}

// "male, 1.78 m, t-shirt (stripes), trousers (plain), hair".
std::string Describe(const Person& person, double male, const Outfit& outfit,
                     bool clothes) {
  auto pattern = [&](Region r) {
    return PatternName(person.materials[static_cast<int>(r)].pattern);
  };
  return fmt::format(
      "{}, {:.2f} m, {}", male > 0.5 ? "male" : "female", person.height_m,
      clothes ? fmt::format("{} ({}), {} ({}), {}", outfit.top.kind,
                            pattern(Region::kTop), outfit.bottom.kind,
                            pattern(Region::kBottom),
                            outfit.has_hair ? "hair" : "bald")
              : std::string("unclothed"));
}

}  // namespace

Eigen::Vector3d Person::Albedo(int face, double u, double v) const {
  const Eigen::Vector3d p =
      (1 - u - v) * texture_points.row(mesh.faces(face, 0)).transpose() +
      u * texture_points.row(mesh.faces(face, 1)).transpose() +
      v * texture_points.row(mesh.faces(face, 2)).transpose();
  // The region whose vertices carry most barycentric weight: hems cut
  // straight through triangles instead of following their edges.
  const double w[3] = {1 - u - v, u, v};
  double by_region[kNumRegions] = {};
  for (int k = 0; k < 3; ++k)
    by_region[vertex_region[mesh.faces(face, k)]] += w[k];
  const int region = static_cast<int>(
      std::max_element(by_region, by_region + kNumRegions) - by_region);
  return materials[region].Albedo(p);
}

TriangleMesh Person::ColoredMesh() const {
  TriangleMesh out = mesh;
  out.vertex_colors.resize(mesh.NumVertices(), 3);
  for (int v = 0; v < mesh.NumVertices(); ++v)
    out.vertex_colors.row(v) =
        materials[vertex_region[v]].Albedo(texture_points.row(v).transpose());
  return out;
}

Person GeneratePerson(const BodyModel& body, uint64_t seed,
                      const PersonOptions& options) {
  options.Check();
  Random rng(seed);
  Random shape_rng = rng.Fork(), pose_rng = rng.Fork(), cloth_rng = rng.Fork(),
         look_rng = rng.Fork();

  const BodyMacros macros = DrawShape(shape_rng);
  const MatrixX3dR rest = body.Shape(MacroTargetWeights(macros));
  const RestSkeleton skeleton{body, rest};

  const std::vector<Eigen::Matrix3d> rotation =
      DrawPose(skeleton, seed, options, pose_rng);
  const MatrixX3dR posed = body.Pose(rest, rotation);
  BodyParams truth;
  truth.macros = macros;
  truth.bone_rotation = rotation;

  const Eigen::MatrixXd attributes = RestAttributes(skeleton);
  double rest_height = 0;
  SubdivisionResult sub = SubdivideBody(body, posed, attributes,
                                        options.subdivisions, &rest_height);
  TriangleMesh& mesh = sub.mesh;
  const Eigen::MatrixXd& attr = sub.attributes;
  const int n = mesh.NumVertices();

  // Metric scale from the rest pose's standing height.
  Person person;
  person.height_m =
      shape_rng.Uniform(options.min_height_m, options.max_height_m);
  const double scale = person.height_m / rest_height;  // file units -> m
  mesh.vertices *= scale;
  person.texture_points.resize(n, 3);
  for (int v = 0; v < n; ++v)
    person.texture_points.row(v) = scale * attr.block<1, 3>(v, kRest);

  const Outfit outfit = DrawOutfit(skeleton, scale, options.clothes, cloth_rng);
  person.vertex_region = DressMesh(outfit, attr, person.texture_points, &mesh);

  // --- Each face takes the majority region of its vertices; place the person.
  person.face_region = FaceRegions(mesh, person.vertex_region);
  const Eigen::RowVector3d placement = PlaceOnFloor(&mesh);
  truth.scale = scale;
  truth.t = -placement.transpose();
  person.body = truth;
  mesh.ComputeVertexNormals();
  person.mesh = std::move(mesh);

  DrawMaterials(look_rng, &person.materials);
  person.description = Describe(person, macros.male, outfit, options.clothes);
  return person;
}

}  // namespace diffustereo
