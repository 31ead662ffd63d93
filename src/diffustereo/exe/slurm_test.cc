// reconstruct-batch --slurm on a real one-node Slurm (scripts/slurm_local.sh:
// munged, slurmctld, slurmd from Debian's slurm-wlm), nothing mocked: a
// 4-frame sequence as an array job, one task cancelled midway, one frame
// with a corrupt image.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "diffustereo/exe/cli_test_util.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

class Slurm : public ::testing::Test {
 protected:
  void SetUp() override {
    if (::geteuid() != 0 || !fs::exists("/usr/sbin/slurmctld") ||
        !fs::exists("/usr/sbin/munged"))
      GTEST_SKIP() << "needs root and slurm-wlm + munge (scripts/setup.sh)";
    dir_ = TestDir("slurm");
    const std::string script =
        std::string(DIFFUSTEREO_SOURCE_DIR) + "/scripts/slurm_local.sh";
    started_ = true;  // stop what did come up even if the start fails
    ASSERT_EQ(std::system(("bash " + script + " start " +
                           (dir_ / "cluster").string() + " >/dev/null")
                              .c_str()),
              0);
    ::setenv("SLURM_CONF", (dir_ / "cluster" / "slurm.conf").c_str(), 1);
  }
  void TearDown() override {
    if (!started_) return;
    const std::string script =
        std::string(DIFFUSTEREO_SOURCE_DIR) + "/scripts/slurm_local.sh";
    std::system(
        ("bash " + script + " stop " + (dir_ / "cluster").string()).c_str());
    ::unsetenv("SLURM_CONF");
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path dir_;
  bool started_ = false;
};

nlohmann::json Summary(const fs::path& out) {
  return nlohmann::json::parse(ReadFile(out / "summary.json"));
}

const nlohmann::json& Capture(const nlohmann::json& summary,
                              const std::string& name) {
  for (const auto& c : summary["captures"])
    if (c["name"] == name) return c;
  static const nlohmann::json none;
  ADD_FAILURE() << "no capture " << name;
  return none;
}

TEST_F(Slurm, ArrayJobResumesAfterACancelledTaskAndABadFrameFailsAlone) {
  const fs::path seq = dir_ / "seq", out = dir_ / "out";
  ASSERT_EQ(RunCli("-q synth-sequence --frames 4 --keyframe-every 2 --seed 3 "
                   "--views 6 --resolution 128 --subdivisions 1 -o " +
                   seq.string())
                .exit_code,
            0);
  std::ofstream(seq / "0003" / "images" / "cam01.png") << "not a png";
  const std::string reconstruct_args =
      " --method coarse --coarse-method hull --no-report --eval-samples 5000";
  const std::string batch = "reconstruct-batch " + seq.string() + " -o " +
                            out.string() +
                            " --slurm --cpus-per-task 1 --throttle 1 "
                            "--retries 0" +
                            reconstruct_args;
  {
    CliProcess run(batch);
    // Frame 0 finished and frame 1's task started: cancel that task.
    ASSERT_TRUE(run.WaitFor(
        [&] {
          return fs::exists(out / "0000" / "batch.json") &&
                 fs::exists(out / "logs" / "0001.log");
        },
        300))
        << run.Output();
    const auto job = nlohmann::json::parse(ReadFile(out / "slurm/job.json"));
    ASSERT_EQ(
        std::system(
            ("scancel " + job["job_id"].get<std::string>() + "_1").c_str()),
        0);
    const CliResult r = run.Wait();
    EXPECT_EQ(r.exit_code, 1) << r.output;  // two frames failed
  }
  nlohmann::json s = Summary(out);
  EXPECT_EQ(Capture(s, "0000")["status"], "done") << s.dump(2);
  EXPECT_EQ(Capture(s, "0001")["status"], "failed") << s.dump(2);
  EXPECT_EQ(Capture(s, "0002")["status"], "done") << s.dump(2);
  EXPECT_EQ(Capture(s, "0003")["status"], "failed") << s.dump(2);
  EXPECT_NE(Capture(s, "0003")["error"].get<std::string>().find("cam01.png"),
            std::string::npos)
      << s.dump(2);
  const std::string frame0 = ReadFile(out / "0000" / "mesh.ply");

  // Again: only what is missing runs.
  const CliResult again = RunCli(batch);
  EXPECT_EQ(again.exit_code, 1) << again.output;  // frame 3 stays broken
  s = Summary(out);
  EXPECT_EQ(s["skipped"], 2) << s.dump(2);
  EXPECT_EQ(s["done"], 3) << s.dump(2);
  EXPECT_EQ(Capture(s, "0001")["status"], "done") << s.dump(2);
  EXPECT_TRUE(Capture(s, "0001").contains("chamfer_mm")) << s.dump(2);
  EXPECT_EQ(ReadFile(out / "0000" / "mesh.ply"), frame0);

  // Each task is the reconstruct one runs alone: the same mesh.
  ASSERT_EQ(RunCli("-q reconstruct " + (seq / "0001").string() + " -o " +
                   (dir_ / "alone").string() + reconstruct_args)
                .exit_code,
            0);
  EXPECT_EQ(ReadFile(dir_ / "alone" / "mesh.ply"),
            ReadFile(out / "0001" / "mesh.ply"));
}

}  // namespace
}  // namespace diffustereo
