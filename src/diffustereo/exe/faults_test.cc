// Faults a long run meets: a stop signal mid-stage, a run killed outright, an
// output directory it cannot write, a full disk, corrupt images and a
// truncated model. Each must end with one clear message, no half-written
// output, and a re-run that finishes the work.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <map>
#include <opencv2/imgcodecs.hpp>

#include "diffustereo/exe/cli_test_util.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// Files WriteFileAtomic left behind (".<stem>.tmp.<pid>.<n><ext>").
std::vector<fs::path> TempFiles(const fs::path& dir) {
  std::vector<fs::path> found;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp.") != std::string::npos)
      found.push_back(e.path());
  return found;
}

// Finished files in `dir` (not the temp files of a write in progress).
int CountFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir, ec))
    n += e.is_regular_file() && e.path().filename().string()[0] != '.';
  return n;
}

class Faults : public ::testing::Test {
 protected:
  // One small generated capture (with ground truth) for every test.
  static void SetUpTestSuite() {
    root_ = new fs::path(TestDir("faults"));
    // 8 views, 45 degrees apart: every view has stereo partners (6 would
    // have none, and the stereo stage would have nothing to interrupt).
    const CliResult r =
        RunCli("synth -q -o " + Capture().string() +
               " --resolution 128 --views 8 --supersample 1 --subdivisions 1");
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
  }
  static fs::path Capture() { return *root_ / "capture"; }
  static fs::path TrainCapture() { return *root_ / "train_capture"; }
  static fs::path Root() { return *root_; }
  // A copy of the capture that a test may break.
  static fs::path CopyCapture(const std::string& name) {
    const fs::path copy = Root() / name;
    fs::remove_all(copy);
    fs::copy(Capture(), copy, fs::copy_options::recursive);
    return copy;
  }

 private:
  static fs::path* root_;
};
fs::path* Faults::root_ = nullptr;

TEST_F(Faults, SigtermMidStereoKeepsFinishedViewsAndTheRerunResumes) {
  const fs::path out = Root() / "sigterm";
  const fs::path views = out / "work" / "stereo" / "diffusion" / "views";
  int finished = 0;
  {
    CliProcess run("reconstruct " + Capture().string() + " -o " + out.string() +
                   " --method diffusion --steps 3 --no-report"
                   " --eval-samples 20000");
    // Stop once the first view is finished, in the middle of the stage.
    ASSERT_TRUE(run.WaitFor([&] { return CountFiles(views) >= 1; }, 120))
        << run.Output();
    run.Signal(SIGTERM);
    const CliResult r = run.Wait();
    EXPECT_EQ(r.exit_code, 128 + SIGTERM) << r.output;
    EXPECT_TRUE(Contains(r.output, "interrupted")) << r.output;
    EXPECT_TRUE(Contains(r.output, "Run the same command again")) << r.output;
    finished = CountFiles(views);
  }
  EXPECT_GE(finished, 1);
  EXPECT_LT(finished, 8) << "the stage finished before the signal";
  EXPECT_TRUE(TempFiles(out).empty());
  // The stage is not marked done, and later stages did not run.
  EXPECT_FALSE(
      fs::exists(out / "work" / "stereo" / "diffusion" / "stereo.json"));
  EXPECT_FALSE(fs::exists(out / "mesh.ply"));
  // Every depth map present is whole.
  const fs::path depth_dir = out / "work" / "stereo" / "diffusion" / "depth";
  std::map<std::string, std::string> kept;
  for (const auto& e : fs::directory_iterator(depth_dir)) {
    const cv::Mat depth = cv::imread(e.path().string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(depth.rows, 128) << e.path();
    kept[e.path().filename().string()] = ReadFile(e.path());
  }
  EXPECT_GE(kept.size(), static_cast<size_t>(finished));

  // A run killed outright (SIGKILL) leaves temp files; the next run removes
  // them. Simulate one from a process that no longer exists.
  const fs::path stale = depth_dir / ".cam05.tmp.4194999.0.tiff";
  WriteFileAtomic(stale, std::string("partial"));

  const CliResult again =
      RunCli("reconstruct " + Capture().string() + " -o " + out.string() +
             " --method diffusion --steps 3 --no-report --eval-samples 20000");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_TRUE(Contains(again.output, "kept from the earlier run"))
      << again.output;
  EXPECT_TRUE(Contains(again.output, "removed 1 temp file")) << again.output;
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(out / "mesh.ply"));
  EXPECT_EQ(CountFiles(views), 8);
  // The views finished before the signal were kept as they were.
  for (const auto& [name, bytes] : kept)
    if (fs::exists(views / (fs::path(name).stem().string() + ".json")))
      EXPECT_EQ(ReadFile(depth_dir / name), bytes) << name;
}

