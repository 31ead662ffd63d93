#include "diffustereo/synth/mannequin.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "diffustereo/geometry/isosurface.h"
#include "diffustereo/geometry/manifold.h"
#include "diffustereo/synth/noise.h"
#include "diffustereo/util/random.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void MannequinOptions::Check() const {
  if (!(height_m >= 1.0 && height_m <= 2.3))
    Fail("mannequin: height must be within 1-2.3 m, got {}", height_m);
  if (!(voxel_m >= 0.002 && voxel_m <= 0.02))
    Fail("mannequin: voxel must be within 2-20 mm, got {}", voxel_m);
}

namespace {

enum class Part { kSkin, kTop, kBottom };

// A rounded cone from a (radius ra) to b (radius rb); `flat` < 1 squashes
// the cross-section along `flat_axis` (the torso is deeper than wide).
struct Segment {
  Eigen::Vector3d a, b;
  double ra, rb;
  Part part;
  double flat = 1.0;
  Eigen::Vector3d flat_axis = Eigen::Vector3d::UnitZ();
};

double SegmentDistance(const Segment& s, Eigen::Vector3d p, double* t_out) {
  Eigen::Vector3d a = s.a, b = s.b;
  if (s.flat < 1.0) {  // scale the frame so that the cross-section is round
    const double k = 1.0 / s.flat - 1.0;
    auto squash = [&](const Eigen::Vector3d& x) {
      return Eigen::Vector3d(x + k * s.flat_axis.dot(x) * s.flat_axis);
    };
    a = squash(a), b = squash(b), p = squash(p);
  }
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  *t_out = t;
  const double d = (p - (a + t * ab)).norm() - (s.ra + t * (s.rb - s.ra));
  return s.flat < 1.0 ? d * s.flat : d;  // roughly back to metres
}

double SmoothMin(double a, double b, double k) {
  const double h = std::clamp(0.5 + 0.5 * (b - a) / k, 0.0, 1.0);
  return b + (a - b) * h - k * h * (1.0 - h);
}

Eigen::Vector3d Rotated(const Eigen::Vector3d& v, const Eigen::Vector3d& axis,
                        double deg) {
  return Eigen::AngleAxisd(deg * M_PI / 180.0, axis.normalized()) * v;
}

// The mannequin's segments, posed: own proportions (in heads of 1/8 height)
// and joint angles drawn within a standing person's range.
std::vector<Segment> PosedSegments(Random& rng, const MannequinOptions& o) {
  const double h = o.height_m / 8.0;  // one "head"
  const Eigen::Vector3d up = Eigen::Vector3d::UnitY(),
                        x = Eigen::Vector3d::UnitX(),
                        z = Eigen::Vector3d::UnitZ();
  std::vector<Segment> s;
  const double hip_y = 4.0 * h, lean = rng.Uniform(-8, 8);
  const Eigen::Vector3d pelvis(0, hip_y + 0.25 * h, 0);
  auto torso = [&](double along) {
    return Eigen::Vector3d(pelvis + Rotated(up, x, lean) * along);
  };
  const Eigen::Vector3d waist = torso(0.9 * h), chest = torso(2.0 * h),
                        neck = torso(2.75 * h), head = torso(3.25 * h);
  s.push_back({pelvis, waist, 0.82 * h * 0.5 * 1.5, 0.62 * h * 0.5 * 1.5,
               Part::kBottom, 0.62});
  s.push_back({waist, chest, 0.62 * h * 0.75, 0.8 * h * 0.75, Part::kTop, 0.6});
  s.push_back({chest, neck, 0.8 * h * 0.75, 0.2 * h, Part::kTop, 0.6});
  s.push_back({neck, head, 0.2 * h, 0.22 * h, Part::kSkin});
  s.push_back(
      {head, head + 0.15 * h * up, 0.47 * h, 0.42 * h, Part::kSkin, 0.85, x});
  for (int side : {-1, 1}) {
    // Arm: abduction from the side, flexion forward, elbow bend.
    const Eigen::Vector3d shoulder = torso(2.45 * h) + side * 0.95 * h * x;
    const double abduct = rng.Uniform(15, 80), flex = rng.Uniform(-20, 60),
                 elbow = rng.Uniform(5, 100);
    Eigen::Vector3d upper = Rotated(-up, z, side * abduct);
    upper = Rotated(upper, x, -flex);
    const Eigen::Vector3d elbow_p = shoulder + 1.45 * h * upper;
    const Eigen::Vector3d bend_axis = upper.cross(z).normalized();
    const Eigen::Vector3d fore = Rotated(upper, bend_axis, -side * elbow);
    const Eigen::Vector3d wrist = elbow_p + 1.25 * h * fore;
    s.push_back({shoulder, elbow_p, 0.2 * h, 0.16 * h, Part::kTop});
    s.push_back({elbow_p, wrist, 0.16 * h, 0.12 * h, Part::kTop});
    // A mitten hand, flattened across the palm.
    s.push_back({wrist, wrist + 0.75 * h * fore, 0.12 * h, 0.09 * h,
                 Part::kSkin, 0.5, bend_axis});
    // Leg: abduction, flexion, knee bend (back), foot forward.
    const Eigen::Vector3d hip = pelvis + side * 0.5 * h * x - 0.2 * h * up;
    const double leg_out = rng.Uniform(2, 14), leg_flex = rng.Uniform(-10, 25),
                 knee = rng.Uniform(0, 35);
    Eigen::Vector3d thigh = Rotated(-up, z, side * leg_out);
    thigh = Rotated(thigh, x, -leg_flex);
    const Eigen::Vector3d knee_p = hip + 1.9 * h * thigh;
    const Eigen::Vector3d shin = Rotated(thigh, x, knee);
    const Eigen::Vector3d ankle = knee_p + 1.75 * h * shin;
    s.push_back({hip, knee_p, 0.36 * h, 0.22 * h, Part::kBottom});
    s.push_back({knee_p, ankle, 0.22 * h, 0.14 * h, Part::kBottom});
    s.push_back({ankle,
                 ankle + 0.9 * h * Rotated(z, up, side * 10) - 0.1 * h * up,
                 0.15 * h, 0.12 * h, Part::kSkin, 0.6, up});
  }
  if (o.skirt)  // a cone from the waist flaring to below the hips
    s.push_back(
        {waist, torso(-1.6 * h), 0.55 * h, 1.25 * h, Part::kBottom, 0.75});
  return s;
}

}  // namespace

