#include "diffustereo/pipeline/batch.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <deque>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "diffustereo/pipeline/sequence_report.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void BatchOptions::Check() const {
  if (jobs < 1 || jobs > 256)
    Fail("reconstruct-batch: --local must be within 1..256, got {}", jobs);
  if (retries < 0 || retries > 20)
    Fail("reconstruct-batch: --retries must be within 0..20, got {}", retries);
  if (threads_per_job < 0)
    Fail("reconstruct-batch: --threads-per-job must be >= 0");
  if (slurm.enabled &&
      (slurm.cpus_per_task < 1 || slurm.throttle < 0 || !(slurm.poll_s > 0)))
    Fail("reconstruct-batch: --cpus-per-task must be >= 1, --throttle >= 0");
  std::error_code ec;
  if (!fs::is_directory(source, ec))
    Fail("{}: source directory not found", source.string());
  if (fs::equivalent(source, output, ec))
    Fail("reconstruct-batch: the output must not be the source directory");
}

namespace {

using Clock = std::chrono::steady_clock;

fs::path SelfExecutable() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) Fail("reconstruct-batch: cannot find its own executable");
  return self;
}

// OUT/<capture>/batch.json marks a capture done by an earlier run.
bool DoneEarlier(const BatchCapture& c) {
  const fs::path marker = c.output / "batch.json";
  if (!fs::exists(marker) || !fs::exists(c.output / "mesh.ply")) return false;
  const auto j = nlohmann::json::parse(ReadFile(marker), nullptr, false);
  return !j.is_discarded() && j.value("status", "") == "done";
}

// The last "error: ..." line of a log, or its last line.
std::string LastError(const fs::path& log) {
  std::error_code ec;
  if (!fs::exists(log, ec)) return "no log";
  const std::string text = ReadFile(log);
  std::string last, last_error;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(start, end - start);
    // A progress line rewritten in place keeps only its last state.
    if (const size_t cr = line.rfind('\r'); cr != std::string::npos)
      line = line.substr(cr + 1);
    if (!line.empty()) last = line;
    if (line.rfind("error: ", 0) == 0) last_error = line.substr(7);
    start = end + 1;
  }
  return last_error.empty() ? last : last_error;
}

void ReadMetrics(BatchCapture& c) {
  const fs::path metrics = c.output / "metrics.json";
  if (!fs::exists(metrics)) return;
  const auto j = nlohmann::json::parse(ReadFile(metrics), nullptr, false);
  if (j.is_discarded()) return;
  if (j.contains("mesh")) c.chamfer_mm = j["mesh"].value("chamfer_mm", 0.0);
  if (j.contains("coarse"))
    c.coarse_chamfer_mm = j["coarse"].value("chamfer_mm", 0.0);
}

nlohmann::json SummaryJson(const BatchSummary& s) {
  nlohmann::json j;
  j["jobs"] = s.jobs;
  if (!s.slurm_job.empty()) j["slurm_job"] = s.slurm_job;
  j["done"] = s.done;
  j["failed"] = s.failed;
  j["skipped"] = s.skipped;
  j["wall_s"] = s.wall_s;
  const int ran = s.done - s.skipped;
  j["captures_per_minute"] = s.wall_s > 0 ? 60.0 * ran / s.wall_s : 0.0;
  j["captures"] = nlohmann::json::array();
  for (const BatchCapture& c : s.captures) {
    nlohmann::json e = {{"name", c.name},
                        {"capture", c.capture.string()},
                        {"output", c.output.string()},
                        {"log", c.log.string()},
                        {"status", c.status},
                        {"skipped", c.skipped},
                        {"attempts", c.attempts},
                        {"seconds", c.seconds}};
    if (!c.error.empty()) e["error"] = c.error;
    if (c.chamfer_mm) e["chamfer_mm"] = *c.chamfer_mm;
    if (c.coarse_chamfer_mm) e["coarse_chamfer_mm"] = *c.coarse_chamfer_mm;
    j["captures"].push_back(e);
  }
  return j;
}

void SaveSummary(const BatchSummary& s, const fs::path& out) {
  WriteFileAtomic(out / "summary.json", SummaryJson(s).dump(2) + "\n");
}