TEST_F(Faults, SigintDuringTrainingSavesACheckpointThatResumes) {
  // Training needs pairs 20-50 degrees apart: 8 views.
  const CliResult t =
      RunCli("synth -q -o " + TrainCapture().string() +
             " --resolution 192 --views 8 --supersample 1 --subdivisions 1");
  ASSERT_EQ(t.exit_code, 0) << t.output;
  const fs::path model = Root() / "train" / "m.dsm";
  {
    CliProcess run(
        "train --data " + TrainCapture().string() + " -o " + model.string() +
        " --steps 100000 --pool 1 --batch 1 --patch 32 --base-channels 4");
    ASSERT_TRUE(
        run.WaitFor([&] { return Contains(run.Output(), "step 20/"); }, 180))
        << run.Output();
    run.Signal(SIGINT);
    const CliResult r = run.Wait();
    EXPECT_EQ(r.exit_code, 128 + SIGINT) << r.output;
    EXPECT_TRUE(Contains(r.output, "checkpoint saved at step")) << r.output;
  }
  EXPECT_TRUE(TempFiles(model.parent_path()).empty());
  ASSERT_TRUE(fs::exists(model));
  const CliResult resumed = RunCli(
      "train --data " + TrainCapture().string() + " -o " + model.string() +
      " --steps 22 --pool 1 --batch 1 --patch 32 --base-channels 4 --resume");
  // Resumed at the saved step (>= 20), so at most a few steps remain.
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_TRUE(Contains(resumed.output, "resuming")) << resumed.output;
  EXPECT_FALSE(
      Contains(resumed.output, "resuming " + model.string() + " at step 0"))
      << resumed.output;
}

// Two ranks of `train` on localhost (Gloo over TCP), as srun would start them.
TEST_F(Faults, TwoRankTrainingResumesAndADeadRankStopsTheOther) {
  const fs::path data = Root() / "dist_capture";
  const CliResult t =
      RunCli("synth -q -o " + data.string() +
             " --resolution 160 --views 8 --supersample 1 --subdivisions 1");
  ASSERT_EQ(t.exit_code, 0) << t.output;
  const fs::path model = Root() / "dist" / "m.dsm";
  const int port = 23000 + getpid() % 9000;
  auto rank = [&](int r, int steps, const std::string& extra) {
    return "train --data " + data.string() + " -o " + model.string() +
           " --steps " + std::to_string(steps) +
           " --pool 1 --batch 1 --patch 32 --base-channels 4 --coarse hull"
           " --checkpoint-every 10 --threads 1 --world-size 2 --rank " +
           std::to_string(r) + " --master-port " + std::to_string(port) +
           " --dist-timeout 30 " + extra;
  };
  {
    CliProcess r0(rank(0, 20, "")), r1(rank(1, 20, ""));
    const CliResult a = r0.Wait(), b = r1.Wait();
    ASSERT_EQ(a.exit_code, 0) << a.output;
    ASSERT_EQ(b.exit_code, 0) << b.output;
    EXPECT_TRUE(Contains(a.output, "step 20/20")) << a.output;
    EXPECT_FALSE(Contains(b.output, "step 20/20"))
        << b.output;  // rank 0 reports
  }
  ASSERT_TRUE(fs::exists(model));
  {
    CliProcess r0(rank(0, 30, "--resume")), r1(rank(1, 30, "--resume"));
    const CliResult a = r0.Wait(), b = r1.Wait();
    ASSERT_EQ(a.exit_code, 0) << a.output;
    ASSERT_EQ(b.exit_code, 0) << b.output;
    EXPECT_TRUE(
        Contains(a.output, "resuming " + model.string() + " at step 20"))
        << a.output;
    EXPECT_TRUE(Contains(a.output, model.string() + ": 30 steps")) << a.output;
  }
  // Rank 1 dies mid-run: rank 0 stops with the reason, not a hang.
  CliProcess r0(rank(0, 100000, "--resume")), r1(rank(1, 100000, "--resume"));
  ASSERT_TRUE(
      r0.WaitFor([&] { return Contains(r0.Output(), "step 40/"); }, 120))
      << r0.Output();
  r1.Signal(SIGKILL);
  r1.Wait();
  const auto start = std::chrono::steady_clock::now();
  const CliResult a = r0.Wait();
  EXPECT_EQ(a.exit_code, 1) << a.output;
  EXPECT_TRUE(Contains(a.output, "another rank died")) << a.output;
  EXPECT_LT(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count(),
      60);
  // Its checkpoints stay usable.
  const CliResult resumed =
      RunCli("train --data " + data.string() + " -o " + model.string() +
             " --steps 45 --pool 1 --batch 1 --patch 32 --base-channels 4"
             " --coarse hull --threads 1 --resume");
  EXPECT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_TRUE(Contains(resumed.output, "resuming")) << resumed.output;
}