TriangleMesh MakeMannequin(uint64_t seed, const MannequinOptions& options) {
  options.Check();
  Random rng(seed ^ 0x3A11E9u);
  std::vector<Segment> segments = PosedSegments(rng, options);
  // Feet on the floor, a random heading about the vertical.
  const Eigen::Matrix3d heading =
      Eigen::AngleAxisd(rng.Uniform(0, 2 * M_PI), Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  double floor = 1e9;
  for (const Segment& s : segments)
    floor = std::min({floor, s.a.y() - s.ra, s.b.y() - s.rb});
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  for (Segment& s : segments) {
    s.a = heading * (s.a - floor * Eigen::Vector3d::UnitY());
    s.b = heading * (s.b - floor * Eigen::Vector3d::UnitY());
    s.flat_axis = heading * s.flat_axis;
    const double r = std::max(s.ra, s.rb);
    lo = lo.cwiseMin(s.a.cwiseMin(s.b) - Eigen::Vector3d::Constant(r));
    hi = hi.cwiseMax(s.a.cwiseMax(s.b) + Eigen::Vector3d::Constant(r));
  }
  // The smooth union of the segments' distances on a grid, then its surface.
  ScalarGrid grid;
  grid.voxel_m = options.voxel_m;
  grid.origin = lo - Eigen::Vector3d::Constant(4 * grid.voxel_m);
  const Eigen::Vector3d size =
      hi - lo + Eigen::Vector3d::Constant(8 * grid.voxel_m);
  grid.nx = static_cast<int>(std::ceil(size.x() / grid.voxel_m)) + 1;
  grid.ny = static_cast<int>(std::ceil(size.y() / grid.voxel_m)) + 1;
  grid.nz = static_cast<int>(std::ceil(size.z() / grid.voxel_m)) + 1;
  grid.values.resize(static_cast<size_t>(grid.nx) * grid.ny * grid.nz);
  const double blend_m = 0.02;
  // A bound on each segment's distance skips those too far to matter: the
  // smooth minimum ignores a distance `blend_m` above the smallest, and the
  // surface needs exact values only within a few voxels (`band`).
  std::vector<Eigen::Vector3d> mid;
  std::vector<double> reach;
  for (const Segment& s : segments) {
    mid.push_back(0.5 * (s.a + s.b));
    reach.push_back(0.5 * (s.b - s.a).norm() + std::max(s.ra, s.rb));
  }
  const double band = blend_m + 4 * grid.voxel_m;
  auto field = [&](const Eigen::Vector3d& p, Part* part) {
    double d = band, best = band, t;
    *part = Part::kTop;
    for (size_t i = 0; i < segments.size(); ++i) {
      const Segment& s = segments[i];
      if (s.flat * ((p - mid[i]).norm() - reach[i]) >= best + blend_m) continue;
      const double ds = SegmentDistance(s, p, &t);
      d = SmoothMin(d, ds, blend_m);
      if (ds < best) best = ds, *part = s.part;
    }
    return d;
  };
  ParallelFor(grid.nz, [&](int64_t k) {
    Part part;
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i)
        grid.values[grid.Index(i, j, k)] =
            static_cast<float>(-field(grid.Node(i, j, k), &part));
  });
  TriangleMesh mesh = ExtractIsosurface(grid, 0.0f);
  TaubinSmooth(&mesh, 5);
  RepairManifold(&mesh);
  // The soles are flattened cones: put the lowest vertex on the floor.
  const Eigen::Vector3d lift = mesh.MinCorner().y() * Eigen::Vector3d::UnitY();
  mesh.vertices.rowwise() -= lift.transpose();
  // The suit's pattern: coloured cloth with stripes and blotches (texture to
  // match), plain skin at the head, hands and feet.
  const uint32_t pattern = static_cast<uint32_t>(rng.Next());
  const Eigen::Vector3d top(rng.Uniform(0.2, 0.8), rng.Uniform(0.2, 0.8),
                            rng.Uniform(0.2, 0.8));
  const Eigen::Vector3d bottom(rng.Uniform(0.1, 0.6), rng.Uniform(0.1, 0.6),
                               rng.Uniform(0.1, 0.6));
  const Eigen::Vector3d skin(0.85, 0.68, 0.55);
  mesh.vertex_colors.resize(mesh.NumVertices(), 3);
  ParallelFor(mesh.NumVertices(), [&](int64_t v) {
    const Eigen::Vector3d p = mesh.vertices.row(v).transpose() + lift;
    Part part;
    field(p, &part);
    const double n = Fbm(p * 40.0, pattern, 4);
    Eigen::Vector3d c;
    if (part == Part::kSkin) {
      c = skin * (1.0 + 0.04 * n);
    } else {
      const Eigen::Vector3d base = part == Part::kTop ? top : bottom;
      const double stripes = 0.5 + 0.5 * std::sin(p.y() * 90.0 + 3.0 * n);
      c = base * (0.55 + 0.45 * stripes) + 0.15 * n * Eigen::Vector3d::Ones();
    }
    mesh.vertex_colors.row(v) = c.cwiseMax(0.0).cwiseMin(1.0).transpose();
  });
  mesh.ComputeVertexNormals();
  return mesh;
}

}  // namespace diffustereo
