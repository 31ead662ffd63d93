#include "diffustereo/pipeline/report.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unordered_map>

#include "diffustereo/body/body_io.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace fs = std::filesystem;

std::string HtmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

cv::Mat ColorizeDepth(const cv::Mat& depth, double near_m, double far_m) {
  DS_CHECK(depth.type() == CV_32F);
  const double span = std::max(far_m - near_m, 1e-6);
  cv::Mat gray(depth.size(), CV_8U);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const double t = (depth.at<float>(y, x) - near_m) / span;
      gray.at<uint8_t>(y, x) =
          static_cast<uint8_t>(std::clamp(t, 0.0, 1.0) * 255.0 + 0.5);
    }
  cv::Mat color;
  cv::applyColorMap(gray, color, cv::COLORMAP_TURBO);
  color.setTo(cv::Scalar(255, 255, 255), depth <= 0);
  return color;
}

cv::Mat ColorizeError(const cv::Mat& depth, const cv::Mat& gt, double max_mm,
                      double* mean_mm) {
  DS_CHECK(depth.type() == CV_32F && gt.type() == CV_32F &&
           depth.size() == gt.size());
  cv::Mat gray(depth.size(), CV_8U, cv::Scalar(0));
  cv::Mat both = (depth > 0) & (gt > 0);
  double sum = 0;
  int count = 0;
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      if (!both.at<uint8_t>(y, x)) continue;
      const double e =
          1e3 * std::abs(depth.at<float>(y, x) - gt.at<float>(y, x));
      sum += e;
      ++count;
      gray.at<uint8_t>(y, x) =
          static_cast<uint8_t>(std::clamp(e / max_mm, 0.0, 1.0) * 255 + 0.5);
    }
  if (mean_mm) *mean_mm = count ? sum / count : std::nan("");
  cv::Mat color;
  cv::applyColorMap(gray, color, cv::COLORMAP_INFERNO);
  color.setTo(cv::Scalar(190, 190, 190), (depth > 0) ^ (gt > 0));
  color.setTo(cv::Scalar(255, 255, 255), (depth <= 0) & (gt <= 0));
  return color;
}

TriangleMesh SimplifyByClustering(const TriangleMesh& mesh, double cell_m) {
  DS_CHECK(cell_m > 0);
  const Eigen::Vector3d lo = mesh.MinCorner();
  std::unordered_map<int64_t, int> cell_index;
  std::vector<int> remap(mesh.NumVertices());
  std::vector<Eigen::Vector3d> sum_p, sum_c;
  std::vector<int> count;
  const bool colors = mesh.HasColors();
  for (int v = 0; v < mesh.NumVertices(); ++v) {
    const Eigen::Vector3d p = mesh.vertices.row(v).transpose();
    const Eigen::Vector3d c = ((p - lo) / cell_m).array().floor();
    const int64_t key = (static_cast<int64_t>(c.x()) << 42) |
                        (static_cast<int64_t>(c.y()) << 21) |
                        static_cast<int64_t>(c.z());
    auto [it, inserted] =
        cell_index.emplace(key, static_cast<int>(sum_p.size()));
    if (inserted) {
      sum_p.push_back(Eigen::Vector3d::Zero());
      sum_c.push_back(Eigen::Vector3d::Zero());
      count.push_back(0);
    }
    remap[v] = it->second;
    sum_p[it->second] += p;
    if (colors) sum_c[it->second] += mesh.vertex_colors.row(v).transpose();
    ++count[it->second];
  }
  TriangleMesh out;
  out.vertices.resize(static_cast<int>(sum_p.size()), 3);
  if (colors) out.vertex_colors.resize(static_cast<int>(sum_p.size()), 3);
  for (size_t i = 0; i < sum_p.size(); ++i) {
    out.vertices.row(i) = (sum_p[i] / count[i]).transpose();
    if (colors) out.vertex_colors.row(i) = (sum_c[i] / count[i]).transpose();
  }
  std::vector<Eigen::Vector3i> faces;
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const int a = remap[mesh.faces(f, 0)], b = remap[mesh.faces(f, 1)],
              c = remap[mesh.faces(f, 2)];
    if (a != b && b != c && a != c) faces.emplace_back(a, b, c);
  }
  out.faces.resize(static_cast<int>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f)
    out.faces.row(f) = faces[f].transpose();
  return RemoveUnreferencedVertices(out);
}

