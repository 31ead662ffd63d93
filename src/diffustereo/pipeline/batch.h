// reconstruct-batch: `reconstruct` over every capture of a folder (a
// sequence SEQ/<frame>/ or any set of captures), each as its own process
// running the same command one would run alone, J at a time on this
// machine. Resumable (finished captures are skipped), failed captures are
// retried and reported, and one bad capture never stops the others.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace diffustereo {

// Slurm: one sbatch array over the captures still to do.
struct SlurmOptions {
  bool enabled = false;
  std::string partition, time, mem;  // --partition, --time, --mem ("": none)
  int cpus_per_task = 2;             // --cpus-per-task, OMP_NUM_THREADS
  int throttle = 0;                  // --array=...%throttle (0: none)
  bool no_wait = false;              // submit, print the job id, return
  double poll_s = 2;                 // squeue interval
};

struct BatchOptions {
  std::filesystem::path source;  // holds one capture per subfolder
  std::filesystem::path output;  // OUT/<capture>/ is that reconstruct's OUT
  int jobs = 1;                  // captures at a time
  int retries = 1;               // more attempts for a failed capture
  int threads_per_job = 0;       // 0: the cores split between the jobs
  // Passed to every `reconstruct CAPTURE -o OUT/<capture>` after its own
  // arguments (e.g. --steps 5 --no-report).
  std::vector<std::string> reconstruct_args;
  std::filesystem::path executable;  // the CLI; "" = this process's binary
  SlurmOptions slurm;                // instead of --local
  bool report = true;  // OUT/report.html: table, charts, playing 3D view
  void Check() const;
};

struct BatchCapture {
  std::string name;
  std::filesystem::path capture, output, log;
  std::string status = "pending";  // done | failed | pending | interrupted
  bool skipped = false;            // done by an earlier run
  int attempts = 0;
  double seconds = 0;  // of the last attempt
  std::string error;   // a failed capture's last error line
  std::optional<double> chamfer_mm, coarse_chamfer_mm;  // with ground truth
};

struct BatchSummary {
  std::vector<BatchCapture> captures;
  int done = 0, failed = 0, skipped = 0;
  double wall_s = 0;
  int jobs = 1;
  std::string slurm_job;  // the array's job id (Slurm)
};

// The subfolders of `source` with a cameras.json, in natural order (frame
// 2 before frame 10). Throws Error if there is none.
std::vector<std::filesystem::path> FindCaptures(
    const std::filesystem::path& source);

// Runs the batch (locally, or as a Slurm array that it submits and follows
// with squeue, collecting a job submitted earlier with --no-wait); writes
// OUT/summary.json after every finished capture and
// at the end, OUT/logs/<capture>.log per capture. On SIGINT / SIGTERM the
// running reconstructs are asked to stop (they keep what they finished),
// the summary is written and Interrupted is thrown.
BatchSummary RunBatch(const BatchOptions& options);

}  // namespace diffustereo
