// Running the built CLI from tests: blocking, or as a child process to
// signal, with an optional setup in the child (a file-size limit, another
// user) before exec.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <string>
#include <thread>

namespace diffustereo {

struct CliResult {
  int exit_code = -1;  // -1: killed by a signal
  int signal = 0;      // the signal that killed it, if any
  std::string output;  // stdout + stderr
};

class CliProcess {
 public:
  // Runs `DIFFUSTEREO_CLI args` via /bin/sh; `child_setup` runs in the child
  // between fork and exec (async-signal-safe calls only).
  explicit CliProcess(const std::string& args,
                      const std::function<void()>& child_setup = {}) {
    int fds[2];
    if (pipe(fds) != 0) return;
    const std::string command = std::string(DIFFUSTEREO_CLI) + " " + args;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      dup2(fds[1], STDERR_FILENO);
      close(fds[0]);
      close(fds[1]);
      if (child_setup) child_setup();
      execl("/bin/sh", "sh", "-c", ("exec " + command).c_str(),
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[1]);
    fd_ = fds[0];
    fcntl(fd_, F_SETFL, O_NONBLOCK);
  }
  ~CliProcess() {
    if (pid_ > 0 && !done_) {
      kill(pid_, SIGKILL);
      Wait();
    }
    if (fd_ >= 0) close(fd_);
  }

  // Output so far (reads what is available).
  const std::string& Output() {
    Drain(0);
    return result_.output;
  }
  // Polls until `ready()` or the process ends or `timeout_s` passes; true if
  // ready() became true while the process ran.
  bool WaitFor(const std::function<bool()>& ready, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(int(timeout_s * 1000));
    while (std::chrono::steady_clock::now() < end) {
      Drain(10);
      if (ready()) return true;
      int status;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        Finish(status);
        return false;
      }
    }
    return false;
  }
  void Signal(int signal) { kill(pid_, signal); }
  CliResult Wait() {
    if (!done_) {
      int status = 0;
      while (true) {
        Drain(10);
        if (waitpid(pid_, &status, WNOHANG) == pid_) break;
      }
      Finish(status);
    }
    return result_;
  }

 private:
  void Drain(int timeout_ms) {
    if (fd_ < 0) return;
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, timeout_ms) <= 0) return;
    char buffer[4096];
    ssize_t n;
    while ((n = read(fd_, buffer, sizeof(buffer))) > 0)
      result_.output.append(buffer, static_cast<size_t>(n));
  }
  void Finish(int status) {
    done_ = true;
    Drain(0);
    if (WIFEXITED(status)) result_.exit_code = WEXITSTATUS(status);
    if (WIFSIGNALED(status)) result_.signal = WTERMSIG(status);
  }

  pid_t pid_ = -1;
  int fd_ = -1;
  bool done_ = false;
  CliResult result_;
};

inline CliResult RunCli(const std::string& args,
                        const std::function<void()>& child_setup = {}) {
  return CliProcess(args, child_setup).Wait();
}

}  // namespace diffustereo
