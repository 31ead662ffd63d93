// Generated clothed people: a MakeHuman body shaped by random morph weights,
// posed by linear blend skinning, subdivided, dressed by displacing garment
// regions along the normal with folds, and given procedural materials.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "diffustereo/body/body_model.h"
#include "diffustereo/body/body_pose.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/synth/appearance.h"

namespace diffustereo {

enum class Region : uint8_t { kSkin = 0, kTop, kBottom, kShoes, kHair };
constexpr int kNumRegions = 5;

struct PersonOptions {
  int subdivisions = 2;  // Loop levels: 2 gives ~428 k triangles
  double min_height_m = 1.5;
  double max_height_m = 1.95;
  bool clothes = true;  // false: the bare posed body
  bool pose = true;     // false: MakeHuman's rest A-pose
  // Sequences: the pose blends keyframe poses `pose_key` and `pose_key` + 1
  // (each drawn from the seed and its key) by `pose_blend` in [0, 1]; the
  // body, clothes and look stay the seed's. -1: the seed's own pose.
  int pose_key = -1;
  double pose_blend = 0;
  void Check() const;
};

struct Person {
  TriangleMesh mesh;  // metres, posed, clothed; vertex_normals filled
  std::vector<uint8_t> face_region;    // #F, Region (majority of vertices)
  std::vector<uint8_t> vertex_region;  // #V, Region
  MatrixX3dR texture_points;           // #V x 3, rest-pose positions (metres)
  std::array<Material, kNumRegions> materials;
  double height_m = 0;
  std::string description;  // "male, 1.78 m, t-shirt (stripes), ..."
  // The unclothed body under the clothes, in the mesh's frame: the ground
  // truth of a body fit.
  BodyParams body;

  // Albedo (linear RGB) at barycentric (u, v) of face f.
  Eigen::Vector3d Albedo(int face, double u, double v) const;
  // The mesh with vertex colours sampled from the materials (for viewers).
  TriangleMesh ColoredMesh() const;
};

// Deterministic for (body, seed, options).
Person GeneratePerson(const BodyModel& body, uint64_t seed,
                      const PersonOptions& options = {});

}  // namespace diffustereo