std::string Base64(const void* data, size_t bytes) {
  static const char* kTable =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* p = static_cast<const uint8_t*>(data);
  std::string out;
  out.reserve((bytes + 2) / 3 * 4);
  for (size_t i = 0; i < bytes; i += 3) {
    const uint32_t a = p[i], b = i + 1 < bytes ? p[i + 1] : 0,
                   c = i + 2 < bytes ? p[i + 2] : 0;
    const uint32_t v = (a << 16) | (b << 8) | c;
    out += kTable[(v >> 18) & 63];
    out += kTable[(v >> 12) & 63];
    out += i + 1 < bytes ? kTable[(v >> 6) & 63] : '=';
    out += i + 2 < bytes ? kTable[v & 63] : '=';
  }
  return out;
}

namespace {

cv::Mat Thumb(const cv::Mat& image, int width) {
  const double s = static_cast<double>(width) / image.cols;
  cv::Mat out;
  cv::resize(image, out,
             cv::Size(width, std::max(1, static_cast<int>(image.rows * s))), 0,
             0, image.type() == CV_32F ? cv::INTER_NEAREST : cv::INTER_AREA);
  return out;
}

Camera Scaled(const Camera& camera, int width) {
  return ScaledCamera(camera, static_cast<double>(width) / camera.width);
}

// Grey clay shading, a head light from above the camera.
cv::Mat Shaded(const RayCaster& caster, const Camera& camera) {
  RenderOptions options;
  options.ids = false;
  options.smooth_normals = true;
  const RenderedView view = caster.Render(camera, options);
  const Eigen::Vector3d light =
      (-camera.ViewDirection() + 0.5 * camera.UpDirection()).normalized();
  cv::Mat out(view.depth_m.size(), CV_8UC3, cv::Scalar(255, 255, 255));
  for (int y = 0; y < out.rows; ++y)
    for (int x = 0; x < out.cols; ++x) {
      if (view.depth_m.at<float>(y, x) <= 0) continue;
      const cv::Vec3f n = view.normal_in_world.at<cv::Vec3f>(y, x);
      const double l =
          std::max(0.0, n[0] * light.x() + n[1] * light.y() + n[2] * light.z());
      const uint8_t g = static_cast<uint8_t>(std::min(255.0, 40 + 200 * l));
      out.at<cv::Vec3b>(y, x) = cv::Vec3b(g, g, static_cast<uint8_t>(g * 0.97));
    }
  return out;
}

std::pair<double, double> DepthRange(const cv::Mat& depth) {
  std::vector<float> v;
  for (int y = 0; y < depth.rows; y += 2)
    for (int x = 0; x < depth.cols; x += 2)
      if (depth.at<float>(y, x) > 0) v.push_back(depth.at<float>(y, x));
  if (v.empty()) return {0, 1};
  std::sort(v.begin(), v.end());
  return {v[v.size() * 2 / 100], v[v.size() * 98 / 100]};
}

std::string MetricsRow(const std::string& name, const MeshMetrics& m) {
  return fmt::format(
      "<tr><td>{}</td><td>{:.2f}</td><td>{:.2f}</td><td>{:.2f}</td>"
      "<td>{:.1f}</td><td>{:.1f}</td><td>{:.1f}</td></tr>\n",
      name, m.chamfer_mm, m.p2s_mm, m.s2p_mm, m.within_1mm, m.within_2mm,
      m.within_5mm);
}

}  // namespace

