#include "diffustereo/body/body_io.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <functional>
#include <sstream>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

json BodyJson(const BodyModel& model, const BodyParams& params) {
  const PosedBody posed = PoseBody(model, params);
  json j;
  j["frame"] = "rig world frame, metres";
  const BodyMacros& m = params.macros;
  j["macros"] = {{"male", m.male},     {"african", m.african},
                 {"asian", m.asian},   {"caucasian", m.caucasian},
                 {"muscle", m.muscle}, {"weight", m.weight},
                 {"height", m.height}};
  j["scale_m_per_unit"] = params.scale;
  j["R"] = json::array();
  for (int r = 0; r < 3; ++r)
    j["R"].push_back({params.R(r, 0), params.R(r, 1), params.R(r, 2)});
  j["t"] = Vec(params.t);
  j["bone_rotations_deg"] = json::object();
  for (size_t b = 0; b < params.bone_rotation.size(); ++b) {
    const Eigen::AngleAxisd aa(params.bone_rotation[b]);
    if (aa.angle() < 1e-9) continue;
    j["bone_rotations_deg"][model.bones()[b].name] =
        Vec(aa.axis() * aa.angle() * 180 / M_PI);
  }
  j["joints"] = json::object();
  for (size_t b = 0; b < model.bones().size(); ++b)
    j["joints"][model.bones()[b].name] =
        Vec(posed.bone_heads.row(b).transpose());
  return j;
}

json BodyFitJson(const BodyModel& model, const BodyFit& fit) {
  json j = BodyJson(model, fit.params);
  j["used"] = fit.used;
  if (!fit.used) j["reason"] = fit.reason;
  j["fit"] = {{"points", fit.points},
              {"iterations", fit.iterations},
              {"seconds", fit.seconds},
              {"start_yaw_deg", fit.start_yaw_deg},
              {"median_distance_mm", 1e3 * fit.median_distance_m},
              {"near_share", fit.near_share},
              {"inside_rms_mm", 1e3 * fit.inside_rms_m},
              {"outside_mask_share", fit.outside_share},
              {"self_penetration_share", fit.self_penetration_share}};
  return j;
}

std::map<std::string, Eigen::Vector3d> ReadBodyJoints(const fs::path& path) {
  std::map<std::string, Eigen::Vector3d> joints;
  try {
    const json j = json::parse(ReadFile(path));
    for (const auto& [name, v] : j.at("joints").items()) {
      const Eigen::Vector3d p(v.at(0).get<double>(), v.at(1).get<double>(),
                              v.at(2).get<double>());
      if (!p.allFinite())
        Fail("{}: joint '{}' is not finite", path.string(), name);
      joints[name] = p;
    }
  } catch (const json::exception& e) {
    Fail("{}: not a body file ({})", path.string(), e.what());
  }
  return joints;
}

BodyParams ReadBodyParams(const fs::path& path, const BodyModel& model) {
  BodyParams p;
  try {
    const json j = json::parse(ReadFile(path));
    const json& m = j.at("macros");
    p.macros.male = m.at("male").get<double>();
    p.macros.african = m.at("african").get<double>();
    p.macros.asian = m.at("asian").get<double>();
    p.macros.caucasian = m.at("caucasian").get<double>();
    p.macros.muscle = m.at("muscle").get<double>();
    p.macros.weight = m.at("weight").get<double>();
    p.macros.height = m.at("height").get<double>();
    p.scale = j.at("scale_m_per_unit").get<double>();
    for (int r = 0; r < 3; ++r) {
      p.t[r] = j.at("t").at(r).get<double>();
      for (int c = 0; c < 3; ++c)
        p.R(r, c) = j.at("R").at(r).at(c).get<double>();
    }
    p.bone_rotation.assign(model.bones().size(), Eigen::Matrix3d::Identity());
    for (const auto& [name, v] : j.at("bone_rotations_deg").items()) {
      const int b = model.BoneIndex(name);
      if (b < 0) Fail("{}: unknown bone '{}'", path.string(), name);
      const Eigen::Vector3d w(v.at(0).get<double>(), v.at(1).get<double>(),
                              v.at(2).get<double>());
      const double angle = w.norm() * M_PI / 180;
      if (angle > 0)
        p.bone_rotation[b] =
            Eigen::AngleAxisd(angle, w.normalized()).toRotationMatrix();
    }
  } catch (const json::exception& e) {
    Fail("{}: not a body file ({})", path.string(), e.what());
  }
  p.macros.Check();
  if (!(p.scale > 0) || !p.t.allFinite() || !p.R.allFinite())
    Fail("{}: scale, R or t is not valid", path.string());
  return p;
}

