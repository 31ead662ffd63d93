#include "diffustereo/body/body_model.h"

#include <Eigen/Geometry>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json ReadJson(const fs::path& path) {
  try {
    return json::parse(ReadFile(path));
  } catch (const json::exception& e) {
    Fail("{}: invalid JSON ({})", path.string(), e.what());
  }
}

}  // namespace

BodyModel BodyModel::Load(const fs::path& dir) {
  BodyModel model;
  MeshReadOptions read;
  read.obj_groups = {"body"};
  read.load_texture = false;
  model.base_ = ReadMesh(dir / "base.obj", read);
  const int nv = model.base_.NumVertices();
  model.base_.uvs.resize(0, 2);
  model.base_.face_uvs.resize(0, 3);

  // Skeleton: order bones so that parents come first.
  const fs::path skel_path = dir / "rig" / "default.mhskel";
  const json skel = ReadJson(skel_path);
  try {
    for (const auto& [name, indices] : skel.at("joints").items()) {
      std::vector<int> ids = indices.get<std::vector<int>>();
      for (int id : ids)
        if (id < 0 || id >= nv)
          Fail("{}: joint '{}' refers to vertex {} of {}", skel_path.string(),
               name, id, nv);
      model.joints_[name] = std::move(ids);
    }
    const json& bones = skel.at("bones");
    std::set<std::string> placed;
    std::function<void(const std::string&)> place = [&](const std::string& n) {
      if (placed.count(n)) return;
      const json& b = bones.at(n);
      int parent = -1;
      if (!b.at("parent").is_null()) {
        const std::string p = b.at("parent").get<std::string>();
        place(p);
        parent = model.bone_index_.at(p);
      }
      Bone bone{n, parent, b.at("head").get<std::string>(),
                b.at("tail").get<std::string>()};
      if (!model.joints_.count(bone.head_joint) ||
          !model.joints_.count(bone.tail_joint))
        Fail("{}: bone '{}' uses an unknown joint", skel_path.string(), n);
      model.bone_index_[n] = static_cast<int>(model.bones_.size());
      model.bones_.push_back(bone);
      placed.insert(n);
    };
    for (const auto& item : bones.items()) place(item.key());
  } catch (const json::exception& e) {
    Fail("{}: unexpected skeleton layout ({})", skel_path.string(), e.what());
  }

  // Skinning weights, normalised per vertex; unweighted vertices follow the
  // root.
  const fs::path weights_path = dir / "rig" / "default_weights.mhw";
  const json weights = ReadJson(weights_path);
  model.weights_.assign(nv, {});
  try {
    for (const auto& [bone, list] : weights.at("weights").items()) {
      const int b = model.BoneIndex(bone);
      if (b < 0) continue;  // weights of bones not in the skeleton
      for (const json& pair : list) {
        const int v = pair.at(0).get<int>();
        const double w = pair.at(1).get<double>();
        if (v < 0 || v >= nv)
          Fail("{}: bone '{}' weights vertex {} of {}", weights_path.string(),
               bone, v, nv);
        if (w > 0) model.weights_[v].push_back({b, w});
      }
    }
  } catch (const json::exception& e) {
    Fail("{}: unexpected weights layout ({})", weights_path.string(), e.what());
  }
  for (auto& list : model.weights_) {
    double sum = 0;
    for (const auto& p : list) sum += p.second;
    if (sum <= 0) {
      list = {{0, 1.0}};
      continue;
    }
    for (auto& p : list) p.second /= sum;
  }

  // Morph targets: "INDEX DX DY DZ" lines, '#' comments.
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir / "targets", ec)) {
    if (entry.path().extension() != ".target") continue;
    std::istringstream in(ReadFile(entry.path()));
    std::vector<std::pair<int, Eigen::Vector3d>> offsets;
    std::string line;
    int line_no = 0;
    while (std::getline(in, line)) {
      ++line_no;
      if (line.empty() || line[0] == '#') continue;
      std::istringstream fields(line);
      int v;
      double x, y, z;
      if (!(fields >> v >> x >> y >> z))
        Fail("{}:{}: expected 'INDEX DX DY DZ'", entry.path().string(),
             line_no);
      if (v < 0 || v >= nv)
        Fail("{}:{}: vertex {} out of range", entry.path().string(), line_no,
             v);
      offsets.push_back({v, {x, y, z}});
    }
    model.targets_[entry.path().stem().string()] = std::move(offsets);
  }
  if (ec) Fail("{}: cannot list targets", (dir / "targets").string());
  return model;
}