// One child process: `exe reconstruct CAPTURE -o OUT args...`, output to
// the log, OMP_NUM_THREADS set to its share of the cores.
pid_t Spawn(const fs::path& exe, const BatchCapture& c,
            const std::vector<std::string>& extra, int threads, int attempt) {
  std::vector<std::string> args = {exe.string(), "reconstruct",
                                   c.capture.string(), "-o", c.output.string()};
  args.insert(args.end(), extra.begin(), extra.end());
  const std::string header = fmt::format("== attempt {}:", attempt);
  fs::create_directories(c.log.parent_path());
  const int fd = ::open(c.log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd < 0) Fail("{}: cannot open the log", c.log.string());
  std::string line = header;
  for (const std::string& a : args) line += " " + a;
  line += "\n";
  if (::write(fd, line.data(), line.size()) < 0) {
    ::close(fd);
    Fail("{}: cannot write the log", c.log.string());
  }
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // The environment with the job's thread count, built before fork: the
  // child only dup2s and execs.
  std::vector<std::string> env = {"OMP_NUM_THREADS=" + std::to_string(threads)};
  for (char** e = environ; *e; ++e)
    if (std::string(*e).rfind("OMP_NUM_THREADS=", 0) != 0) env.push_back(*e);
  std::vector<char*> envp;
  for (std::string& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fd);
    Fail("reconstruct-batch: fork failed");
  }
  if (pid == 0) {
    ::dup2(fd, STDOUT_FILENO);
    ::dup2(fd, STDERR_FILENO);
    ::close(fd);
    ::execve(argv[0], argv.data(), envp.data());
    _exit(127);
  }
  ::close(fd);
  return pid;
}

class LocalRunner {
 public:
  LocalRunner(const BatchOptions& options, BatchSummary& summary)
      : options_(options),
        summary_(summary),
        exe_(options.executable.empty() ? SelfExecutable()
                                        : options.executable),
        threads_(options.threads_per_job > 0
                     ? options.threads_per_job
                     : std::max(1, NumThreads() / options.jobs)) {}

  void Run() {
    for (size_t i = 0; i < summary_.captures.size(); ++i)
      if (summary_.captures[i].status == "pending") pending_.push_back(i);
    const auto start = Clock::now();
    while (!pending_.empty() || !running_.empty()) {
      if (InterruptRequested()) StopAll();
      while (!pending_.empty() &&
             static_cast<int>(running_.size()) < options_.jobs) {
        const size_t i = pending_.front();
        pending_.pop_front();
        BatchCapture& c = summary_.captures[i];
        ++c.attempts;
        running_[Spawn(exe_, c, options_.reconstruct_args, threads_,
                       c.attempts)] = {i, Clock::now()};
      }
      int status = 0;
      const pid_t pid = ::waitpid(-1, &status, WNOHANG);
      if (pid > 0 && running_.count(pid)) {
        Finished(pid, status);
        summary_.wall_s =
            std::chrono::duration<double>(Clock::now() - start).count();
        Save();
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      Progress(start);
    }
    summary_.wall_s =
        std::chrono::duration<double>(Clock::now() - start).count();
  }

  void Save() const { SaveSummary(summary_, options_.output); }

 private:
  void Finished(pid_t pid, int status) {
    const auto [i, started] = running_[pid];
    running_.erase(pid);
    BatchCapture& c = summary_.captures[i];
    c.seconds = std::chrono::duration<double>(Clock::now() - started).count();
    const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (ok) {
      c.status = "done";
      c.error.clear();
      ReadMetrics(c);
      WriteFileAtomic(c.output / "batch.json",
                      nlohmann::json({{"status", "done"},
                                      {"attempts", c.attempts},
                                      {"seconds", c.seconds}})
                              .dump(2) +
                          "\n");
      ++summary_.done;
      LogInfo("{}: done in {:.0f} s", c.name, c.seconds);
      return;
    }
    c.error = WIFSIGNALED(status)
                  ? fmt::format("killed by signal {}", WTERMSIG(status))
                  : LastError(c.log);
    if (c.attempts <= options_.retries) {
      LogWarning("{}: failed (attempt {}): {}; retrying", c.name, c.attempts,
                 c.error);
      pending_.push_back(i);
      return;
    }
    c.status = "failed";
    ++summary_.failed;
    LogWarning("{}: failed after {} attempt(s): {} (log: {})", c.name,
               c.attempts, c.error, c.log.string());
  }

  // Asks every running reconstruct to stop at its next safe point, waits,
  // saves the summary and stops the batch.
  [[noreturn]] void StopAll() {
    for (const auto& [pid, run] : running_) ::kill(pid, SIGTERM);
    for (const auto& [pid, run] : running_) {
      int status = 0;
      ::waitpid(pid, &status, 0);
      summary_.captures[run.first].status = "interrupted";
    }
    running_.clear();
    Save();
    throw Interrupted(InterruptSignal());
  }

  void Progress(Clock::time_point start) {
    const auto now = Clock::now();
    if (std::chrono::duration<double>(now - last_progress_).count() < 5.0)
      return;
    last_progress_ = now;
    const int finished = summary_.done + summary_.failed - summary_.skipped;
    const double elapsed = std::chrono::duration<double>(now - start).count();
    const int left = static_cast<int>(pending_.size() + running_.size());
    std::string eta;
    if (finished > 0)
      eta = fmt::format(", ETA {:.0f} s", elapsed / finished * left);
    LogInfo("batch: {} done, {} running, {} pending, {} failed{}",
            summary_.done, running_.size(), pending_.size(), summary_.failed,
            eta);
  }

  const BatchOptions& options_;
  BatchSummary& summary_;
  const fs::path exe_;
  const int threads_;
  std::deque<size_t> pending_;
  std::map<pid_t, std::pair<size_t, Clock::time_point>> running_;
  Clock::time_point last_progress_ = Clock::now();
};

// Output of a shell command (stdout), and its exit status.
std::pair<int, std::string> RunShell(const std::string& command) {
  std::string out;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return {-1, out};
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0)
    out.append(buffer, n);
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// Submits the captures `todo` as one array job and follows it to the end.
class SlurmRunner {
 public:
  SlurmRunner(const BatchOptions& options, BatchSummary& summary)
      : options_(options),
        summary_(summary),
        exe_(options.executable.empty() ? SelfExecutable()
                                        : options.executable),
        dir_(options.output / "slurm") {}