TriangleMesh SimplifyTo(const TriangleMesh& mesh, int max_faces) {
  TriangleMesh m = mesh;
  if (m.NumFaces() > max_faces) {
    double cell = std::sqrt(2.0 * mesh.SurfaceArea() / max_faces);
    for (int i = 0; i < 8 && m.NumFaces() > max_faces; ++i, cell *= 1.25)
      m = SimplifyByClustering(mesh, cell);
  }
  return m;
}

std::string MeshArraysJson(const TriangleMesh& m,
                           const Eigen::Vector3d& center) {
  std::vector<float> positions(3 * m.NumVertices());
  for (int v = 0; v < m.NumVertices(); ++v)
    for (int k = 0; k < 3; ++k)
      positions[3 * v + k] = static_cast<float>(m.vertices(v, k) - center[k]);
  std::vector<uint32_t> indices(3 * m.NumFaces());
  for (int f = 0; f < m.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) indices[3 * f + k] = m.faces(f, k);
  std::string colors = "null";
  if (m.HasColors()) {
    std::vector<uint8_t> c(3 * m.NumVertices());
    for (int v = 0; v < m.NumVertices(); ++v)
      for (int k = 0; k < 3; ++k)
        c[3 * v + k] = static_cast<uint8_t>(
            std::clamp(m.vertex_colors(v, k), 0.0, 1.0) * 255 + 0.5);
    colors = "\"" + Base64(c.data(), c.size()) + "\"";
  }
  return fmt::format(
      "\"vertices\": {}, \"faces\": {}, \"positions\": \"{}\", "
      "\"indices\": \"{}\", \"colors\": {}",
      m.NumVertices(), m.NumFaces(),
      Base64(positions.data(), positions.size() * 4),
      Base64(indices.data(), indices.size() * 4), colors);
}

std::string TexturedArraysJson(const TriangleMesh& m,
                               const Eigen::Vector3d& center, int max_texels) {
  DS_CHECK(m.HasUvs() && !m.texture.empty());
  std::unordered_map<int64_t, uint32_t> index_of;
  std::vector<float> positions, uvs;
  std::vector<uint32_t> indices(3 * m.NumFaces());
  for (int f = 0; f < m.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int v = m.faces(f, k), t = m.face_uvs(f, k);
      const auto [it, added] = index_of.emplace(
          int64_t(v) << 32 | t, static_cast<uint32_t>(index_of.size()));
      if (added) {
        for (int c = 0; c < 3; ++c)
          positions.push_back(static_cast<float>(m.vertices(v, c) - center[c]));
        uvs.push_back(static_cast<float>(m.uvs(t, 0)));
        uvs.push_back(static_cast<float>(m.uvs(t, 1)));
      }
      indices[3 * f + k] = it->second;
    }
  cv::Mat atlas = m.texture;
  const double scale =
      std::min(1.0, double(max_texels) / std::max(atlas.cols, atlas.rows));
  if (scale < 1)
    cv::resize(atlas, atlas, cv::Size(), scale, scale, cv::INTER_AREA);
  cv::Mat rgba;
  cv::cvtColor(atlas, rgba, cv::COLOR_BGR2RGBA);
  cv::flip(rgba, rgba, 0);  // GL's first row is v = 0
  rgba = rgba.clone();
  return fmt::format(
      "\"vertices\": {}, \"faces\": {}, \"positions\": \"{}\", "
      "\"indices\": \"{}\", \"colors\": null, \"uvs\": \"{}\", "
      "\"texture\": {{\"width\": {}, \"height\": {}, \"rgba\": \"{}\"}}",
      index_of.size(), m.NumFaces(),
      Base64(positions.data(), positions.size() * 4),
      Base64(indices.data(), indices.size() * 4),
      Base64(uvs.data(), uvs.size() * 4), rgba.cols, rgba.rows,
      Base64(rgba.data, rgba.total() * 4));
}

