#include "diffustereo/pipeline/sequence_report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/pipeline/report.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace fs = std::filesystem;

namespace {

std::string Cell(const std::optional<double>& v) {
  return v ? fmt::format("{:.2f}", *v) : std::string("–");
}

// A bar per frame (inline SVG): `values` (NaN: no bar), labelled by frame.
std::string BarChart(const std::vector<SequenceFrame>& frames,
                     const std::vector<double>& values,
                     const std::string& unit) {
  double top = 0;
  for (double v : values)
    if (std::isfinite(v)) top = std::max(top, v);
  if (!(top > 0)) return "";
  const int bar = std::clamp(720 / static_cast<int>(values.size()), 2, 40);
  const int width = bar * static_cast<int>(values.size()) + 50, height = 140;
  std::ostringstream svg;
  svg << fmt::format(
      "<svg width=\"{}\" height=\"{}\" role=\"img\" class=\"chart\">\n", width,
      height + 20);
  svg << fmt::format(
      "<text x=\"0\" y=\"12\" font-size=\"11\">{:.1f} {}</text>\n"
      "<line x1=\"45\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#999\"/>\n",
      top, unit, height, width, height);
  for (size_t i = 0; i < values.size(); ++i) {
    const double x = 48 + bar * static_cast<double>(i);
    if (!std::isfinite(values[i])) continue;
    const double h = (height - 20) * values[i] / top;
    svg << fmt::format(
        "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{}\" height=\"{:.1f}\" "
        "fill=\"#4a7fb5\"><title>{}: {:.2f} {}</title></rect>\n",
        x, height - h, std::max(1, bar - 1), h, HtmlEscape(frames[i].name),
        values[i], unit);
  }
  svg << fmt::format(
      "<text x=\"48\" y=\"{}\" font-size=\"11\">{}</text>"
      "<text x=\"{}\" y=\"{}\" font-size=\"11\" "
      "text-anchor=\"end\">{}</text>\n",
      height + 14, HtmlEscape(frames.front().name), width, height + 14,
      HtmlEscape(frames.back().name));
  svg << "</svg>\n";
  return svg.str();
}

// frame_<i>.js for every frame with a mesh, all centred on the first one's
// bounding box so that the motion is not cancelled out; returns how many.
int WriteFrameScripts(const SequenceReportInputs& in, const fs::path& assets,
                      std::string* tags) {
  std::optional<Eigen::Vector3d> center;
  std::string framing;
  int played = 0;
  for (size_t i = 0; i < in.frames.size(); ++i) {
    const SequenceFrame& f = in.frames[i];
    std::error_code ec;
    if (f.mesh.empty() || !fs::is_regular_file(f.mesh, ec)) continue;
    TriangleMesh mesh;
    try {
      mesh = SimplifyTo(ReadMesh(f.mesh), in.viewer_max_faces);
    } catch (const Error& e) {
      LogWarning("report: frame {} not played: {}", f.name, e.what());
      continue;
    }
    if (mesh.NumFaces() == 0) continue;
    if (!center) {
      center = 0.5 * (mesh.MinCorner() + mesh.MaxCorner());
      // Room for the motion: 1.3 times the first frame's bounding sphere.
      const double radius = 0.5 * (mesh.MaxCorner() - mesh.MinCorner()).norm();
      framing =
          ViewFramingJson(ReadCamerasJson(f.cameras), *center, 1.3 * radius);
    }
    const std::string file = fmt::format("frame_{:05d}.js", i);
    WriteFileAtomic(
        assets / file,
        fmt::format("(window.DS_FRAMES = window.DS_FRAMES || [])[{}] = "
                    "{{\"name\": \"{}\", {}, {}}};\n",
                    i, HtmlEscape(f.name), MeshArraysJson(mesh, *center),
                    framing));
    *tags += "<script src=\"report/" + file + "\"></script>\n";
    ++played;
  }
  return played;
}

}  // namespace