  void Run() {
    const auto start = Clock::now();
    std::string job = JobToCollect();
    for (int round = 0;; ++round) {
      if (job.empty()) {
        std::vector<size_t> todo;
        for (size_t i = 0; i < summary_.captures.size(); ++i)
          if (summary_.captures[i].status != "done") todo.push_back(i);
        if (todo.empty()) break;
        job = Submit(todo);
        if (options_.slurm.no_wait) {
          for (size_t i : todo) summary_.captures[i].status = "submitted";
          summary_.slurm_job = job;
          Save(start);
          return;
        }
      }
      summary_.slurm_job = job;
      Follow(job, start);
      Collect();
      job.clear();
      const bool retry = std::any_of(
          summary_.captures.begin(), summary_.captures.end(),
          [&](const BatchCapture& c) {
            return c.status == "failed" && c.attempts <= options_.retries;
          });
      if (!retry) break;
      for (BatchCapture& c : summary_.captures)
        if (c.status == "failed") {
          LogWarning("{}: failed (attempt {}): {}; resubmitting", c.name,
                     c.attempts, c.error);
          c.status = "pending";
          --summary_.failed;
        }
    }
    Save(start);
  }

  void Save(Clock::time_point start) {
    summary_.wall_s =
        std::chrono::duration<double>(Clock::now() - start).count();
    SaveSummary(summary_, options_.output);
  }

 private:
  // A job an earlier run submitted that is still queued or running.
  std::string JobToCollect() const {
    if (!fs::exists(dir_ / "job.json")) return {};
    const auto j =
        nlohmann::json::parse(ReadFile(dir_ / "job.json"), nullptr, false);
    if (j.is_discarded() || !j.contains("job_id")) return {};
    const std::string id = j["job_id"].get<std::string>();
    if (TaskStates(id).empty()) return {};
    LogInfo("collecting Slurm job {} submitted earlier", id);
    return id;
  }

  // squeue's state letter(s) of each task still in the queue.
  std::vector<std::string> TaskStates(const std::string& job) const {
    const auto [rc, out] =
        RunShell("squeue -h -r -j " + ShellQuote(job) + " -o %t 2>/dev/null");
    std::vector<std::string> states;
    if (rc != 0) return states;
    size_t start = 0;
    while (start < out.size()) {
      size_t end = out.find('\n', start);
      if (end == std::string::npos) end = out.size();
      const std::string st = out.substr(start, end - start);
      if (!st.empty()) states.push_back(st);
      start = end + 1;
    }
    return states;
  }