std::string ViewFramingJson(const Rig& rig, const Eigen::Vector3d& center,
                            double radius) {
  const RingLayout layout = ComputeRingLayout(rig);
  Eigen::Vector3d front = rig.cameras[0].Center() - center;
  front -= front.dot(layout.up) * layout.up;
  if (front.norm() < 1e-9) front = Eigen::Vector3d::UnitZ();
  front.normalize();
  return fmt::format(
      "\"up\": [{}, {}, {}], \"front\": [{}, {}, {}], \"radius\": {}",
      layout.up.x(), layout.up.y(), layout.up.z(), front.x(), front.y(),
      front.z(), radius);
}

namespace {

// The simplified mesh as a script that sets window.DS_MESH (a <script src>
// loads from file://, where fetch() is refused).
std::string MeshScript(const TriangleMesh& mesh, const Rig& rig, int max_faces,
                       const TriangleMesh* textured) {
  if (textured && textured->HasUvs() && !textured->texture.empty() &&
      textured->NumFaces() <= max_faces) {
    const Eigen::Vector3d center =
        0.5 * (textured->MinCorner() + textured->MaxCorner());
    const double radius =
        0.5 * (textured->MaxCorner() - textured->MinCorner()).norm();
    return "window.DS_MESH = {" + TexturedArraysJson(*textured, center) + ", " +
           ViewFramingJson(rig, center, radius) + "};\n";
  }
  const TriangleMesh m = SimplifyTo(mesh, max_faces);
  const Eigen::Vector3d center = 0.5 * (m.MinCorner() + m.MaxCorner());
  const double radius = 0.5 * (m.MaxCorner() - m.MinCorner()).norm();
  return "window.DS_MESH = {" + MeshArraysJson(m, center) + ", " +
         ViewFramingJson(rig, center, radius) + "};\n";
}

// A file of data/report/ (see its README.md), newline-terminated; Error
// naming the file when it is missing.
std::string ReportData(const std::string& name) {
  std::string text = ReadFile(DataDir() / "report" / name);
  if (!text.empty() && text.back() != '\n') text += '\n';
  return text;
}

// `page` (data/report/head.html) with its `slot` replaced by `text`.
std::string FillSlot(std::string page, const std::string& slot,
                     const std::string& text) {
  const size_t at = page.find(slot);
  if (at == std::string::npos)
    Fail("{}: no {} in it", (DataDir() / "report" / "head.html").string(),
         slot.substr(0, slot.find('\n')));
  return page.replace(at, slot.size(), text);
}

}  // namespace

std::string ReportScript(const std::string& name) {
  return "<script>\n" + ReportData(name) + "</script>\n";
}

std::string ReportHead(const std::string& title) {
  std::string page = ReportData("head.html");
  // A line {NAME} is the file NAME; the title goes in last, so that its text
  // is never taken for a slot.
  for (const char* file : {"errors.js", "report.css"})
    page = FillSlot(std::move(page), fmt::format("{{{}}}\n", file),
                    ReportData(file));
  return FillSlot(std::move(page), "{title}", HtmlEscape(title));
}

// dsViewer(M): a three.js view of the mesh M (DS_MESH's fields) in
// #viewer, framed on M's bounding sphere; returns {draw, setGeometry,
// drawnPixels}. Shared by the capture and the sequence reports.
std::string ViewerLibrary() { return ReportScript("viewer.js"); }

void CopyViewerAssets(const fs::path& assets) {
  for (const char* file : {"three.min.js", "OrbitControls.js", "LICENSE"}) {
    const fs::path from = DataDir() / "three" / file;
    WriteFileAtomic(
        assets / (std::string(file) == "LICENSE" ? "three-LICENSE.txt"
                                                 : std::string(file)),
        ReadFile(from));
  }
}