fs::path WriteSequenceReport(const SequenceReportInputs& in) {
  DS_CHECK(!in.frames.empty());
  const fs::path assets = in.out / "report";
  fs::create_directories(assets);
  // Frame scripts of an earlier run (a frame may have failed since).
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(assets, ec))
    if (e.path().filename().string().rfind("frame_", 0) == 0)
      fs::remove(e.path(), ec);
  int done = 0, failed = 0;
  for (const SequenceFrame& f : in.frames) {
    done += f.status == "done";
    failed += f.status == "failed";
  }
  std::ostringstream html;
  html << ReportHead(in.title);
  html << fmt::format("<h1>{}</h1>\n", HtmlEscape(in.title));
  html << fmt::format(
      "<p>{} captures: {} done, {} failed, {} not done. Wall time {:.0f} s "
      "({} at a time{}).</p>\n",
      in.frames.size(), done, failed, in.frames.size() - done - failed,
      in.wall_s, in.jobs,
      in.slurm_job.empty() ? "" : ", Slurm job " + HtmlEscape(in.slurm_job));
  std::vector<double> seconds, chamfer;
  bool any_chamfer = false;
  for (const SequenceFrame& f : in.frames) {
    seconds.push_back(f.status == "done" ? f.seconds : NAN);
    chamfer.push_back(f.chamfer_mm ? *f.chamfer_mm : NAN);
    any_chamfer |= f.chamfer_mm.has_value();
  }
  html << "<h2>Time per frame</h2>\n" << BarChart(in.frames, seconds, "s");
  if (any_chamfer)
    html << "<h2>Chamfer per frame (against ground truth)</h2>\n"
         << BarChart(in.frames, chamfer, "mm");
  html << "<h2>Frames</h2>\n<table>\n<tr><th>capture</th><th>status</th>"
          "<th>attempts</th><th>seconds</th><th>Chamfer (mm)</th>"
          "<th>coarse Chamfer (mm)</th><th>error</th></tr>\n";
  for (const SequenceFrame& f : in.frames) {
    const fs::path page = fs::path(f.name) / "report.html";
    const std::string name =
        fs::exists(in.out / page)
            ? fmt::format("<a href=\"{}\">{}</a>", HtmlEscape(page.string()),
                          HtmlEscape(f.name))
            : HtmlEscape(f.name);
    html << fmt::format(
        "<tr class=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{:.1f}</td>"
        "<td>{}</td><td>{}</td><td style=\"text-align:left\">{}</td></tr>\n",
        HtmlEscape(f.status), name, HtmlEscape(f.status), f.attempts, f.seconds,
        Cell(f.chamfer_mm), Cell(f.coarse_chamfer_mm), HtmlEscape(f.error));
  }
  html << "</table>\n";
  CopyViewerAssets(assets);
  std::string tags;
  const int played = WriteFrameScripts(in, assets, &tags);
  html << fmt::format(
      "<h2>3D view</h2>\n<p><button id=\"play\">Play</button> "
      "<input id=\"frame\" type=\"range\" min=\"0\" max=\"0\" value=\"0\" "
      "style=\"width:60%\"> <span id=\"frame-label\"></span></p>\n"
      "<div id=\"viewer\"></div>\n<p id=\"viewer-status\" class=\"note\" "
      "data-frames=\"0\" data-drawn-pixels=\"0\" data-drawn-last=\"0\">{}"
      "</p>\n",
      played ? "3D view loading…" : "No frame has a mesh yet.");
  html << "<script src=\"report/three.min.js\"></script>\n"
          "<script src=\"report/OrbitControls.js\"></script>\n"
       << tags << fmt::format("<script>window.DS_FPS = {};</script>\n", in.fps)
       << ViewerLibrary() << (played ? ReportScript("player.js") : "")
       << "<p class=\"note\">3D view: three.js r147 (MIT, "
          "report/three-LICENSE.txt).</p>\n</body>\n</html>\n";
  const fs::path page = in.out / "report.html";
  WriteFileAtomic(page, html.str());
  return page;
}

}  // namespace diffustereo
