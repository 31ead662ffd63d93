#include "diffustereo/pipeline/report.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>

#include "diffustereo/body/test_body.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/pipeline/reconstruct.h"
#include "diffustereo/pipeline/sequence_report.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

TEST(Report, Base64MatchesRfc4648Vectors) {
  EXPECT_EQ(Base64("", 0), "");
  EXPECT_EQ(Base64("f", 1), "Zg==");
  EXPECT_EQ(Base64("fo", 2), "Zm8=");
  EXPECT_EQ(Base64("foo", 3), "Zm9v");
  EXPECT_EQ(Base64("foobar", 6), "Zm9vYmFy");
}

TEST(Report, ErrorMapMeanIsTheMeanAbsoluteDifference) {
  cv::Mat depth(4, 4, CV_32F, cv::Scalar(2.0f));
  cv::Mat gt(4, 4, CV_32F, cv::Scalar(2.0f));
  gt.at<float>(0, 0) = 2.004f;  // 4 mm
  gt.at<float>(1, 1) = 1.998f;  // 2 mm
  depth.at<float>(3, 3) = 0;    // only GT: excluded
  double mean = 0;
  const cv::Mat color = ColorizeError(depth, gt, 10.0, &mean);
  EXPECT_NEAR(mean, 6.0 / 15.0, 1e-3);
  EXPECT_EQ(color.at<cv::Vec3b>(3, 3), cv::Vec3b(190, 190, 190));
  EXPECT_NE(color.at<cv::Vec3b>(0, 0), color.at<cv::Vec3b>(2, 2));
}

TEST(Report, DepthColoursSpanTheRangeAndLeaveHolesWhite) {
  cv::Mat depth(1, 3, CV_32F);
  depth.at<float>(0, 0) = 1.0f;
  depth.at<float>(0, 1) = 3.0f;
  depth.at<float>(0, 2) = 0.0f;
  const cv::Mat c = ColorizeDepth(depth, 1.0, 3.0);
  EXPECT_EQ(c.at<cv::Vec3b>(0, 2), cv::Vec3b(255, 255, 255));
  // Turbo: near is dark blue-violet, far is dark red.
  EXPECT_GT(c.at<cv::Vec3b>(0, 0)[0], c.at<cv::Vec3b>(0, 0)[2]);
  EXPECT_GT(c.at<cv::Vec3b>(0, 1)[2], c.at<cv::Vec3b>(0, 1)[0]);
}

TEST(Report, ClusteringSimplifiesAndKeepsTheShape) {
  const TriangleMesh sphere = MakeIcosphere(6, 0.5, Eigen::Vector3d::Zero());
  const TriangleMesh simple = SimplifyByClustering(sphere, 0.05);
  EXPECT_LT(simple.NumFaces(), sphere.NumFaces() / 20);
  EXPECT_GT(simple.NumFaces(), 500);
  for (int v = 0; v < simple.NumVertices(); ++v)
    EXPECT_NEAR(simple.vertices.row(v).norm(), 0.5, 0.01);
}

// The page's head from data/report/: slots filled, the title escaped; a
// missing data file is an Error naming it.
TEST(Report, HeadComesFromTheDataFilesAndAMissingOneIsNamed) {
  const std::string head = ReportHead("a <b>");
  EXPECT_NE(head.find("<title>diffustereo report: a &lt;b&gt;</title>"),
            std::string::npos);
  EXPECT_NE(head.find("window.dsErrors"), std::string::npos);  // errors.js
  EXPECT_NE(head.find("#viewer {"), std::string::npos);        // report.css
  EXPECT_EQ(head.find("{errors.js}"), std::string::npos);
  EXPECT_NE(ViewerLibrary().find("function dsViewer(M)"), std::string::npos);

  const fs::path data = TestDir();
  fs::create_directories(data / "report");
  for (const char* file : {"head.html", "errors.js"})
    fs::copy_file(DataDir() / "report" / file, data / "report" / file);
  ::setenv("DIFFUSTEREO_DATA", data.c_str(), 1);
  const std::string error = ErrorOf([] { ReportHead("t"); });
  ::unsetenv("DIFFUSTEREO_DATA");
  EXPECT_TRUE(Contains(error, "report/report.css")) << error;
  EXPECT_TRUE(Contains(error, "not found")) << error;
}