namespace {

// The heading: title, capture, cameras, image size, when it was written.
std::string IntroSection(const Capture& capture, const Rig& rig,
                         const std::string& title) {
  const std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M", std::localtime(&now));
  return fmt::format(
      "<h1>diffustereo report: {}</h1>\n<p class=\"note\">Capture {} — {} "
      "cameras, {}×{} px. Written {}.</p>\n",
      HtmlEscape(title), HtmlEscape(capture.dir.string()), rig.cameras.size(),
      rig.cameras[0].width, rig.cameras[0].height, date);
}

// The meshes' accuracy against gt/mesh.ply, or why there is none.
std::string MetricsSection(const ReportInputs& in) {
  std::ostringstream html;
  html << "<h2>Accuracy against the ground truth</h2>\n";
  if (in.mesh_metrics && in.coarse_metrics) {
    html << "<table><tr><th>mesh</th><th>Chamfer (mm)</th><th>P2S (mm)</th>"
            "<th>S2P (mm)</th><th>&lt; 1 mm (%)</th><th>&lt; 2 mm (%)</th>"
            "<th>&lt; 5 mm (%)</th></tr>\n"
         << (in.hull_metrics ? MetricsRow("visual hull", *in.hull_metrics)
                             : std::string())
         << MetricsRow(
                in.hull_metrics ? "coarse (matching in the hull)" : "coarse",
                *in.coarse_metrics)
         << MetricsRow("final (refined + fused)", *in.mesh_metrics)
         << "</table>\n<p class=\"note\">Points sampled uniformly on both "
            "surfaces; P2S = predicted → ground truth, S2P = ground truth → "
            "predicted; within = share of predicted samples.</p>\n";
  } else {
    html << "<p class=\"note\">This capture has no gt/mesh.ply: no mesh "
            "metrics.</p>\n";
  }
  return html.str();
}

// Seconds per stage (timings.json), peak memory; "" without timings.
std::string TimingsSection(const nlohmann::json& timings) {
  if (!timings.is_object()) return "";
  std::ostringstream html;
  html << "<h2>Timings</h2>\n<table><tr><th>stage</th><th>seconds</th>"
          "<th></th></tr>\n";
  for (const auto& s : timings.value("stages", nlohmann::json::array()))
    html << fmt::format(
        "<tr><td>{}</td><td>{:.1f}</td><td>{}</td></tr>\n",
        HtmlEscape(s.value("name", "")), s.value("seconds", 0.0),
        s.value("skipped", false)
            ? "skipped this time (already done): the time when it ran"
            : "");
  html << fmt::format(
      "<tr><td>total</td><td>{:.1f}</td><td></td></tr></table>\n"
      "<p class=\"note\">Peak memory {:.0f} MiB; {} reverse diffusion "
      "steps.</p>\n",
      timings.value("total_s", 0.0), timings.value("peak_memory_mib", 0.0),
      timings.value("steps", 0));
  return html.str();
}

// Stereo pairs (stereo.json): which views were refined against which, and
// which not; "" without pairs.
std::string StereoSection(const nlohmann::json& stereo) {
  if (!stereo.is_object() || !stereo.contains("pairs")) return "";
  std::ostringstream html;
  const auto& range = stereo.value("pair_angles_deg", nlohmann::json());
  html << "<h2>Stereo pairs</h2>\n";
  if (range.is_array() && range.size() == 2)
    html << fmt::format(
        "<p class=\"note\">The model knows partners {:.0f}–{:.0f}° "
        "apart.</p>\n",
        range[0].get<double>(), range[1].get<double>());
  html << "<table><tr><th>view</th><th>partner</th><th>angle</th>"
          "<th></th></tr>\n";
  auto rows = [&](const char* key, const char* what) {
    for (const auto& p : stereo.value(key, nlohmann::json::array()))
      html << fmt::format(
          "<tr><td>{}</td><td>{}</td><td>{:.1f}°</td><td>{}</td></tr>\n",
          HtmlEscape(p.value("m", "")), HtmlEscape(p.value("n", "")),
          p.value("angle_deg", 0.0), what);
  };
  rows("pairs", "used");
  rows("rejected_pairs", "not used: outside the range");
  html << "</table>\n";
  const auto without = stereo.value("without_partner", nlohmann::json::array());
  if (!without.empty()) {
    std::string names;
    for (const auto& v : without)
      names += (names.empty() ? "" : ", ") + v.get<std::string>();
    html << fmt::format(
        "<p class=\"warn\">No partner in range for {}: their coarse depth "
        "was kept.</p>\n",
        HtmlEscape(names));
  }
  return html.str();
}

// The body fit of the coarse stage (WORK/body.json, body.ply): whether it
// was used and why not, its quality, its joint error against gt/body.json,
// and its outline over one input image.
std::string BodyFitSection(const ReportInputs& in, const Rig& rig,
                           const fs::path& assets) {
  const fs::path json_path = in.work / "body.json";
  if (!fs::exists(json_path)) return "";
  const nlohmann::json j =
      nlohmann::json::parse(ReadFile(json_path), nullptr, false);
  if (j.is_discarded()) return "";
  std::ostringstream html;
  html << "<h2>Body fit</h2>\n";
  const nlohmann::json fit = j.value("fit", nlohmann::json::object());
  if (j.value("used", false))
    html << "<p>The fitted body completed the coarse mesh where no view "
            "matched.</p>\n";
  else
    html << fmt::format("<p class=\"warn\">Not used: {}.</p>\n",
                        HtmlEscape(j.value("reason", "")));
  html << fmt::format(
      "<table><tr><th>median distance of the points (mm)</th><th>points near "
      "it (%)</th><th>its pixels outside the masks (%)</th><th>seconds</th>"
      "</tr><tr><td>{:.1f}</td><td>{:.1f}</td><td>{:.2f}</td><td>{:.1f}</td>"
      "</tr></table>\n",
      fit.value("median_distance_mm", 0.0), 100 * fit.value("near_share", 0.0),
      100 * fit.value("outside_mask_share", 0.0), fit.value("seconds", 0.0));
  const fs::path gt_body = in.capture->dir / "gt" / "body.json";
  if (!in.capture->dir.empty() && fs::exists(gt_body)) {
    try {
      const BodyJointErrors e =
          CompareJoints(ReadBodyJoints(json_path), ReadBodyJoints(gt_body));
      html << fmt::format(
          "<p class=\"note\">Joint position error against gt/body.json: "
          "mean {:.1f} mm, wrists and ankles {:.1f} mm, worst {:.1f} "
          "mm.</p>\n",
          e.mean_mm, e.extremity_mm, e.max_mm);
    } catch (const Error& e) {
      LogWarning("report: {}", e.what());
    }
  }
  const fs::path body_path = in.work / "body.ply";
  if (!fs::exists(body_path)) return html.str();
  TriangleMesh body = ReadMesh(body_path);
  body.ComputeVertexNormals();
  const RayCaster caster(body);
  html << "<div class=\"grid\">\n";
  const int n = static_cast<int>(rig.cameras.size());
  for (int i : {0, n / 2}) {
    const Camera cam = Scaled(rig.cameras[i], in.render_width);
    cv::Mat image;
    cv::resize(in.capture->LoadImage(i), image, cv::Size(cam.width, cam.height),
               0, 0, cv::INTER_AREA);
    RenderOptions render;
    render.normals = false;
    render.ids = false;
    const cv::Mat mask = caster.Render(cam, render).mask;
    cv::Mat tint(image.size(), CV_8UC3, cv::Scalar(40, 40, 230));
    cv::Mat blended;
    cv::addWeighted(image, 0.65, tint, 0.35, 0, blended);
    blended.copyTo(image, mask);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_LIST,
                     cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(image, contours, -1, cv::Scalar(0, 230, 255), 1,
                     cv::LINE_AA);
    const std::string overlay = fmt::format("body_{}.jpg", rig.cameras[i].name);
    WriteImageAtomic(assets / overlay, image);
    const std::string shaded =
        fmt::format("body_shaded_{}.jpg", rig.cameras[i].name);
    WriteImageAtomic(assets / shaded, Shaded(caster, cam));
    html << fmt::format(
        "<figure><img src=\"report/{}\" width=\"{}\" alt=\"body over "
        "{}\"><figcaption>fitted body over {}</figcaption></figure>\n"
        "<figure><img src=\"report/{}\" width=\"{}\" alt=\"body\">"
        "<figcaption>fitted body (body.ply, body.bvh)</figcaption></figure>\n",
        overlay, cam.width, rig.cameras[i].name, rig.cameras[i].name, shaded,
        cam.width);
  }
  html << "</div>\n";
  return html.str();
}

// Shaded renders of the final and the coarse mesh from up to four ring
// cameras, written to `assets`.
std::string RendersSection(const ReportInputs& in, const Rig& rig,
                           const fs::path& assets) {
  std::ostringstream html;
  html << "<h2>Final mesh and coarse mesh</h2>\n";
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<int> picks;
  for (int k = 0; k < 4; ++k) {
    const int i = k * n / 4;
    if (picks.empty() || picks.back() != i) picks.push_back(i);
  }
  for (const auto& [label, mesh, stem] :
       {std::tuple{"final mesh", in.mesh, "render_mesh"},
        std::tuple{"coarse mesh", in.coarse, "render_coarse"}}) {
    if (mesh->NumFaces() == 0) continue;
    TriangleMesh shaded = *mesh;
    shaded.ComputeVertexNormals();
    const RayCaster caster(shaded);
    html << "<div class=\"grid\">\n";
    for (int i : picks) {
      const std::string file =
          fmt::format("{}_{}.jpg", stem, rig.cameras[i].name);
      WriteImageAtomic(assets / file,
                       Shaded(caster, Scaled(rig.cameras[i], in.render_width)));
      html << fmt::format(
          "<figure><img src=\"report/{}\" width=\"{}\" alt=\"{}\">"
          "<figcaption>{} from {}</figcaption></figure>\n",
          file, in.render_width, label, label, rig.cameras[i].name);
    }
    html << "</div>\n";
  }
  return html.str();
}

struct ViewTiles {
  std::string html;  // a grid of figures
  double coarse_err = std::nan(""), refined_err = std::nan("");  // mm
};

// View i's tiles (`cam`: its undistorted camera), written to `assets`:
// input, coarse and refined depth, and their errors against the ground truth
// where there is one.
ViewTiles WriteViewTiles(const ReportInputs& in, int i, const Camera& cam,
                         const fs::path& assets) {
  const Capture& capture = *in.capture;
  const int tw = std::min(in.thumb_width, cam.width);
  const std::string& name = cam.name;
  ViewTiles out;
  std::ostringstream tiles;
  tiles << "<div class=\"grid\">\n";
  auto tile = [&](const cv::Mat& image, const std::string& file,
                  const std::string& caption) {
    WriteImageAtomic(assets / file, Thumb(image, tw));
    tiles << fmt::format(
        "<figure><img src=\"report/{}\" width=\"{}\" alt=\"{}\">"
        "<figcaption>{}</figcaption></figure>\n",
        file, tw, HtmlEscape(caption), HtmlEscape(caption));
  };
  tile(capture.LoadImage(i), "view_" + name + ".jpg", name + ": input");
  const fs::path coarse_path = in.work / "depth" / (name + ".tiff");
  const fs::path refined_path = in.out / "depth" / (name + ".tiff");
  const cv::Mat coarse =
      fs::exists(coarse_path) ? ReadFloatMap(coarse_path) : cv::Mat();
  const cv::Mat refined =
      fs::exists(refined_path) ? ReadFloatMap(refined_path) : cv::Mat();
  const auto [lo, hi] = DepthRange(!refined.empty() ? refined : coarse);
  const std::string range = fmt::format(" ({:.2f}–{:.2f} m)", lo, hi);
  if (!coarse.empty())
    tile(ColorizeDepth(coarse, lo, hi), "depth_coarse_" + name + ".png",
         "coarse depth" + range);
  if (!refined.empty())
    tile(ColorizeDepth(refined, lo, hi), "depth_refined_" + name + ".png",
         "refined depth" + range);
  if (!capture.FindGtDepth(name).empty()) {
    const cv::Mat gt = capture.LoadGtDepth(i);
    if (!coarse.empty() && coarse.size() == gt.size())
      tile(ColorizeError(coarse, gt, 10.0, &out.coarse_err),
           "error_coarse_" + name + ".png", "coarse error");
    if (!refined.empty() && refined.size() == gt.size())
      tile(ColorizeError(refined, gt, 10.0, &out.refined_err),
           "error_refined_" + name + ".png", "refined error");
  }
  tiles << "</div>\n";
  out.html = tiles.str();
  return out;
}

// Per view: the mean depth errors as a table, then each view's tiles.
std::string ViewsSection(const ReportInputs& in, const Rig& rig,
                         const fs::path& assets) {
  std::ostringstream html;
  html << "<h2>Views: input, coarse depth, refined depth";
  bool any_gt = false;
  for (const Camera& c : rig.cameras)
    any_gt = any_gt || !in.capture->FindGtDepth(c.name).empty();
  if (any_gt) html << ", depth error (0–10 mm)";
  html << "</h2>\n<table><tr><th>view</th><th>mean |error| coarse (mm)</th>"
          "<th>refined (mm)</th></tr>\n";
  auto cell = [](double v) {
    return std::isnan(v) ? std::string("–") : fmt::format("{:.2f}", v);
  };
  std::string tiles;
  for (int i = 0; i < static_cast<int>(rig.cameras.size()); ++i) {
    const ViewTiles view = WriteViewTiles(in, i, rig.cameras[i], assets);
    tiles += view.html;
    html << fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                        HtmlEscape(rig.cameras[i].name), cell(view.coarse_err),
                        cell(view.refined_err));
  }
  html << "</table>\n<p class=\"note\">Errors are |depth − ground truth| "
          "where both exist (grey: only one has depth).</p>\n"
       << tiles;
  return html.str();
}

