#include "diffustereo/util/file.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <fstream>
#include <sstream>

#include "diffustereo/util/error.h"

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
    std::ofstream out(tmp, std::ios::binary);
    if (!out) Fail("{}: cannot open for writing", path.string());
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) Fail("{}: write failed (disk full?)", path.string());
  });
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

}  // namespace diffustereo
