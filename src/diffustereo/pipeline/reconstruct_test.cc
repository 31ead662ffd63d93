// reconstruct on the rigs users bring: 6 or 12 cameras, non-square images,
// cameras off a perfect ring, a capture imported from COLMAP. Tiny
// captures and the coarse "stereo" (the coarse depth as it is) keep them
// fast: they test that every stage copes with the rig, and that the result
// is a closed mesh about as close to the person as the coarse mesh it was
// fused from.
// The learned stereo runs in report_test; accuracy is in the README.
#include "diffustereo/pipeline/reconstruct.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "diffustereo/body/test_body.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/colmap.h"
#include "diffustereo/io/diffustereo_layout.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {
namespace {

namespace fs = std::filesystem;

class ReconstructRigs : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ =
        fs::temp_directory_path() /
        fmt::format(
            "ds_reconstruct_test_{}_{}", ::getpid(),
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
  }
  void TearDown() override { fs::remove_all(root_); }

  fs::path Synthesize(int views, int resolution, double jitter_mm,
                      double jitter_deg,
                      const std::vector<double>& extra_angles_deg = {}) {
    const BodyModel& body = BundledBody();
    SynthOptions synth;
    synth.seed = 11;
    synth.views = views;
    synth.resolution = resolution;
    synth.person.subdivisions = 1;
    synth.supersample = 1;
    synth.jitter_mm = jitter_mm;
    synth.jitter_deg = jitter_deg;
    synth.extra_angles_deg = extra_angles_deg;
    SynthesizeCapture(&body, synth, root_ / "capture");
    return root_ / "capture";
  }

  // Runs reconstruct and checks the mesh is closed and lies on the person.
  void ReconstructAndCheck(const fs::path& capture, const fs::path& gt_mesh,
                           StereoMethod method = StereoMethod::kCoarse) {
    ReconstructOptions options;
    options.method = method;
    options.report = false;
    options.fuse.poisson_depth = 7;
    options.eval.samples = 20000;  // the checks are relative; fewer is faster
    const ReconstructResult r = Reconstruct(capture, root_ / "out", options);
    const TriangleMesh mesh = ReadMesh(r.mesh_path);
    ASSERT_GT(mesh.NumFaces(), 1000);
    EXPECT_EQ(CountEdges(mesh).boundary, 0) << "boundary edges";
    const TriangleMesh gt = ReadMesh(gt_mesh);
    const MeshMetrics m = EvaluateMesh(mesh, gt, options.eval);
    // Within 20 %: the mesh is re-fused from the coarse depth maps with
    // another Poisson depth (7 here; the coarse stage's follows the
    // resolution).
    const MeshMetrics coarse =
        EvaluateMesh(ReadMesh(root_ / "out/coarse.ply"), gt, options.eval);
    EXPECT_LT(m.chamfer_mm, 1.2 * coarse.chamfer_mm)
        << "coarse mesh " << coarse.chamfer_mm << " mm";
  }

  // The final mesh against the coarse one reconstruct wrote (both against
  // the ground truth), after ReconstructAndCheck, within `margin`.
  void ExpectNoWorseThanCoarse(double margin = 1.0) {
    MeshEvalOptions eval;
    eval.samples = 20000;
    const TriangleMesh gt = ReadMesh(root_ / "capture/gt/mesh.ply");
    const MeshMetrics final_mesh =
        EvaluateMesh(ReadMesh(root_ / "out/mesh.ply"), gt, eval);
    const MeshMetrics coarse =
        EvaluateMesh(ReadMesh(root_ / "out/coarse.ply"), gt, eval);
    EXPECT_LE(final_mesh.chamfer_mm, margin * coarse.chamfer_mm + 1e-9)
        << "coarse " << coarse.chamfer_mm << " mm";
  }

  fs::path root_;
};

