#include "diffustereo/io/capture_info.h"

#include <fmt/format.h>

namespace diffustereo {

nlohmann::json DescribeCapture(const Capture& capture, double min_pair_deg,
                               double max_pair_deg) {
  const Rig& rig = capture.rig;
  const RingLayout layout = ComputeRingLayout(rig);
  nlohmann::json info;
  info["dir"] = capture.dir.string();
  info["cameras"] = nlohmann::json::array();
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& c = rig.cameras[i];
    const Eigen::Vector3d center = c.Center();
    info["cameras"].push_back(
        {{"name", c.name},
         {"width", c.width},
         {"height", c.height},
         {"fx", c.FocalX()},
         {"fy", c.FocalY()},
         {"cx", c.K(0, 2)},
         {"cy", c.K(1, 2)},
         {"distortion", c.HasDistortion()},
         {"center_m", {center.x(), center.y(), center.z()}},
         {"azimuth_deg", layout.azimuth_deg[i]},
         {"image", !capture.FindImage(c.name).empty()},
         {"mask", !capture.FindMask(c.name).empty()},
         {"gt_depth", !capture.FindGtDepth(c.name).empty()}});
  }
  info["ring_order"] = nlohmann::json::array();
  for (int i : layout.order) info["ring_order"].push_back(rig.cameras[i].name);
  const Eigen::Vector3d& s = layout.subject_center;
  info["subject_center_m"] = {s.x(), s.y(), s.z()};
  info["up"] = {layout.up.x(), layout.up.y(), layout.up.z()};
  // Ring neighbours and stereo partners, each marked used or not.
  const StereoPartners partners =
      ChooseStereoPartners(rig, layout, min_pair_deg, max_pair_deg);
  info["pair_angles_deg"] = {min_pair_deg, max_pair_deg};
  info["pairs"] = nlohmann::json::array();
  for (const auto* list : {&partners.used, &partners.rejected})
    for (const CameraPair& p : *list)
      info["pairs"].push_back({{"m", rig.cameras[p.m].name},
                               {"n", rig.cameras[p.n].name},
                               {"angle_deg", p.angle_deg},
                               {"baseline_m", p.baseline_m},
                               {"stereo", list == &partners.used}});
  info["without_partner"] = nlohmann::json::array();
  for (int m : partners.without_partner)
    info["without_partner"].push_back(rig.cameras[m].name);
  std::error_code ec;
  info["gt_mesh"] = std::filesystem::is_regular_file(capture.GtMeshPath(), ec);
  return info;
}

std::string FormatCaptureInfo(const nlohmann::json& info) {
  std::string out =
      fmt::format("capture {}: {} cameras\n", info["dir"].get<std::string>(),
                  info["cameras"].size());
  out += fmt::format(
      "{:<12} {:>11} {:>9} {:>9} {:>8} {:>8} {:>6} {:>8} "
      "{:>6} {:>5} {:>8}\n",
      "camera", "size", "fx", "fy", "cx", "cy", "dist", "azimuth", "image",
      "mask", "gt_depth");
  auto yes = [](const nlohmann::json& j) {
    return j.get<bool>() ? "yes" : "-";
  };
  for (const auto& c : info["cameras"]) {
    out += fmt::format(
        "{:<12} {:>11} {:>9.2f} {:>9.2f} {:>8.2f} {:>8.2f} {:>6} {:>7.1f}° "
        "{:>6} {:>5} {:>8}\n",
        c["name"].get<std::string>(),
        fmt::format("{}x{}", c["width"].get<int>(), c["height"].get<int>()),
        c["fx"].get<double>(), c["fy"].get<double>(), c["cx"].get<double>(),
        c["cy"].get<double>(), yes(c["distortion"]),
        c["azimuth_deg"].get<double>(), yes(c["image"]), yes(c["mask"]),
        yes(c["gt_depth"]));
  }
  out += "ring order:";
  for (const auto& name : info["ring_order"])
    out += " " + name.get<std::string>();
  const auto& s = info["subject_center_m"];
  out +=
      fmt::format("\nsubject centre: ({:.3f}, {:.3f}, {:.3f}) m\n",
                  s[0].get<double>(), s[1].get<double>(), s[2].get<double>());
  const auto& range = info["pair_angles_deg"];
  out += fmt::format("{:<12} {:<12} {:>9} {:>12}  stereo ({:.0f}-{:.0f}°)\n",
                     "pair m", "n", "angle", "baseline", range[0].get<double>(),
                     range[1].get<double>());
  for (const auto& p : info["pairs"])
    out +=
        fmt::format("{:<12} {:<12} {:>8.2f}° {:>10.3f} m  {}\n",
                    p["m"].get<std::string>(), p["n"].get<std::string>(),
                    p["angle_deg"].get<double>(), p["baseline_m"].get<double>(),
                    p["stereo"].get<bool>() ? "yes" : "no: out of range");
  if (!info["without_partner"].empty()) {
    out += "warning: no stereo partner in range for";
    for (const auto& name : info["without_partner"])
      out += " " + name.get<std::string>();
    out += " (their coarse depth is kept)\n";
  }
  out += fmt::format("ground-truth mesh: {}\n",
                     info["gt_mesh"].get<bool>() ? "yes" : "no");
  return out;
}

}  // namespace diffustereo
