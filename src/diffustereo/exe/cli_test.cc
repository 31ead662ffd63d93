// Runs the built CLI on bad and good inputs: it must exit non-zero with one
// clear message naming the file, never abort or crash.
#include <gtest/gtest.h>
#include <signal.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/exe/cli_test_util.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/colmap.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

using Result = CliResult;

Rig SmallRig() {
  RingRigOptions options;
  options.num_cameras = 4;
  options.width = 32;
  options.height = 24;
  return MakeRingRig(options);
}

void ExpectCleanFailure(const Result& r, const std::string& must_contain) {
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("error: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(must_contain), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("terminate called"), std::string::npos) << r.output;
}

TEST(Cli, InfoOnMissingCaptureFails) {
  ExpectCleanFailure(RunCli("info /nonexistent/capture"),
                     "/nonexistent/capture");
}

TEST(Cli, InfoOnBrokenJsonNamesTheFile) {
  const fs::path dir = TestDir("broken");
  WriteFileAtomic(dir / "cameras.json", std::string("{\"cameras\": [ {"));
  ExpectCleanFailure(RunCli("info " + dir.string()),
                     (dir / "cameras.json").string());
}

TEST(Cli, InfoOnNonRotationNamesCamera) {
  const fs::path dir = TestDir("rotation");
  Rig rig = SmallRig();
  rig.cameras[2].R.row(1) *= 1.01;
  WriteCamerasJson(rig, dir / "cameras.json");
  const Result r = RunCli("info " + dir.string());
  ExpectCleanFailure(r, "not a rotation");
  EXPECT_NE(r.output.find(rig.cameras[2].name), std::string::npos);
}

TEST(Cli, InfoReportsPairsAndWritesJson) {
  const fs::path dir = TestDir("info");
  WriteCamerasJson(SmallRig(), dir / "cameras.json");
  const Result r = RunCli("info " + dir.string() + " --json " +
                          (dir / "info.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("cam00        cam03"), std::string::npos) << r.output;
  const std::string json = ReadFile(dir / "info.json");
  EXPECT_NE(json.find("\"pairs\""), std::string::npos);
  EXPECT_NE(json.find("\"angle_deg\""), std::string::npos);
}

TEST(Cli, RepairMeshClosesAHoleAndReportsTopology) {
  const fs::path dir = TestDir("repair");
  TriangleMesh mesh = MakeIcosphere(2, 0.5, Eigen::Vector3d::Zero());
  mesh.faces.conservativeResize(mesh.NumFaces() - 1, 3);
  WriteMesh(dir / "open.ply", mesh);
  const Result r = RunCli("repair-mesh " + (dir / "open.ply").string() +
                          " -o " + (dir / "closed.ply").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("before: NOT a closed 2-manifold (3 boundary edges"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("after:  closed 2-manifold"), std::string::npos)
      << r.output;
  EXPECT_EQ(ReadMesh(dir / "closed.ply").NumFaces(), mesh.NumFaces() + 3);
  ExpectCleanFailure(RunCli("repair-mesh " + (dir / "missing.ply").string() +
                            " -o " + (dir / "x.ply").string()),
                     (dir / "missing.ply").string());
  EXPECT_FALSE(fs::exists(dir / "x.ply"));
}

TEST(Cli, ImportColmapWithWrongImageSizeNamesTheImage) {
  const fs::path src = TestDir("colmap_src");
  const Rig rig = SmallRig();
  WriteColmapText(rig, src);
  fs::create_directories(src / "images");
  for (const Camera& c : rig.cameras)
    cv::imwrite((src / "images" / (c.name + ".png")).string(),
                cv::Mat::zeros(c.height, c.width + 1, CV_8UC3));
  const fs::path out = TestDir("colmap_out") / "capture";
  const Result r =
      RunCli("import --format colmap " + src.string() + " -o " + out.string());
  ExpectCleanFailure(r, "cam00.png");
  // Nothing that looks like a finished capture.
  EXPECT_FALSE(fs::exists(out / "cameras.json"));
}

TEST(Cli, ImportColmapUnknownModelFails) {
  const fs::path src = TestDir("colmap_model");
  WriteFileAtomic(src / "cameras.txt",
                  std::string("1 FISHEYE_XYZ 32 24 10 10 16 12\n"));
  WriteFileAtomic(src / "images.txt", std::string(""));
  ExpectCleanFailure(RunCli("import --format colmap " + src.string() + " -o " +
                            (src / "out").string()),
                     "FISHEYE_XYZ");
}

TEST(Cli, ImportDiffuStereoTruncatedNpyFails) {
  const fs::path src = TestDir("ds_npy");
  fs::create_directories(src / "img" / "s1");
  fs::create_directories(src / "parameter" / "s1");
  cv::imwrite((src / "img" / "s1" / "0.png").string(),
              cv::Mat::zeros(24, 32, CV_8UC3));
  const double K[9] = {30, 0, 16, 0, 30, 12, 0, 0, 1};
  WriteNpyFloat64(src / "parameter" / "s1" / "0_intrinsic.npy", K, {3, 3});
  const fs::path extrinsic = src / "parameter" / "s1" / "0_extrinsic.npy";
  const double Rt[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 2};
  WriteNpyFloat64(extrinsic, Rt, {3, 4});
  const std::string bytes = ReadFile(extrinsic);
  WriteFileAtomic(extrinsic, bytes.substr(0, bytes.size() - 20));
  ExpectCleanFailure(RunCli("import --format diffustereo " + src.string() +
                            " -o " + (src / "out").string()),
                     "0_extrinsic.npy");
}

TEST(Cli, UnknownCommandAndMissingArgumentsDoNotCrash) {
  const Result unknown = RunCli("frobnicate");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.exit_code, -1);
  const Result missing = RunCli("import --format colmap");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.exit_code, -1);
}

TEST(Cli, StereoWithMissingOrBrokenModelFailsCleanly) {
  const fs::path dir = TestDir("stereo");
  WriteCamerasJson(SmallRig(), dir / "capture" / "cameras.json");
  ExpectCleanFailure(
      RunCli("stereo " + (dir / "capture").string() + " " +
             (dir / "work").string() + " --method diffusion --model " +
             (dir / "missing.dsm").string()),
      "missing.dsm");
  WriteFileAtomic(dir / "broken.dsm", std::string("DSTEREO"));
  ExpectCleanFailure(
      RunCli("stereo " + (dir / "capture").string() + " " +
             (dir / "work").string() + " --method diffusion --model " +
             (dir / "broken.dsm").string()),
      "broken.dsm");
  // The default (classical) uses no model: a model given is refused.
  ExpectCleanFailure(RunCli("stereo " + (dir / "capture").string() + " " +
                            (dir / "work").string() + " --model " +
                            (dir / "broken.dsm").string()),
                     "the classical method uses no model");
  ExpectCleanFailure(RunCli("stereo " + (dir / "capture").string() + " " +
                            (dir / "work").string() + " --method raft"),
                     "raft");
}

TEST(Cli, ReconstructOnMissingOrBrokenInputFailsCleanly) {
  const fs::path dir = TestDir("reconstruct");
  ExpectCleanFailure(RunCli("reconstruct " + (dir / "nothing").string() +
                            " -o " + (dir / "out").string()),
                     "nothing");
  WriteCamerasJson(SmallRig(), dir / "capture" / "cameras.json");
  // Cameras but no images.
  ExpectCleanFailure(RunCli("reconstruct " + (dir / "capture").string() +
                            " -o " + (dir / "out").string()),
                     "cam00");
  EXPECT_FALSE(fs::exists(dir / "out" / "mesh.ply"));
  ExpectCleanFailure(
      RunCli("reconstruct " + (dir / "capture").string() + " -o " +
             (dir / "out").string() + " --method magic"),
      "magic");
}

// The README's first command, small: generate, reconstruct with the
// defaults, evaluate, report.
TEST(Cli, DemoRunsEveryStageAndPointsToTheReport) {
  const fs::path dir = TestDir("demo");
  const Result r =
      RunCli("demo -o " + dir.string() +
             " --resolution 128 --views 6 --steps 2 --eval-samples 20000");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("final "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("report.html"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir / "reconstruction" / "report.html"));
  EXPECT_TRUE(fs::exists(dir / "reconstruction" / "mesh.ply"));
  fs::remove_all(dir);
}

// A capture as a rig without segmentation delivers it: cameras, images and
// the ground truth (with the clean plates), no masks/.
fs::path WithoutMasks(const fs::path& capture, const fs::path& bare) {
  fs::create_directories(bare);
  fs::copy_file(capture / "cameras.json", bare / "cameras.json");
  fs::copy(capture / "images", bare / "images", fs::copy_options::recursive);
  fs::copy(capture / "gt", bare / "gt", fs::copy_options::recursive);
  return bare;
}

TEST(Cli, MasksFromCleanPlatesAndReconstructWithBackground) {
  const fs::path dir = TestDir("masks");
  const fs::path cap = dir / "capture";
  ASSERT_EQ(RunCli("synth --seed 4 --views 4 --resolution 192 --subdivisions 1 "
                   "--backdrop random -o " +
                   cap.string())
                .exit_code,
            0);
  const fs::path plates = cap / "gt" / "background";
  ASSERT_TRUE(fs::exists(plates / "cam00.png"));
  const fs::path bare = WithoutMasks(cap, dir / "bare");
  ExpectCleanFailure(RunCli("masks " + bare.string()), "--background");

  // A plate of the wrong size, a plate that is the photo itself.
  const fs::path bad = dir / "bad_plates";
  fs::copy(plates, bad);
  cv::Mat plate = cv::imread((bad / "cam02.png").string()), small;
  cv::resize(plate, small, cv::Size(96, 96));
  cv::imwrite((bad / "cam02.png").string(), small);
  ExpectCleanFailure(
      RunCli("masks " + bare.string() + " --background " + bad.string()),
      "cam02.png");
  fs::copy_file(cap / "images" / "cam02.png", bad / "cam02.png",
                fs::copy_options::overwrite_existing);
  ExpectCleanFailure(
      RunCli("masks " + bare.string() + " --background " + bad.string()),
      "identical");
  EXPECT_FALSE(fs::exists(bare / "masks"));

  const fs::path json = dir / "masks.json";
  Result r = RunCli("masks " + bare.string() + " --background " +
                    plates.string() + " --compare " + (cap / "masks").string() +
                    " --json " + json.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto stats = nlohmann::json::parse(ReadFile(json));
  // Small images: the boundary is a large share (1024^2: 0.99, README).
  EXPECT_GE(stats["mean_iou"].get<double>(), 0.92) << r.output;
  ASSERT_EQ(stats["views"].size(), 4u);
  EXPECT_TRUE(fs::exists(bare / "masks" / "cam03.png"));
  ExpectCleanFailure(
      RunCli("masks " + bare.string() + " --background " + plates.string()),
      "--force");

  // reconstruct makes the missing masks itself, then runs as usual.
  const fs::path bare2 = WithoutMasks(cap, dir / "bare2");
  r = RunCli("reconstruct " + bare2.string() + " -o " + (dir / "out").string() +
             " --background " + plates.string() +
             " --method coarse --coarse-method hull --no-report "
             "--eval-samples 20000");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("no masks; making them"), std::string::npos)
      << r.output;
  EXPECT_TRUE(fs::exists(bare2 / "masks" / "cam00.png"));
  EXPECT_TRUE(fs::exists(dir / "out" / "mesh.ply"));
  fs::remove_all(dir);
}

// Three tiny captures, one with a corrupt image; SIGTERM after the first
// finishes, then the same command again.
TEST(Cli, ReconstructBatchResumesAndABadCaptureFailsAlone) {
  const fs::path dir = TestDir("batch");
  const fs::path set = dir / "set";
  ASSERT_EQ(RunCli("-q synth-set --count 3 --seed 7 --views 6 --resolution 96 "
                   "--subdivisions 1 -o " +
                   set.string())
                .exit_code,
            0);
  std::ofstream(set / "person_00008" / "images" / "cam02.png") << "garbage";
  const std::string args =
      "reconstruct-batch " + set.string() + " -o " + (dir / "out").string() +
      " --local 1 --retries 1 --method coarse --coarse-method hull "
      "--no-report --eval-samples 5000";
  {
    CliProcess run(args);
    ASSERT_TRUE(run.WaitFor(
        [&] { return fs::exists(dir / "out/person_00007/batch.json"); }, 300))
        << run.Output();
    run.Signal(SIGTERM);
    const CliResult r = run.Wait();
    EXPECT_EQ(r.exit_code, 128 + SIGTERM) << r.output;
  }
  const auto stopped =
      nlohmann::json::parse(ReadFile(dir / "out" / "summary.json"));
  EXPECT_EQ(stopped["done"], 1) << stopped.dump(2);
  const Result r = RunCli(args);
  EXPECT_EQ(r.exit_code, 1) << r.output;  // one capture failed
  const auto summary =
      nlohmann::json::parse(ReadFile(dir / "out" / "summary.json"));
  EXPECT_EQ(summary["done"], 2) << summary.dump(2);
  EXPECT_EQ(summary["skipped"], 1) << summary.dump(2);  // not redone
  EXPECT_EQ(summary["failed"], 1) << summary.dump(2);
  for (const auto& c : summary["captures"]) {
    if (c["name"] == "person_00008") {
      EXPECT_EQ(c["status"], "failed");
      EXPECT_EQ(c["attempts"], 2);  // retried once
      EXPECT_NE(c["error"].get<std::string>().find("cam02.png"),
                std::string::npos)
          << c.dump();
    } else {
      EXPECT_EQ(c["status"], "done") << c.dump();
      EXPECT_TRUE(c.contains("chamfer_mm")) << c.dump();
    }
  }
  // The batch's page: every capture, the failure's reason, the done
  // frames' meshes for the player.
  const std::string page = ReadFile(dir / "out" / "report.html");
  EXPECT_NE(page.find("person_00008"), std::string::npos);
  EXPECT_NE(page.find("cam02.png"), std::string::npos);
  EXPECT_NE(page.find("report/frame_00000.js"), std::string::npos);
  EXPECT_EQ(page.find("report/frame_00001.js"), std::string::npos);  // failed
  // Each job is the reconstruct one runs alone: the same mesh, byte for
  // byte.
  ASSERT_EQ(RunCli("-q reconstruct " + (set / "person_00009").string() +
                   " -o " + (dir / "alone").string() +
                   " --method coarse --coarse-method hull --no-report "
                   "--eval-samples 5000")
                .exit_code,
            0);
  EXPECT_EQ(ReadFile(dir / "alone" / "mesh.ply"),
            ReadFile(dir / "out" / "person_00009" / "mesh.ply"));
  ExpectCleanFailure(RunCli("reconstruct-batch " + set.string() + " -o " +
                            (dir / "out2").string() + " --stepz 3"),
                     "--stepz");
  fs::remove_all(dir);
}

TEST(Cli, ExportColmapRoundTrips) {
  const fs::path dir = TestDir("export");
  const Rig rig = SmallRig();
  WriteCamerasJson(rig, dir / "capture" / "cameras.json");
  const Result r =
      RunCli("export --format colmap " + (dir / "capture").string() + " -o " +
             (dir / "colmap").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const ColmapModel model = ReadColmapText(dir / "colmap");
  ASSERT_EQ(model.rig.cameras.size(), rig.cameras.size());
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    EXPECT_LT((model.rig.cameras[i].K - rig.cameras[i].K).norm(), 1e-9);
    EXPECT_LT((model.rig.cameras[i].R - rig.cameras[i].R).norm(), 1e-9);
    EXPECT_LT((model.rig.cameras[i].t - rig.cameras[i].t).norm(), 1e-9);
  }
}

// texture on a small generated capture with a held-out camera: the files,
// eval-texture on the held-out view, and clean failures that write nothing.
TEST(Cli, TextureWritesObjAndGlbAndFailsCleanly) {
  const fs::path dir = TestDir("texture");
  const fs::path cap = dir / "capture";
  ASSERT_EQ(RunCli("-q synth --seed 4 --views 4 --resolution 128 "
                   "--subdivisions 1 --extra-angles 30 -o " +
                   cap.string())
                .exit_code,
            0);
  const std::string mesh = (cap / "gt" / "mesh.ply").string();
  Result r = RunCli("texture " + cap.string() + " " + mesh + " -o " +
                    (dir / "out").string() +
                    " --exclude-views extra30 --texture-faces 20000");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("from 4 views"), std::string::npos) << r.output;
  for (const char* f :
       {"mesh_textured.obj", "mesh_textured.mtl", "mesh_textured_texture.png",
        "mesh.glb", "texture.json"})
    EXPECT_TRUE(fs::exists(dir / "out" / f)) << f;
  const auto summary =
      nlohmann::json::parse(ReadFile(dir / "out" / "texture.json"));
  EXPECT_LE(summary["faces"].get<int>(), 20000);
  EXPECT_EQ(summary["views"].size(), 4u);
  // A mesh beside a refined rig (a reconstruct output) textured without
  // --cameras: a warning names the rig and the option.
  const fs::path recon = dir / "recon";
  fs::create_directories(recon);
  fs::copy_file(mesh, recon / "mesh.ply");
  fs::copy_file(cap / "cameras.json", recon / "cameras_refined.json");
  r = RunCli("texture " + cap.string() + " " + (recon / "mesh.ply").string() +
             " -o " + (dir / "beside").string() + " --texture-faces 2000");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("pass --cameras " +
                          (recon / "cameras_refined.json").string()),
            std::string::npos)
      << r.output;

  r = RunCli("eval-texture " + cap.string() + " " +
             (dir / "out" / "mesh_textured.obj").string() +
             " --views extra30 --json " + (dir / "eval.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto eval = nlohmann::json::parse(ReadFile(dir / "eval.json"));
  // Measured 29.0 dB at 128^2 (the GT mesh decimated to 20 k faces).
  EXPECT_GT(eval[0]["psnr_db"].get<double>(), 25.0) << r.output;
  // Two meshes of one stem: the renders are named by position. A bad second
  // mesh fails before any render is written.
  const std::string textured = (dir / "out" / "mesh_textured.obj").string();
  r = RunCli("eval-texture " + cap.string() + " " + textured + " " + textured +
             " --views extra30 --renders " + (dir / "renders").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "renders" / "0_mesh_textured_extra30.png"));
  EXPECT_TRUE(fs::exists(dir / "renders" / "1_mesh_textured_extra30.png"));
  ExpectCleanFailure(
      RunCli("eval-texture " + cap.string() + " " + textured + " " +
             (dir / "nope.ply").string() + " --views extra30 --renders " +
             (dir / "renders_bad").string()),
      "nope.ply");
  EXPECT_FALSE(fs::exists(dir / "renders_bad" / "0_mesh_textured_extra30.png"));

  auto expect_nothing_written = [](const fs::path& out) {
    EXPECT_FALSE(fs::exists(out / "mesh.glb")) << out;
    EXPECT_FALSE(fs::exists(out / "mesh_textured.obj")) << out;
    EXPECT_FALSE(fs::exists(out / "mesh_textured_texture.png")) << out;
  };
  ExpectCleanFailure(RunCli("texture " + cap.string() + " " + mesh + " -o " +
                            (dir / "small").string() + " --atlas 16"),
                     "do not fit a 16x16 atlas");
  expect_nothing_written(dir / "small");
  ExpectCleanFailure(RunCli("texture " + cap.string() + " " + mesh + " -o " +
                            (dir / "bad_view").string() + " --views cam09"),
                     "no camera named 'cam09'");
  const fs::path far = dir / "far.ply";
  WriteMesh(far, MakeIcosphere(2, 0.3, Eigen::Vector3d(0, 0, 80)));
  ExpectCleanFailure(RunCli("texture " + cap.string() + " " + far.string() +
                            " -o " + (dir / "far").string()),
                     "none of the mesh's 320 faces");
  expect_nothing_written(dir / "far");
  fs::remove(cap / "images" / "cam02.png");
  ExpectCleanFailure(RunCli("texture " + cap.string() + " " + mesh + " -o " +
                            (dir / "missing").string()),
                     "camera cam02 has no image");
  expect_nothing_written(dir / "missing");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace diffustereo
