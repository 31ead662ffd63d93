// The MakeHuman body (data/makehuman, CC0): base mesh, morph targets,
// skeleton and skinning weights; shaping and linear blend skinning.
//
// Units are the files' own (decimetres, Y up, the body faces +Z, its left
// side at +X) until the caller scales.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct Bone {
  std::string name;
  int parent = -1;  // index into BodyModel::bones, -1 for the root
  std::string head_joint, tail_joint;
};

class BodyModel {
 public:
  // Reads base.obj (group "body"), targets/, rig/default.mhskel and
  // rig/default_weights.mhw. Throws Error naming the file on any problem.
  static BodyModel Load(const std::filesystem::path& makehuman_dir);

  // All base vertices (#V x 3, decimetres); faces are the body group only.
  const TriangleMesh& base() const { return base_; }
  const std::vector<Bone>& bones() const { return bones_; }  // parents first
  int BoneIndex(const std::string& name) const;              // -1 if absent
  std::vector<std::string> TargetNames() const;

  // Base vertices plus sum_k w_k * target_k. Unknown target -> Error.
  MatrixX3dR Shape(const std::map<std::string, double>& target_weights) const;

  // Mean of the joint's helper vertices in `vertices`.
  Eigen::Vector3d Joint(const MatrixX3dR& vertices,
                        const std::string& joint) const;
  Eigen::Vector3d BoneHead(const MatrixX3dR& vertices, int bone) const;
  Eigen::Vector3d BoneTail(const MatrixX3dR& vertices, int bone) const;

  // Linear blend skinning. `local_rotation[b]` rotates bone b (and its
  // subtree) about its head, in rest-pose axes, after its parent's motion.
  MatrixX3dR Pose(const MatrixX3dR& rest_vertices,
                  const std::vector<Eigen::Matrix3d>& local_rotation) const;
  // The posed-from-rest transform of every bone (#bones), for Pose.
  std::vector<Eigen::Isometry3d> BoneTransforms(
      const MatrixX3dR& rest_vertices,
      const std::vector<Eigen::Matrix3d>& local_rotation) const;
  // Skinned position of rest vertex `v` under `transforms`.
  Eigen::Vector3d SkinVertex(
      const MatrixX3dR& rest_vertices, int v,
      const std::vector<Eigen::Isometry3d>& transforms) const;
  // Names of the skeleton's joints (helper vertex groups).
  std::vector<std::string> JointNames() const;

  // Skinning weights of vertex v: (bone, weight) pairs summing to 1.
  const std::vector<std::pair<int, double>>& Weights(int v) const {
    return weights_[v];
  }

 private:
  TriangleMesh base_;
  std::vector<Bone> bones_;
  std::map<std::string, int> bone_index_;
  std::map<std::string, std::vector<int>> joints_;
  std::map<std::string, std::vector<std::pair<int, Eigen::Vector3d>>> targets_;
  std::vector<std::vector<std::pair<int, double>>> weights_;  // per vertex
};

}  // namespace diffustereo
