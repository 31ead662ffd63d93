#include "diffustereo/util/file.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "diffustereo/util/error.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

std::string ReadFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) Fail("{}: file not found", path.string());
  if (fs::is_directory(path, ec))
    Fail("{}: is a directory, expected a file", path.string());
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open for reading", path.string());
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) Fail("{}: read error", path.string());
  return bytes.str();
}

void WriteFileAtomic(const fs::path& path,
                     const std::function<void(const fs::path& tmp)>& write) {
  static std::atomic<int> counter{0};
  std::error_code ec;
  const fs::path parent = path.has_parent_path() ? path.parent_path() : ".";
  fs::create_directories(parent, ec);
  if (ec)
    Fail("{}: cannot create directory ({})", parent.string(), ec.message());
  // Keep the real extension last: writers (OpenCV) pick the format from it.
  const fs::path tmp =
      parent / fmt::format(".{}.tmp.{}.{}{}", path.stem().string(), getpid(),
                           counter++, path.extension().string());
  try {
    write(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    Fail("{}: cannot write ({})", path.string(), ec.message());
  }
}

void WriteFileAtomic(const fs::path& path, const std::string& bytes) {
  WriteFileAtomic(path, [&](const fs::path& tmp) {
    // POSIX calls, so the error says why (ENOSPC, EFBIG, EACCES, EIO).
    const int fd =
        ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0)
      Fail("{}: cannot open for writing ({})", path.string(),
           std::strerror(errno));
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int error = n < 0 ? errno : ENOSPC;
        ::close(fd);
        Fail("{}: write failed after {} of {} bytes ({})", path.string(), done,
             bytes.size(), std::strerror(error));
      }
      done += static_cast<size_t>(n);
    }
    if (::close(fd) != 0)
      Fail("{}: write failed ({})", path.string(), std::strerror(errno));
  });
}

void RequireWritableDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    Fail("{}: cannot create the output directory ({})", dir.string(),
         ec.message());
  if (!fs::is_directory(dir, ec)) Fail("{}: not a directory", dir.string());
  const fs::path probe = dir / fmt::format(".write_probe.tmp.{}.0", getpid());
  const int fd =
      ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    Fail("{}: cannot write in the output directory ({})", dir.string(),
         std::strerror(errno));
  ::close(fd);
  fs::remove(probe, ec);
  const fs::space_info space = fs::space(dir, ec);
  if (!ec && space.available < (uint64_t{200} << 20))
    LogWarning("{}: only {} MiB free; a reconstruction needs about 100 MiB",
               dir.string(), space.available >> 20);
}

int RemoveStaleTempFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  int removed = 0;
  const pid_t self = getpid();
  for (auto it = fs::recursive_directory_iterator(dir, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    // ".<stem>.tmp.<pid>.<counter><ext>", as WriteFileAtomic names them.
    const std::string name = it->path().filename().string();
    const size_t at = name.find(".tmp.");
    if (name.empty() || name[0] != '.' || at == std::string::npos) continue;
    const long pid = std::strtol(name.c_str() + at + 5, nullptr, 10);
    if (pid <= 0 || pid == self) continue;
    // A live writer keeps its file (kill(pid, 0) succeeds or is refused).
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    if (fs::remove(it->path(), ec)) ++removed;
  }
  return removed;
}

void RequireFile(const fs::path& path, const std::string& what) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    Fail("{}: {} not found", path.string(), what);
}

std::string LowerExtension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext;
}

bool NaturalLess(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie])))
        ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je])))
        ++je;
      const std::string na = a.substr(i, ie - i), nb = b.substr(j, je - j);
      const std::string ta =
          na.substr(std::min(na.find_first_not_of('0'), na.size() - 1));
      const std::string tb =
          nb.substr(std::min(nb.find_first_not_of('0'), nb.size() - 1));
      if (ta.size() != tb.size()) return ta.size() < tb.size();
      if (ta != tb) return ta < tb;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

}  // namespace diffustereo