// A whole reconstruct of a tiny capture with the bundled model, run once for
// the checks below. (ctest runs each test in its own process, so they are
// one test: three would reconstruct three times.)
class Reconstructed : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() /
            fmt::format("ds_report_test_{}", ::getpid());
    fs::remove_all(root_);
    const BodyModel& body = BundledBody();
    SynthOptions synth;
    synth.seed = 3;
    synth.views = 6;  // 60 degrees apart: no partner in the model's 20-50
    synth.resolution = 160;
    synth.person.subdivisions = 1;
    synth.supersample = 1;
    SynthesizeCapture(&body, synth, root_ / "capture");
    ReconstructOptions options;
    options.steps = 3;
    options.fuse.poisson_depth = 7;
    options.eval.samples = 20000;
    first_ = Reconstruct(root_ / "capture", root_ / "out", options);
    second_ = Reconstruct(root_ / "capture", root_ / "out", options);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path root_;
  static ReconstructResult first_, second_;
};
fs::path Reconstructed::root_;
ReconstructResult Reconstructed::first_, Reconstructed::second_;

void CheckOutputsAndSkipping(const fs::path& root_,
                             const ReconstructResult& first_,
                             const ReconstructResult& second_) {
  for (const char* f :
       {"mesh.ply", "coarse.ply", "timings.json", "metrics.json", "report.html",
        "report/mesh.js", "report/three.min.js", "depth/cam00.tiff"})
    EXPECT_TRUE(fs::exists(root_ / "out" / f)) << f;
  ASSERT_EQ(first_.stages.size(), 3u);
  ASSERT_EQ(second_.stages.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_FALSE(first_.stages[i].skipped) << first_.stages[i].name;
    EXPECT_TRUE(second_.stages[i].skipped) << second_.stages[i].name;
  }
  ASSERT_TRUE(first_.mesh_metrics.has_value());
  EXPECT_TRUE(std::isfinite(first_.mesh_metrics->chamfer_mm));
  // A 6-view 160-pixel capture 60 degrees apart has no stereo pair: the
  // final mesh is the coarse one, which matching and the body prior bring
  // from the hull's 22.1 mm to 10.2 mm (measured; 0.46 x, allowed 0.6 x).
  ASSERT_TRUE(first_.hull_metrics.has_value());
  ASSERT_TRUE(first_.coarse_metrics.has_value());
  EXPECT_NEAR(first_.mesh_metrics->chamfer_mm,
              first_.coarse_metrics->chamfer_mm, 0.05);
  EXPECT_LT(first_.mesh_metrics->chamfer_mm,
            0.6 * first_.hull_metrics->chamfer_mm);
  EXPECT_GT(first_.peak_memory_mib, 10.0);
}

void CheckMeshIsClosed(const fs::path& root_) {
  const EdgeCounts edges = CountEdges(ReadMesh(root_ / "out" / "mesh.ply"));
  // Closed and 2-manifold: every edge in exactly two faces (the repair
  // splits where marching cubes let sheets touch).
  EXPECT_EQ(edges.boundary, 0) << "of " << edges.edges << " edges";
  EXPECT_EQ(edges.non_manifold, 0) << "of " << edges.edges << " edges";
  // The report lists the stereo pairs and says that none was in range.
  const std::string html = ReadFile(root_ / "out" / "report.html");
  EXPECT_NE(html.find("<h2>Stereo pairs</h2>"), std::string::npos);
  EXPECT_NE(html.find("<td>not used: outside the range</td>"),
            std::string::npos);
  EXPECT_NE(html.find("No partner in range for cam00"), std::string::npos);
}

// The page as headless Chromium leaves it after its scripts ran ("" and a
// skip when there is no Chromium).
std::string DomInChromium(const fs::path& page, const fs::path& scratch) {
  const fs::path profile = scratch / "chromium-profile";
  const fs::path dom = scratch / "dom.html";
  const std::string command = fmt::format(
      "/usr/bin/chromium --headless --no-sandbox --disable-gpu "
      "--use-angle=swiftshader --enable-unsafe-swiftshader --no-first-run "
      "--disable-background-networking --disable-component-update "
      "--disable-sync --disable-quic --user-data-dir='{}' "
      "--window-size=1200,900 --virtual-time-budget=15000 --dump-dom "
      "'file://{}' > '{}' 2>/dev/null",
      profile.string(), fs::absolute(page).string(), dom.string());
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  return ReadFile(dom);
}

int Attribute(const std::string& page, const std::string& name) {
  std::smatch m;
  if (!std::regex_search(page, m, std::regex(name + "=\"(\\d+)\""))) return -1;
  return std::stoi(m[1]);
}

// The page loads in headless Chromium without errors and the 3D view draws.
void CheckReportInChromium(const fs::path& root_) {
  if (!fs::exists("/usr/bin/chromium")) {
    GTEST_SKIP() << "chromium is not installed (scripts/setup.sh installs it)";
  }
  const std::string page = DomInChromium(root_ / "out" / "report.html", root_);
  EXPECT_EQ(Attribute(page, "data-errors"), 0) << page.substr(0, 500);
  EXPECT_GT(Attribute(page, "data-drawn-pixels"), 1000)
      << "the 3D view drew nothing";
}