  std::string Script(const fs::path& list, int count) const {
    const SlurmOptions& so = options_.slurm;
    std::string s = "#!/bin/bash\n#SBATCH --job-name=diffustereo\n";
    s += fmt::format("#SBATCH --array=0-{}{}\n", count - 1,
                     so.throttle > 0 ? fmt::format("%{}", so.throttle) : "");
    s += fmt::format("#SBATCH --cpus-per-task={}\n", so.cpus_per_task);
    s += "#SBATCH --output=/dev/null\n";
    if (!so.partition.empty())
      s += fmt::format("#SBATCH --partition={}\n", so.partition);
    if (!so.time.empty()) s += fmt::format("#SBATCH --time={}\n", so.time);
    if (!so.mem.empty()) s += fmt::format("#SBATCH --mem={}\n", so.mem);
    std::string args;
    for (const std::string& a : options_.reconstruct_args)
      args += " " + ShellQuote(a);
    s += fmt::format(
        "# One capture per array task: line TASK+1 of {list}.\n"
        "set -u\n"
        "IFS=$'\\t' read -r capture out log < <(sed -n "
        "\"$((SLURM_ARRAY_TASK_ID + 1))p\" {list})\n"
        "mkdir -p \"$(dirname \"$log\")\" \"$out\"\n"
        "echo \"== slurm job ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}} "
        "on $(hostname)\" >>\"$log\"\n"
        "export OMP_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-1}}\n"
        "start=$(date +%s)\n"
        "{exe} reconstruct \"$capture\" -o \"$out\"{args} >>\"$log\" 2>&1\n"
        "rc=$?\n"
        "if [ $rc -eq 0 ]; then\n"
        "  printf '{{\"status\": \"done\", \"seconds\": %s, \"slurm_task\": "
        "\"%s\"}}\\n' $(( $(date +%s) - start )) "
        "\"${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}\" "
        ">\"$out/batch.json.tmp\" && mv \"$out/batch.json.tmp\" "
        "\"$out/batch.json\"\n"
        "fi\n"
        "exit $rc\n",
        fmt::arg("list", ShellQuote(list.string())),
        fmt::arg("exe", ShellQuote(exe_.string())), fmt::arg("args", args));
    return s;
  }

  std::string Submit(const std::vector<size_t>& todo) {
    ++round_;
    fs::create_directories(dir_);
    const fs::path list = dir_ / fmt::format("captures_{}.tsv", round_);
    std::string lines;
    for (size_t i : todo) {
      BatchCapture& c = summary_.captures[i];
      ++c.attempts;
      c.status = "pending";
      lines += c.capture.string() + "\t" + c.output.string() + "\t" +
               c.log.string() + "\n";
    }
    WriteFileAtomic(list, lines);
    const fs::path script = dir_ / fmt::format("batch_{}.sh", round_);
    WriteFileAtomic(script, Script(list, static_cast<int>(todo.size())));
    const auto [rc, out] =
        RunShell("sbatch --parsable " + ShellQuote(script.string()) + " 2>&1");
    if (rc != 0)
      Fail("sbatch {}: {}", script.string(),
           out.empty() ? "failed" : out.substr(0, out.find('\n')));
    const std::string job = out.substr(0, out.find_first_of(";\n"));
    WriteFileAtomic(dir_ / "job.json",
                    nlohmann::json({{"job_id", job},
                                    {"script", script.string()},
                                    {"captures", list.string()}})
                            .dump(2) +
                        "\n");
    LogInfo("submitted Slurm array job {} ({} captures, {})", job, todo.size(),
            script.string());
    return job;
  }

  // Polls squeue until the job has left the queue, with a progress line.
  void Follow(const std::string& job, Clock::time_point start) {
    auto last = Clock::now() - std::chrono::hours(1);
    for (;;) {
      if (InterruptRequested()) {
        Save(start);
        LogWarning(
            "stopped following Slurm job {}: it keeps running; the same "
            "command collects it",
            job);
        throw Interrupted(InterruptSignal());
      }
      const std::vector<std::string> states = TaskStates(job);
      if (states.empty()) return;
      if (std::chrono::duration<double>(Clock::now() - last).count() >= 5) {
        last = Clock::now();
        const int running = static_cast<int>(
            std::count(states.begin(), states.end(), std::string("R")));
        int done = 0;
        for (const BatchCapture& c : summary_.captures)
          done += DoneEarlier(c) ? 1 : 0;
        const double elapsed =
            std::chrono::duration<double>(Clock::now() - start).count();
        const int ran = done - summary_.skipped;
        const int left = static_cast<int>(summary_.captures.size()) - done;
        LogInfo(
            "slurm job {}: {} done, {} running, {} pending{}", job, done,
            running, static_cast<int>(states.size()) - running,
            ran > 0 ? fmt::format(", ETA {:.0f} s", elapsed / ran * left) : "");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(
          static_cast<int>(1000 * options_.slurm.poll_s)));
    }
  }

