// reconstruct-batch: reconstruct over a folder of captures.
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/pipeline/batch.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

namespace {

// reconstruct's own parser on the arguments passed on, so that a typo fails
// once, now, not in every job.
void CheckReconstructArgs(const std::vector<std::string>& args) {
  CLI::App scratch;
  ReconstructCliOptions o;
  scratch.add_option("capture", o.capture)->required();
  scratch.add_option("-o,--output", o.out)->required();
  AddReconstructOptions(&scratch, o);
  std::vector<std::string> reversed = {"CAPTURE", "-o", "OUT"};
  reversed.insert(reversed.end(), args.begin(), args.end());
  std::reverse(reversed.begin(), reversed.end());
  try {
    scratch.parse(reversed);
    o.Finish();
    o.reconstruct.Check();
  } catch (const CLI::ParseError& e) {
    Fail("reconstruct-batch: the reconstruct options do not parse: {}",
         e.what());
  }
}

}  // namespace

void RegisterReconstructBatchCommand(CLI::App& app) {
  auto o = std::make_shared<BatchOptions>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct-batch",
      "reconstruct every capture of a folder (a sequence SEQ/<frame>/ or a "
      "set of captures), J at a time; resumable. Options after SRC that are "
      "not listed here go to every reconstruct");
  cmd->add_option("source", o->source, "Folder of captures")->required();
  cmd->add_option("-o,--output", o->output,
                  "Output: OUT/<capture>/, OUT/logs/, OUT/summary.json")
      ->required();
  cmd->add_option("--local", o->jobs, "Captures at a time on this machine")
      ->capture_default_str();
  cmd->add_option("--retries", o->retries,
                  "More attempts for a capture that failed")
      ->capture_default_str();
  cmd->add_option("--threads-per-job", o->threads_per_job,
                  "Threads of each reconstruct (0: the cores split between "
                  "the jobs)")
      ->capture_default_str();
  cmd->add_flag("--slurm", o->slurm.enabled,
                "Submit one sbatch array and follow it (squeue)");
  cmd->add_option("--partition", o->slurm.partition, "Slurm partition");
  cmd->add_option("--time", o->slurm.time, "Slurm time limit per capture");
  cmd->add_option("--mem", o->slurm.mem, "Slurm memory per capture (e.g. 4G)");
  cmd->add_option("--cpus-per-task", o->slurm.cpus_per_task,
                  "Slurm CPUs per capture")
      ->capture_default_str();
  cmd->add_option("--throttle", o->slurm.throttle,
                  "At most this many captures at once (--array=...%N)");
  cmd->add_flag("--no-wait", o->slurm.no_wait,
                "Submit, print the job id and return; run again to collect");
  cmd->add_flag("!--no-batch-report", o->report,
                "No OUT/report.html (per-frame table, charts, a 3D view that "
                "plays the meshes)");
  cmd->allow_extras();
  cmd->fallthrough(false);  // unknown options are reconstruct's, not the app's
  cmd->callback([o, cmd] {
    o->reconstruct_args = cmd->remaining();
    CheckReconstructArgs(o->reconstruct_args);
    const BatchSummary s = RunBatch(*o);
    if (o->slurm.no_wait) {
      std::cout << fmt::format(
          "submitted Slurm job {}; run the same command without --no-wait "
          "to follow and collect it\n",
          s.slurm_job);
      return;
    }
    std::cout << fmt::format(
        "\n{} captures: {} done ({} earlier), {} failed, {:.0f} s\n",
        s.captures.size(), s.done, s.skipped, s.failed, s.wall_s);
    for (const BatchCapture& c : s.captures)
      if (c.status == "failed")
        std::cout << fmt::format("  failed: {}: {} (log: {})\n", c.name,
                                 c.error, c.log.string());
    std::cout << fmt::format("summary: {}\n",
                             (o->output / "summary.json").string());
    if (s.failed > 0)
      Fail("{} of {} captures failed", s.failed, s.captures.size());
  });
}

}  // namespace diffustereo
