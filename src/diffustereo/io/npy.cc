#include "diffustereo/io/npy.h"

#include <cstdint>
#include <cstring>
#include <regex>
#include <string>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace {

constexpr char kMagic[] = "\x93NUMPY";

std::string Header(const std::string& descr, const std::vector<size_t>& shape) {
  std::string dims;
  for (size_t d : shape) dims += std::to_string(d) + ",";
  if (shape.size() > 1) dims.pop_back();
  std::string header = "{'descr': '" + descr +
                       "', 'fortran_order': False, 'shape': (" + dims + "), }";
  // Magic (6) + version (2) + length (2) + header + '\n', padded to 64.
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::string out(kMagic, 6);
  out += '\x01';
  out += '\x00';
  const uint16_t len = static_cast<uint16_t>(header.size());
  out += static_cast<char>(len & 0xff);
  out += static_cast<char>(len >> 8);
  return out + header;
}

template <typename T>
void Write(const fs::path& path, const T* data,
           const std::vector<size_t>& shape, const char* descr) {
  size_t count = 1;
  for (size_t d : shape) count *= d;
  std::string bytes = Header(descr, shape);
  bytes.append(reinterpret_cast<const char*>(data), count * sizeof(T));
  WriteFileAtomic(path, bytes);
}

}  // namespace

NpyArray ParseNpy(const std::string& bytes, const std::string& what) {
  if (bytes.size() < 10 || bytes.compare(0, 6, kMagic, 6) != 0)
    Fail("{}: not a .npy file (bad magic)", what);
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len =
        static_cast<unsigned char>(bytes[8]) |
        (static_cast<size_t>(static_cast<unsigned char>(bytes[9])) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) Fail("{}: truncated .npy header", what);
    for (int i = 0; i < 4; ++i)
      header_len |=
          static_cast<size_t>(static_cast<unsigned char>(bytes[8 + i]))
          << (8 * i);
    offset = 12;
  } else {
    Fail("{}: unsupported .npy format version {}", what, major);
  }
  if (bytes.size() < offset + header_len)
    Fail("{}: truncated .npy header", what);
  const std::string header = bytes.substr(offset, header_len);
  offset += header_len;

  std::smatch match;
  if (!std::regex_search(header, match,
                         std::regex(R"('descr'\s*:\s*'([^']*)')")))
    Fail("{}: .npy header has no 'descr'", what);
  const std::string descr = match[1];
  if (!std::regex_search(header, match,
                         std::regex(R"('fortran_order'\s*:\s*(True|False))")))
    Fail("{}: .npy header has no 'fortran_order'", what);
  if (match[1] == "True")
    Fail(
        "{}: Fortran-order arrays are not supported; save with C order "
        "(np.ascontiguousarray)",
        what);
  if (!std::regex_search(header, match,
                         std::regex(R"('shape'\s*:\s*\(([^)]*)\))")))
    Fail("{}: .npy header has no 'shape'", what);

  NpyArray array;
  const std::string dims = match[1];
  size_t count = 1;
  std::regex number(R"(\d+)");
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), number);
       it != std::sregex_iterator(); ++it) {
    if (it->str().size() > 15) Fail("{}: .npy dimension too large", what);
    const size_t d = std::stoull(it->str());
    if (d != 0 && count > (size_t{1} << 34) / d)
      Fail("{}: .npy array too large", what);
    array.shape.push_back(d);
    count *= d;
  }

  size_t item = 0;
  if (descr == "<f8") {
    item = 8;
  } else if (descr == "<f4") {
    item = 4;
    array.was_float32 = true;
  } else if (descr == ">f8" || descr == ">f4") {
    Fail("{}: big-endian .npy ('{}') is not supported; use little-endian", what,
         descr);
  } else {
    Fail(
        "{}: .npy dtype '{}' is not supported (need float32 '<f4' or "
        "float64 '<f8')",
        what, descr);
  }
  if (bytes.size() < offset + count * item)
    Fail("{}: truncated .npy data: expected {} bytes, found {}", what,
         count * item, bytes.size() - offset);
  array.data.resize(count);
  const char* src = bytes.data() + offset;
  for (size_t i = 0; i < count; ++i) {
    if (item == 8) {
      double v;
      std::memcpy(&v, src + 8 * i, 8);
      array.data[i] = v;
    } else {
      float v;
      std::memcpy(&v, src + 4 * i, 4);
      array.data[i] = v;
    }
  }
  return array;
}

NpyArray ReadNpy(const fs::path& path) {
  return ParseNpy(ReadFile(path), path.string());
}

void WriteNpyFloat64(const fs::path& path, const double* data,
                     const std::vector<size_t>& shape) {
  Write(path, data, shape, "<f8");
}

void WriteNpyFloat32(const fs::path& path, const float* data,
                     const std::vector<size_t>& shape) {
  Write(path, data, shape, "<f4");
}

}  // namespace diffustereo