  // After the job: done where the task left its marker, else failed.
  void Collect() {
    for (BatchCapture& c : summary_.captures) {
      if (c.status == "done") continue;
      if (DoneEarlier(c)) {
        c.status = "done";
        c.error.clear();
        const auto j = nlohmann::json::parse(ReadFile(c.output / "batch.json"),
                                             nullptr, false);
        if (!j.is_discarded()) c.seconds = j.value("seconds", 0.0);
        ReadMetrics(c);
        ++summary_.done;
      } else {
        c.status = "failed";
        c.error = LastError(c.log);
        ++summary_.failed;
      }
    }
  }

  const BatchOptions& options_;
  BatchSummary& summary_;
  const fs::path exe_, dir_;
  int round_ = 0;
};

}  // namespace

std::vector<fs::path> FindCaptures(const fs::path& source) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(source, ec))
    if (entry.is_directory() && fs::exists(entry.path() / "cameras.json"))
      names.push_back(entry.path().filename().string());
  if (ec) Fail("{}: cannot list ({})", source.string(), ec.message());
  if (names.empty())
    Fail("{}: no captures (subfolders with a cameras.json)", source.string());
  std::sort(names.begin(), names.end(), NaturalLess);
  std::vector<fs::path> out;
  for (const std::string& n : names) out.push_back(source / n);
  return out;
}

namespace {

// OUT/report.html over the batch (frame rate from SRC/sequence.json).
void WriteBatchReport(const BatchOptions& options,
                      const BatchSummary& summary) {
  SequenceReportInputs in;
  const fs::path source = options.source.filename().empty()
                              ? options.source.parent_path()
                              : options.source;  // SRC/ or SRC
  in.title = "reconstruct-batch: " + source.filename().string();
  in.out = options.output;
  in.wall_s = summary.wall_s;
  in.jobs = summary.jobs;
  in.slurm_job = summary.slurm_job;
  const fs::path sequence = options.source / "sequence.json";
  if (fs::exists(sequence)) {
    const auto info = nlohmann::json::parse(ReadFile(sequence), nullptr, false);
    if (info.is_object() && info.contains("fps") && info["fps"].is_number() &&
        info["fps"].get<double>() > 0)
      in.fps = info["fps"].get<double>();
  }
  for (const BatchCapture& c : summary.captures) {
    SequenceFrame f;
    f.name = c.name;
    f.status = c.status;
    f.attempts = c.attempts;
    f.seconds = c.seconds;
    f.chamfer_mm = c.chamfer_mm;
    f.coarse_chamfer_mm = c.coarse_chamfer_mm;
    f.error = c.error;
    if (c.status == "done") f.mesh = c.output / "mesh.ply";
    f.cameras = c.capture / "cameras.json";
    in.frames.push_back(f);
  }
  try {
    const fs::path page = WriteSequenceReport(in);
    LogInfo("report: {}", page.string());
  } catch (const Error& e) {
    // The meshes and summary.json are the results; the page is a view.
    LogWarning("report not written: {}", e.what());
  }
}

}  // namespace

BatchSummary RunBatch(const BatchOptions& options) {
  options.Check();
  RequireWritableDirectory(options.output);
  BatchSummary summary;
  summary.jobs = options.jobs;
  for (const fs::path& capture : FindCaptures(options.source)) {
    BatchCapture c;
    c.name = capture.filename().string();
    c.capture = capture;
    c.output = options.output / c.name;
    c.log = options.output / "logs" / (c.name + ".log");
    if (DoneEarlier(c)) {
      c.status = "done";
      c.skipped = true;
      ReadMetrics(c);
      ++summary.done;
      ++summary.skipped;
    }
    summary.captures.push_back(c);
  }
  if (options.slurm.enabled) {
    LogInfo("reconstruct-batch: {} captures, {} done earlier, on Slurm",
            summary.captures.size(), summary.skipped);
    SlurmRunner(options, summary).Run();
    if (options.report && !options.slurm.no_wait)
      WriteBatchReport(options, summary);
    return summary;
  }
  LogInfo("reconstruct-batch: {} captures, {} done earlier, {} at a time",
          summary.captures.size(), summary.skipped, options.jobs);
  LocalRunner runner(options, summary);
  runner.Run();
  runner.Save();
  if (options.report) WriteBatchReport(options, summary);
  return summary;
}

}  // namespace diffustereo