// three.js and the mesh, copied next to the page; the script elements that
// load them and run `viewer` (the page's viewer scripts), and the page's end.
std::string ViewerScriptsSection(const ReportInputs& in, const Rig& rig,
                                 const fs::path& assets,
                                 const std::string& viewer) {
  CopyViewerAssets(assets);
  WriteFileAtomic(assets / "mesh.js",
                  MeshScript(*in.mesh, rig, in.viewer_max_faces, in.textured));
  return "<script src=\"report/three.min.js\"></script>\n"
         "<script src=\"report/OrbitControls.js\"></script>\n"
         "<script src=\"report/mesh.js\"></script>\n" +
         viewer +
         "<p class=\"note\">3D view: three.js r147 (MIT, "
         "report/three-LICENSE.txt).</p>\n</body>\n</html>\n";
}

}  // namespace

fs::path WriteReport(const ReportInputs& in) {
  DS_CHECK(in.capture && in.mesh && in.coarse);
  const Capture& capture = *in.capture;
  const Rig rig = capture.UndistortedRig();
  const std::string title = capture.dir.empty()
                                ? std::string("capture in memory")
                                : capture.dir.filename().string();
  // The page's data files first: a missing one fails before any asset is
  // written.
  const std::string head = ReportHead(title);
  const std::string viewer = ViewerLibrary() + ReportScript("viewer_start.js");
  const fs::path assets = in.out / "report";
  fs::create_directories(assets);
  std::string html = head + IntroSection(capture, rig, title);
  html += MetricsSection(in);
  html += TimingsSection(in.timings);
  html += StereoSection(in.stereo);
  html += BodyFitSection(in, rig, assets);
  html +=
      "<h2>3D view</h2>\n<div id=\"viewer\"></div>\n"
      "<p id=\"viewer-status\" class=\"note\" data-drawn-pixels=\"0\">"
      "loading…</p>\n";
  html += RendersSection(in, rig, assets);
  html += ViewsSection(in, rig, assets);
  html += ViewerScriptsSection(in, rig, assets, viewer);
  const fs::path page = in.out / "report.html";
  WriteFileAtomic(page, html);
  return page;
}

}  // namespace diffustereo