// reconstruct --texture: the textured mesh next to mesh.ply; a second run
// skips the stage, other texture options run it again.
TEST_F(ReconstructRigs, TextureStageWritesTheTexturedMeshAndResumes) {
  const fs::path capture = Synthesize(6, 128, 0, 0);
  ReconstructOptions options;
  options.method = StereoMethod::kCoarse;
  options.coarse_method = CoarseMethod::kHull;
  options.report = false;
  options.fuse.poisson_depth = 7;
  options.eval.samples = 5000;
  options.texture = true;
  options.texture_options.target_faces = 4000;
  auto stage = [](const ReconstructResult& r) {
    for (const StageTiming& t : r.stages)
      if (t.name == "texture") return t;
    ADD_FAILURE() << "no texture stage";
    return StageTiming{};
  };
  ReconstructResult r = Reconstruct(capture, root_ / "out", options);
  EXPECT_FALSE(stage(r).skipped);
  EXPECT_EQ(r.textured_path, root_ / "out" / "mesh.glb");
  const TriangleMesh obj = ReadMesh(root_ / "out" / "mesh_textured.obj");
  EXPECT_LE(obj.NumFaces(), 4000);
  EXPECT_FALSE(obj.texture.empty());
  EXPECT_FALSE(ReadMesh(r.textured_path).texture.empty());
  const auto summary =
      nlohmann::json::parse(ReadFile(root_ / "out" / "texture.json"));
  // Measured 2650 of 4000: a visual hull of 6 views at 128^2 has surface no
  // camera sees within 84 degrees of its normal.
  EXPECT_GT(summary["textured_faces"].get<int>(), obj.NumFaces() / 2);
  r = Reconstruct(capture, root_ / "out", options);
  EXPECT_TRUE(stage(r).skipped);
  options.texture_options.target_faces = 3000;
  r = Reconstruct(capture, root_ / "out", options);
  EXPECT_FALSE(stage(r).skipped);
  EXPECT_LE(ReadMesh(root_ / "out" / "mesh_textured.obj").NumFaces(), 3000);
  // A view name that is not in the rig fails before any stage runs.
  options.texture_options.exclude_views = {"nope"};
  try {
    Reconstruct(capture, root_ / "typo", options);
    ADD_FAILURE() << "no error for --texture-exclude-views nope";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("'nope'"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(root_ / "typo" / "mesh.ply"));
}

// Rigs outside the 20-50 degrees between partners that the models know.
TEST_F(ReconstructRigs, FourCamerasNinetyDegreesApartKeepTheCoarseDepth) {
  const fs::path capture = Synthesize(4, 128, 0, 0);
  ReconstructAndCheck(capture, capture / "gt" / "mesh.ply");
  const auto stereo = nlohmann::json::parse(
      ReadFile(root_ / "out/work/stereo/coarse/stereo.json"));
  EXPECT_TRUE(stereo["pairs"].empty());
  EXPECT_EQ(stereo["without_partner"].size(), 4u);
  EXPECT_EQ(stereo["rejected_pairs"].size(), 8u);
  for (const auto& p : stereo["rejected_pairs"])
    EXPECT_NEAR(p["angle_deg"].get<double>(), 90, 5);  // cameras look down
  // Nothing refined: the final mesh is the coarse one, coloured.
  ExpectNoWorseThanCoarse();
  const TriangleMesh final_mesh = ReadMesh(root_ / "out/mesh.ply");
  EXPECT_EQ(final_mesh.NumFaces(),
            ReadMesh(root_ / "out/coarse.ply").NumFaces());
  ASSERT_TRUE(final_mesh.HasColors());
  EXPECT_GT((final_mesh.vertex_colors.rowwise() -
             final_mesh.vertex_colors.colwise().mean())
                .norm(),
            1.0);  // not one flat colour
}

TEST_F(ReconstructRigs, ExtraCamerasTenDegreesApartPairFurther) {
  const fs::path capture = Synthesize(8, 128, 0, 0, {20, 30, 40});
  // The matcher as the stereo: it refines, and needs partners that it can
  // match (the learned model's own accuracy is the stereo table's).
  ReconstructAndCheck(capture, capture / "gt" / "mesh.ply",
                      StereoMethod::kClassical);
  const auto stereo = nlohmann::json::parse(
      ReadFile(root_ / "out/work/stereo/classical/stereo.json"));
  EXPECT_TRUE(stereo["without_partner"].empty());
  int with_extra30 = 0;
  for (const auto& p : stereo["pairs"]) {
    EXPECT_GE(p["angle_deg"].get<double>(), 19) << p.dump();
    EXPECT_LE(p["angle_deg"].get<double>(), 51) << p.dump();
    with_extra30 += p["m"] == "extra30";
  }
  EXPECT_EQ(with_extra30, 1);  // only cam00 is 20-50 degrees from it
  EXPECT_FALSE(stereo["rejected_pairs"].empty());
  // Pixels the stereo stage did not refine, or that the images do not
  // confirm, keep the coarse mesh itself in the fusion: no worse.
  ExpectNoWorseThanCoarse();
}

TEST_F(ReconstructRigs, TwelveCameras) {
  const fs::path capture = Synthesize(12, 128, 0, 0);
  ReconstructAndCheck(capture, capture / "gt" / "mesh.ply");
}

// Six cameras, each moved up to 30 mm and turned up to 1.5°, and images
// padded to 224 x 160 (the principal point moves with the padding).
TEST_F(ReconstructRigs, SixJitteredCamerasWithNonSquareImages) {
  const fs::path square = Synthesize(6, 160, 30, 1.5);
  const Capture in = ReadCapture(square);
  const fs::path wide = root_ / "wide";
  Rig rig = in.rig;
  const int pad = 32;
  for (int i = 0; i < static_cast<int>(rig.cameras.size()); ++i) {
    Camera& c = rig.cameras[i];
    auto padded = [&](const cv::Mat& m, const cv::Scalar& fill) {
      cv::Mat out;
      cv::copyMakeBorder(m, out, 0, 0, pad, pad, cv::BORDER_CONSTANT, fill);
      return out;
    };
    const cv::Mat image = in.LoadImage(i);
    const cv::Vec3b corner = image.at<cv::Vec3b>(0, 0);
    WriteImageAtomic(
        ImageWritePath(wide, c.name),
        padded(image, cv::Scalar(corner[0], corner[1], corner[2])));
    WriteImageAtomic(MaskWritePath(wide, c.name),
                     padded(in.LoadMask(i), cv::Scalar(0)));
    c.width += 2 * pad;
    c.K(0, 2) += pad;
  }
  WriteCamerasJson(rig, wide / "cameras.json");
  ASSERT_EQ(ReadCapture(wide).rig.cameras[0].width, 224);
  ReconstructAndCheck(wide, square / "gt" / "mesh.ply");
}

TEST_F(ReconstructRigs, CaptureImportedFromColmap) {
  const fs::path capture = Synthesize(8, 128, 0, 0);
  const Capture in = ReadCapture(capture);
  const fs::path colmap = root_ / "colmap";
  WriteColmapText(in.rig, colmap / "sparse" / "0");
  fs::create_directories(colmap / "images");
  fs::create_directories(colmap / "masks");
  for (const Camera& c : in.rig.cameras) {
    fs::copy_file(in.FindImage(c.name),
                  colmap / "images" / in.FindImage(c.name).filename());
    fs::copy_file(in.FindMask(c.name),
                  colmap / "masks" / in.FindMask(c.name).filename());
  }
  ImportColmap(colmap, root_ / "imported");
  ASSERT_EQ(ReadCapture(root_ / "imported").rig.cameras.size(), 8u);
  ReconstructAndCheck(root_ / "imported", capture / "gt" / "mesh.ply");
}

// The DiffuStereo / DeepMultiCap dataset layout: .npy intrinsics and
// world-to-camera extrinsics, views named by number.
TEST_F(ReconstructRigs, CaptureImportedFromTheDiffuStereoLayout) {
  const fs::path capture = Synthesize(8, 128, 0, 0);
  const Capture in = ReadCapture(capture);
  const fs::path src = root_ / "dataset";
  for (size_t i = 0; i < in.rig.cameras.size(); ++i) {
    const Camera& c = in.rig.cameras[i];
    const std::string view = std::to_string(i);
    fs::create_directories(src / "img" / "subject");
    fs::create_directories(src / "mask" / "subject");
    fs::copy_file(in.FindImage(c.name),
                  src / "img" / "subject" / (view + ".png"));
    fs::copy_file(in.FindMask(c.name),
                  src / "mask" / "subject" / (view + ".png"));
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> K = c.K;
    Eigen::Matrix<double, 3, 4, Eigen::RowMajor> Rt;
    Rt << c.R, c.t;
    WriteNpyFloat64(src / "parameter" / "subject" / (view + "_intrinsic.npy"),
                    K.data(), {3, 3});
    WriteNpyFloat64(src / "parameter" / "subject" / (view + "_extrinsic.npy"),
                    Rt.data(), {3, 4});
  }
  ImportDiffuStereo(src, root_ / "imported", ImportOptions{});
  ASSERT_EQ(ReadCapture(root_ / "imported").rig.cameras.size(), 8u);
  ReconstructAndCheck(root_ / "imported", capture / "gt" / "mesh.ply");
}

TEST_F(ReconstructRigs, MissingModelIsAClearError) {
  const fs::path capture = Synthesize(4, 64, 0, 0);
  ReconstructOptions options;
  options.method = StereoMethod::kDiffusion;
  options.model_path = (root_ / "nope.dsm").string();
  try {
    Reconstruct(capture, root_ / "out", options);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nope.dsm"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(root_ / "out" / "mesh.ply"));
}

}  // namespace
}  // namespace diffustereo