int BodyModel::BoneIndex(const std::string& name) const {
  const auto it = bone_index_.find(name);
  return it == bone_index_.end() ? -1 : it->second;
}

std::vector<std::string> BodyModel::TargetNames() const {
  std::vector<std::string> names;
  for (const auto& t : targets_) names.push_back(t.first);
  return names;
}

MatrixX3dR BodyModel::Shape(
    const std::map<std::string, double>& target_weights) const {
  MatrixX3dR vertices = base_.vertices;
  for (const auto& [name, w] : target_weights) {
    const auto it = targets_.find(name);
    if (it == targets_.end()) Fail("body model: no target '{}'", name);
    if (w == 0) continue;
    for (const auto& [v, offset] : it->second)
      vertices.row(v) += w * offset.transpose();
  }
  return vertices;
}

Eigen::Vector3d BodyModel::Joint(const MatrixX3dR& vertices,
                                 const std::string& joint) const {
  const std::vector<int>& ids = joints_.at(joint);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int id : ids) sum += vertices.row(id).transpose();
  return sum / static_cast<double>(ids.size());
}

Eigen::Vector3d BodyModel::BoneHead(const MatrixX3dR& vertices,
                                    int bone) const {
  return Joint(vertices, bones_[bone].head_joint);
}

Eigen::Vector3d BodyModel::BoneTail(const MatrixX3dR& vertices,
                                    int bone) const {
  return Joint(vertices, bones_[bone].tail_joint);
}

std::vector<Eigen::Isometry3d> BodyModel::BoneTransforms(
    const MatrixX3dR& rest,
    const std::vector<Eigen::Matrix3d>& local_rotation) const {
  DS_CHECK(local_rotation.size() == bones_.size());
  DS_CHECK(rest.rows() == base_.vertices.rows());
  // Global transform of each bone: parent * (T(head) R T(-head)).
  std::vector<Eigen::Isometry3d> global(bones_.size());
  for (size_t b = 0; b < bones_.size(); ++b) {
    const Eigen::Vector3d head = BoneHead(rest, static_cast<int>(b));
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    local.linear() = local_rotation[b];
    local.translation() = head - local_rotation[b] * head;
    global[b] =
        bones_[b].parent >= 0 ? global[bones_[b].parent] * local : local;
  }
  return global;
}

Eigen::Vector3d BodyModel::SkinVertex(
    const MatrixX3dR& rest, int v,
    const std::vector<Eigen::Isometry3d>& transforms) const {
  const Eigen::Vector3d p = rest.row(v).transpose();
  Eigen::Vector3d q = Eigen::Vector3d::Zero();
  for (const auto& [b, w] : weights_[v]) q += w * (transforms[b] * p);
  return q;
}

MatrixX3dR BodyModel::Pose(
    const MatrixX3dR& rest,
    const std::vector<Eigen::Matrix3d>& local_rotation) const {
  const std::vector<Eigen::Isometry3d> global =
      BoneTransforms(rest, local_rotation);
  MatrixX3dR posed(rest.rows(), 3);
  for (int v = 0; v < rest.rows(); ++v)
    posed.row(v) = SkinVertex(rest, v, global).transpose();
  return posed;
}

std::vector<std::string> BodyModel::JointNames() const {
  std::vector<std::string> names;
  for (const auto& j : joints_) names.push_back(j.first);
  return names;
}

}  // namespace diffustereo