void WriteBodyBvh(const fs::path& path, const BodyModel& model,
                  const BodyParams& params) {
  const MatrixX3dR rest = model.Shape(MacroTargetWeights(params.macros));
  const PosedBody posed = PoseBody(model, params);
  const auto& bones = model.bones();
  std::vector<std::vector<int>> children(bones.size());
  int root = -1;
  for (size_t b = 0; b < bones.size(); ++b) {
    if (bones[b].parent >= 0)
      children[bones[b].parent].push_back(static_cast<int>(b));
    else if (root < 0)
      root = static_cast<int>(b);
  }
  DS_CHECK(root >= 0);
  std::ostringstream out;
  std::vector<int> order;  // channel order of the motion line
  out << "HIERARCHY\n";
  std::function<void(int, int)> write = [&](int b, int depth) {
    const std::string pad(depth, '\t');
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();
    if (bones[b].parent >= 0)
      offset = params.scale * (model.BoneHead(rest, b) -
                               model.BoneHead(rest, bones[b].parent));
    out << pad << (depth == 0 ? "ROOT " : "JOINT ") << bones[b].name << "\n"
        << pad << "{\n"
        << pad
        << fmt::format("\tOFFSET {:.6f} {:.6f} {:.6f}\n", offset.x(),
                       offset.y(), offset.z())
        << pad
        << (depth == 0 ? "\tCHANNELS 6 Xposition Yposition Zposition "
                         "Zrotation Xrotation Yrotation\n"
                       : "\tCHANNELS 3 Zrotation Xrotation Yrotation\n");
    order.push_back(b);
    if (children[b].empty()) {
      const Eigen::Vector3d tail =
          params.scale * (model.BoneTail(rest, b) - model.BoneHead(rest, b));
      out << pad << "\tEnd Site\n"
          << pad << "\t{\n"
          << pad
          << fmt::format("\t\tOFFSET {:.6f} {:.6f} {:.6f}\n", tail.x(),
                         tail.y(), tail.z())
          << pad << "\t}\n";
    }
    for (int c : children[b]) write(c, depth + 1);
    out << pad << "}\n";
  };
  write(root, 0);
  out << "MOTION\nFrames: 1\nFrame Time: 0.033333\n";
  auto euler = [&](const Eigen::Matrix3d& R) {
    const Eigen::Vector3d zxy = R.eulerAngles(2, 0, 1) * 180 / M_PI;
    return fmt::format("{:.6f} {:.6f} {:.6f}", zxy[0], zxy[1], zxy[2]);
  };
  std::vector<std::string> values;
  for (int b : order) {
    const Eigen::Matrix3d local = params.bone_rotation.empty()
                                      ? Eigen::Matrix3d::Identity()
                                      : params.bone_rotation[b];
    if (b == root) {
      const Eigen::Vector3d p = posed.bone_heads.row(b).transpose();
      values.push_back(
          fmt::format("{:.6f} {:.6f} {:.6f}", p.x(), p.y(), p.z()));
      values.push_back(euler(params.R * local));
    } else {
      values.push_back(euler(local));
    }
  }
  for (size_t i = 0; i < values.size(); ++i)
    out << values[i] << (i + 1 < values.size() ? " " : "\n");
  WriteFileAtomic(path, out.str());
}

BodyJointErrors CompareJoints(
    const std::map<std::string, Eigen::Vector3d>& fitted,
    const std::map<std::string, Eigen::Vector3d>& truth) {
  BodyJointErrors e;
  double sum = 0, ext = 0;
  int n_ext = 0;
  for (const std::string& name : ScoredJoints()) {
    const auto f = fitted.find(name), t = truth.find(name);
    if (f == fitted.end() || t == truth.end())
      Fail("eval-body: joint '{}' is missing from the {}", name,
           f == fitted.end() ? "fit" : "ground truth");
    const double d = 1e3 * (f->second - t->second).norm();
    e.joint_mm[name] = d;
    sum += d;
    e.max_mm = std::max(e.max_mm, d);
    if (IsExtremityJoint(name)) {
      ext += d;
      ++n_ext;
    }
  }
  e.mean_mm = sum / ScoredJoints().size();
  e.extremity_mm = n_ext > 0 ? ext / n_ext : 0;
  return e;
}

}  // namespace diffustereo