TEST_F(Faults, UnwritableOutputFailsBeforeAnyWork) {
  // A file where the output directory should be.
  const fs::path file = Root() / "a_file";
  WriteFileAtomic(file, std::string("x"));
  CliResult r = RunCli("reconstruct " + Capture().string() + " -o " +
                       (file / "out").string() + " --method coarse");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, (file / "out").string())) << r.output;
  EXPECT_TRUE(Contains(r.output, "cannot create the output directory"))
      << r.output;
  EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;

  // A directory without write permission (as an unprivileged user when the
  // tests run as root, who may write anywhere).
  const fs::path locked = Root() / "locked";
  fs::create_directories(locked);
  fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec |
                              fs::perms::group_read | fs::perms::group_exec |
                              fs::perms::others_read | fs::perms::others_exec);
  const bool root = geteuid() == 0;
  r = RunCli("reconstruct " + Capture().string() + " -o " + locked.string() +
                 " --method coarse",
             [root] {
               if (root && (setgid(65534) != 0 || setuid(65534) != 0))
                 _exit(126);
             });
  fs::permissions(locked, fs::perms::owner_all);
  if (r.exit_code == 126 || r.exit_code == 127)
    GTEST_SKIP() << "cannot run the CLI as an unprivileged user: " << r.output;
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, locked.string())) << r.output;
  EXPECT_TRUE(Contains(r.output, "Permission denied")) << r.output;
  EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;
}

TEST_F(Faults, FullDiskFailsCleanlyAndLeavesNoPartialFile) {
  // A file-size limit stands in for a full disk: writes past it fail (EFBIG)
  // the way they fail with ENOSPC.
  const fs::path out = Root() / "full";
  const rlim_t limit = 256 << 10;
  const CliResult r = RunCli("reconstruct " + Capture().string() + " -o " +
                                 out.string() + " --method coarse --no-report",
                             [limit] {
                               const rlimit l{limit, limit};
                               setrlimit(RLIMIT_FSIZE, &l);
                             });
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: " + out.string())) << r.output;
  EXPECT_TRUE(Contains(r.output, "File too large")) << r.output;
  EXPECT_TRUE(TempFiles(out).empty());
  // No output was cut at the limit.
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file()) EXPECT_LT(e.file_size(), limit) << e.path();
  EXPECT_FALSE(fs::exists(out / "mesh.ply"));
  // (Resuming after a stop is the SIGTERM test's part.)
}

TEST_F(Faults, CorruptImagesAreNamed) {
  const fs::path capture = CopyCapture("corrupt");
  const fs::path png = capture / "images" / "cam02.png";
  const std::string bytes = ReadFile(png);
  struct Case {
    std::string what;
    fs::path path;
    std::string data;
  };
  // A JPEG cut short decodes with grey rows unless refused.
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", cv::imread(png.string()), jpeg);
  const std::vector<Case> cases = {
      {"truncated PNG", png, bytes.substr(0, bytes.size() / 2)},
      {"garbage", png, std::string(4096, '\x5a')},
      {"empty", png, std::string()},
      {"truncated JPEG", capture / "images" / "cam02.jpg",
       std::string(jpeg.begin(), jpeg.begin() + jpeg.size() * 2 / 3)}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    fs::remove(png);
    fs::remove(capture / "images" / "cam02.jpg");
    WriteFileAtomic(c.path, c.data);
    const CliResult r = RunCli("reconstruct " + capture.string() + " -o " +
                               (Root() / "corrupt_out").string() +
                               " --method coarse --no-report --force");
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_TRUE(Contains(r.output, "error: " + c.path.string())) << r.output;
    EXPECT_TRUE(Contains(r.output, "cannot decode")) << r.output;
    // Refused before any work.
    EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;
  }
}

TEST_F(Faults, TruncatedOrWrongModelFailsBeforeAnyWork) {
  const std::string bytes =
      ReadFile(fs::path(DIFFUSTEREO_TEST_MODELS_DIR) / "diffusion.dsm");
  const fs::path cut = Root() / "cut.dsm";
  WriteFileAtomic(cut, bytes.substr(0, bytes.size() / 2));
  CliResult r = RunCli("reconstruct " + Capture().string() + " -o " +
                       (Root() / "cut_out").string() +
                       " --method diffusion --model " + cut.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "error: " + cut.string())) << r.output;
  EXPECT_TRUE(Contains(r.output, "truncated")) << r.output;
  EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;
  // A whole model of the other method.
  r = RunCli("reconstruct " + Capture().string() + " -o " +
             (Root() / "cut_out").string() + " --method diffusion --model " +
             (fs::path(DIFFUSTEREO_TEST_MODELS_DIR) / "nodiff.dsm").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "a 'nodiff' model")) << r.output;
  EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;
  // A model for a method that uses none.
  r = RunCli(
      "reconstruct " + Capture().string() + " -o " +
      (Root() / "cut_out").string() + " --method classical --model " +
      (fs::path(DIFFUSTEREO_TEST_MODELS_DIR) / "diffusion.dsm").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "uses no model")) << r.output;
  EXPECT_FALSE(Contains(r.output, "[1/3]")) << r.output;
}

}  // namespace
}  // namespace diffustereo
