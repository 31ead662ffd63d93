// Helpers shared by the mesh format files (ply_io, obj_io, assimp_io) behind
// ReadMesh / WriteMesh; not part of the public API, which is mesh_io.h. The
// per-character text helpers are inline: the parsers call them per token.
#pragma once

#include <charconv>
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string_view>
#include <system_error>
#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo::mesh_io_internal {

inline bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' ||
         c == '\f';
}

inline std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// `s` split at runs of whitespace into `out` (cleared first).
inline void SplitWhitespace(std::string_view s,
                            std::vector<std::string_view>* out) {
  out->clear();
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && IsSpace(s[i])) ++i;
    const size_t start = i;
    while (i < s.size() && !IsSpace(s[i])) ++i;
    if (i > start) out->push_back(s.substr(start, i - start));
  }
}

// Locale-independent; the whole token must be a number. Accepts nan / inf
// (callers report non-finite values with their own message).
inline bool ParseDouble(std::string_view s, double* value) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && end == s.data() + s.size();
}

inline bool ParseInt(std::string_view s, int64_t* value) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && end == s.data() + s.size();
}

// `name` as a mesh file writes it (Windows separators too), under `dir`
// unless absolute.
std::filesystem::path ReferencedPath(const std::filesystem::path& dir,
                                     std::string_view name);

// The folder of `path`, "." for a bare file name.
std::filesystem::path DirOf(const std::filesystem::path& path);

// The image `texture` (BGR8), or empty with a warning naming `referrer` when
// the file is missing.
cv::Mat LoadTextureOrWarn(const std::filesystem::path& texture,
                          const std::filesystem::path& referrer);

// Flat row-major values (3 or 2 per row) as #values/3 x 3 / #values/2 x 2.
MatrixX3dR ToMatrixX3(const std::vector<double>& values);
MatrixX3iR ToMatrixX3(const std::vector<int>& values);
MatrixX2dR ToMatrixX2(const std::vector<double>& values);

}  // namespace diffustereo::mesh_io_internal