TEST_F(Reconstructed, WritesOutputsSkipsStagesIsClosedAndTheReportLoads) {
  {
    SCOPED_TRACE("outputs and skipping");
    CheckOutputsAndSkipping(root_, first_, second_);
  }
  {
    SCOPED_TRACE("closed mesh");
    CheckMeshIsClosed(root_);
  }
  {
    SCOPED_TRACE("report in Chromium");
    CheckReportInChromium(root_);
  }
  {
    // --texture on the finished run: only the texture stage runs, and the
    // 3D view shows the textured mesh.
    SCOPED_TRACE("textured report in Chromium");
    ReconstructOptions options;
    options.steps = 3;
    options.fuse.poisson_depth = 7;
    options.eval.samples = 20000;
    options.texture = true;
    const ReconstructResult r =
        Reconstruct(root_ / "capture", root_ / "out", options);
    ASSERT_EQ(r.stages.size(), 4u);
    EXPECT_FALSE(r.stages[3].skipped);
    const std::string mesh_js = ReadFile(root_ / "out" / "report" / "mesh.js");
    EXPECT_NE(mesh_js.find("\"texture\": {"), std::string::npos);
    if (!fs::exists("/usr/bin/chromium")) GTEST_SKIP() << "no chromium";
    const std::string page =
        DomInChromium(root_ / "out" / "report.html", root_);
    EXPECT_EQ(Attribute(page, "data-errors"), 0) << page.substr(0, 500);
    EXPECT_GT(Attribute(page, "data-drawn-pixels"), 1000);
    // An untextured white material shades in grey only.
    EXPECT_GT(Attribute(page, "data-coloured-pixels"), 1000)
        << "no textured pixels";
    EXPECT_NE(page.find("faces, textured"), std::string::npos);
  }
}

}  // namespace
}  // namespace diffustereo

namespace diffustereo {
namespace {

// Three frames: a sphere moving sideways, with a failed frame between.
TEST(SequenceReport, TableChartsAndAPlayerThatDrawsEveryFrame) {
  const fs::path root = fs::temp_directory_path() /
                        ("ds_sequence_report_" + std::to_string(::getpid()));
  fs::remove_all(root);
  RingRigOptions ring;
  ring.num_cameras = 8;
  const Rig rig = MakeRingRig(ring);
  fs::create_directories(root);
  WriteCamerasJson(rig, root / "cameras.json");
  SequenceReportInputs in;
  in.title = "walk <1>";
  in.out = root / "out";
  for (int i = 0; i < 3; ++i) {
    SequenceFrame f;
    f.name = fmt::format("{:04d}", i);
    f.cameras = root / "cameras.json";
    f.attempts = 1;
    f.seconds = 10 + i;
    if (i == 1) {
      f.status = "failed";
      f.error = "cam01.png: not an image";
    } else {
      f.status = "done";
      f.chamfer_mm = 2.0 + i;
      f.mesh = root / (f.name + ".ply");
      WriteMesh(
          f.mesh,
          MakeIcosphere(4, 0.3, ring.target + Eigen::Vector3d(0.2 * i, 0, 0)));
    }
    in.frames.push_back(f);
  }
  const fs::path page = WriteSequenceReport(in);
  const std::string html = ReadFile(page);
  EXPECT_NE(html.find("walk &lt;1&gt;"), std::string::npos);
  EXPECT_NE(html.find("cam01.png: not an image"), std::string::npos);
  EXPECT_NE(html.find("2 done, 1 failed"), std::string::npos) << html;
  EXPECT_NE(html.find("<svg"), std::string::npos);  // the charts
  EXPECT_NE(html.find("Chamfer per frame"), std::string::npos);
  EXPECT_TRUE(fs::exists(in.out / "report" / "frame_00000.js"));
  EXPECT_FALSE(fs::exists(in.out / "report" / "frame_00001.js"));
  EXPECT_TRUE(fs::exists(in.out / "report" / "frame_00002.js"));
  // Frames share one centre: the second sphere's positions are shifted.
  const std::string first = ReadFile(in.out / "report" / "frame_00000.js");
  const std::string last = ReadFile(in.out / "report" / "frame_00002.js");
  EXPECT_NE(first.substr(first.find("positions"), 200),
            last.substr(last.find("positions"), 200));
  if (!fs::exists("/usr/bin/chromium")) {
    fs::remove_all(root);
    GTEST_SKIP() << "chromium is not installed (scripts/setup.sh installs it)";
  }
  const std::string dom = DomInChromium(page, root);
  EXPECT_EQ(Attribute(dom, "data-errors"), 0) << dom.substr(0, 800);
  EXPECT_EQ(Attribute(dom, "data-frames"), 2);
  EXPECT_GT(Attribute(dom, "data-drawn-pixels"), 1000);
  EXPECT_GT(Attribute(dom, "data-drawn-last"), 1000);
  if (!HasFailure()) fs::remove_all(root);
}

}  // namespace
}  // namespace diffustereo
