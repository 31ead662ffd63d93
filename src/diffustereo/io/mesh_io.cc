#include "diffustereo/io/mesh_io.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string_view>
#include <utility>

#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

// PLY and OBJ are parsed by hand rather than through assimp: assimp reorders
// and splits vertices (which breaks morph-target / body-model vertex
// indices), silently accepts truncated files, and cannot filter OBJ groups
// without renumbering. Everything else goes through assimp.

namespace diffustereo {

namespace {

// ---------------------------------------------------------------------------
// Shared helpers.

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  uint8_t first = 0;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' ||
         c == '\f';
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

void SplitWhitespace(std::string_view s, std::vector<std::string_view>* out) {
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
bool ParseDouble(std::string_view s, double* value) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && end == s.data() + s.size();
}

bool ParseInt(std::string_view s, int64_t* value) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && end == s.data() + s.size();
}

// File names inside mesh files are often written on Windows.
fs::path ReferencedPath(const fs::path& dir, std::string_view name) {
  std::string fixed(Trim(name));
  std::replace(fixed.begin(), fixed.end(), '\\', '/');
  const fs::path p(fixed);
  return p.is_absolute() ? p : dir / p;
}

fs::path DirOf(const fs::path& path) {
  return path.has_parent_path() ? path.parent_path() : fs::path(".");
}

// A missing texture should not stop a reconstruction: warn and go on.
cv::Mat LoadTextureOrWarn(const fs::path& texture, const fs::path& referrer) {
  std::error_code ec;
  if (!fs::is_regular_file(texture, ec)) {
    LogWarning("{}: texture {} not found; continuing without texture",
               referrer.string(), texture.string());
    return {};
  }
  return ReadColorImage(texture);
}

unsigned char ColorToByte(double c) {
  return static_cast<unsigned char>(
      std::lround(std::clamp(c, 0.0, 1.0) * 255.0));
}

MatrixX3dR ToMatrixX3(const std::vector<double>& values) {
  MatrixX3dR m(static_cast<Eigen::Index>(values.size() / 3), 3);
  if (!values.empty()) std::memcpy(m.data(), values.data(), values.size() * 8);
  return m;
}

MatrixX3iR ToMatrixX3(const std::vector<int>& values) {
  MatrixX3iR m(static_cast<Eigen::Index>(values.size() / 3), 3);
  if (!values.empty())
    std::memcpy(m.data(), values.data(), values.size() * sizeof(int));
  return m;
}

MatrixX2dR ToMatrixX2(const std::vector<double>& values) {
  MatrixX2dR m(static_cast<Eigen::Index>(values.size() / 2), 2);
  if (!values.empty()) std::memcpy(m.data(), values.data(), values.size() * 8);
  return m;
}

// ---------------------------------------------------------------------------
// PLY reading.

enum class PlyType {
  kInt8,
  kUint8,
  kInt16,
  kUint16,
  kInt32,
  kUint32,
  kFloat32,
  kFloat64
};

bool ParsePlyType(std::string_view name, PlyType* type) {
  static const std::pair<const char*, PlyType> kNames[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},
      {"uchar", PlyType::kUint8},    {"uint8", PlyType::kUint8},
      {"short", PlyType::kInt16},    {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},
      {"int", PlyType::kInt32},      {"int32", PlyType::kInt32},
      {"uint", PlyType::kUint32},    {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32},
      {"double", PlyType::kFloat64}, {"float64", PlyType::kFloat64},
  };
  for (const auto& [n, t] : kNames) {
    if (name == n) {
      *type = t;
      return true;
    }
  }
  return false;
}

int PlyTypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsFloatType(PlyType type) {
  return type == PlyType::kFloat32 || type == PlyType::kFloat64;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // value type (list items for lists)
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  int64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { kAscii, kBinaryLittle, kBinaryBig };

struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::vector<PlyElement> elements;
  std::vector<std::string> texture_files;  // "comment TextureFile NAME"
  size_t data_offset = 0;
};

PlyHeader ParsePlyHeader(const std::string& bytes, const fs::path& path) {
  const std::string name = path.string();
  if (bytes.compare(0, 3, "ply") != 0 ||
      (bytes.size() > 3 && bytes[3] != '\n' && bytes[3] != '\r'))
    Fail("{}: not a PLY file (missing 'ply' magic line)", name);
  PlyHeader header;
  bool has_format = false, has_end = false;
  size_t pos = 0;
  int line_no = 0;
  std::vector<std::string_view> tokens;
  while (pos < bytes.size()) {
    const size_t nl = bytes.find('\n', pos);
    const size_t line_end = nl == std::string::npos ? bytes.size() : nl;
    const std::string_view line(bytes.data() + pos, line_end - pos);
    pos = nl == std::string::npos ? bytes.size() : nl + 1;
    ++line_no;
    if (line_no == 1) continue;  // "ply"
    SplitWhitespace(line, &tokens);
    if (tokens.empty()) continue;
    const std::string_view key = tokens[0];
    if (nl == std::string::npos && key != "end_header")
      Fail("{}: truncated PLY header (file ends before end_header)", name);
    if (key == "end_header") {
      has_end = true;
      break;
    } else if (key == "comment") {
      if (tokens.size() >= 3 && tokens[1] == "TextureFile") {
        const size_t at = line.find("TextureFile") + 11;
        header.texture_files.emplace_back(Trim(line.substr(at)));
      }
    } else if (key == "obj_info") {
      // Free-form; nothing we use.
    } else if (key == "format") {
      if (tokens.size() != 3 || tokens[2] != "1.0")
        Fail("{}: bad PLY header (line {}): expected 'format <type> 1.0'", name,
             line_no);
      if (tokens[1] == "ascii") {
        header.encoding = PlyEncoding::kAscii;
      } else if (tokens[1] == "binary_little_endian") {
        header.encoding = PlyEncoding::kBinaryLittle;
      } else if (tokens[1] == "binary_big_endian") {
        header.encoding = PlyEncoding::kBinaryBig;
      } else {
        Fail("{}: bad PLY header (line {}): unknown format '{}'", name, line_no,
             tokens[1]);
      }
      has_format = true;
    } else if (key == "element") {
      int64_t count = 0;
      if (tokens.size() != 3 || !ParseInt(tokens[2], &count) || count < 0)
        Fail("{}: bad PLY header (line {}): expected 'element <name> <count>'",
             name, line_no);
      for (const PlyElement& e : header.elements)
        if (e.name == tokens[1])
          Fail("{}: bad PLY header (line {}): element '{}' declared twice",
               name, line_no, tokens[1]);
      header.elements.push_back({std::string(tokens[1]), count, {}});
    } else if (key == "property") {
      if (header.elements.empty())
        Fail("{}: bad PLY header (line {}): property before any element", name,
             line_no);
      PlyProperty prop;
      if (tokens.size() == 5 && tokens[1] == "list") {
        prop.is_list = true;
        if (!ParsePlyType(tokens[2], &prop.count_type) ||
            IsFloatType(prop.count_type) ||
            !ParsePlyType(tokens[3], &prop.type))
          Fail("{}: bad PLY header (line {}): bad list property types '{} {}'",
               name, line_no, tokens[2], tokens[3]);
        prop.name = std::string(tokens[4]);
      } else if (tokens.size() == 3) {
        if (!ParsePlyType(tokens[1], &prop.type))
          Fail("{}: bad PLY header (line {}): unknown property type '{}'", name,
               line_no, tokens[1]);
        prop.name = std::string(tokens[2]);
      } else {
        Fail("{}: bad PLY header (line {}): malformed property line", name,
             line_no);
      }
      header.elements.back().properties.push_back(std::move(prop));
    } else {
      Fail("{}: bad PLY header (line {}): unknown keyword '{}'", name, line_no,
           key);
    }
  }
  if (!has_end)
    Fail("{}: truncated PLY header (file ends before end_header)", name);
  if (!has_format) Fail("{}: bad PLY header: no format line", name);
  header.data_offset = pos;
  return header;
}

// Reads PLY values one by one as double (exact for every PLY type).
class PlyDataReader {
 public:
  PlyDataReader(const std::string& bytes, size_t offset, PlyEncoding encoding,
                const fs::path& path)
      : data_(bytes.data()),
        pos_(offset),
        size_(bytes.size()),
        encoding_(encoding),
        swap_((encoding == PlyEncoding::kBinaryBig) == HostIsLittleEndian()),
        path_(path) {}

  // Returns false at the end of the data; throws on a malformed ASCII number.
  bool Read(PlyType type, double* value) {
    if (encoding_ == PlyEncoding::kAscii) return ReadAscii(value);
    const int n = PlyTypeSize(type);
    if (size_ - pos_ < static_cast<size_t>(n)) return false;
    unsigned char b[8];
    std::memcpy(b, data_ + pos_, n);
    pos_ += n;
    if (swap_) std::reverse(b, b + n);
    switch (type) {
      case PlyType::kInt8:
        return Assign<int8_t>(b, value);
      case PlyType::kUint8:
        return Assign<uint8_t>(b, value);
      case PlyType::kInt16:
        return Assign<int16_t>(b, value);
      case PlyType::kUint16:
        return Assign<uint16_t>(b, value);
      case PlyType::kInt32:
        return Assign<int32_t>(b, value);
      case PlyType::kUint32:
        return Assign<uint32_t>(b, value);
      case PlyType::kFloat32:
        return Assign<float>(b, value);
      case PlyType::kFloat64:
        return Assign<double>(b, value);
    }
    return false;
  }

  size_t Remaining() const { return size_ - pos_; }

  // For error messages: where the reader is.
  const char* element = "";
  int64_t index = 0;

 private:
  template <typename T>
  static bool Assign(const unsigned char* b, double* value) {
    T v;
    std::memcpy(&v, b, sizeof(T));
    *value = static_cast<double>(v);
    return true;
  }

  bool ReadAscii(double* value) {
    while (pos_ < size_ && IsSpace(data_[pos_])) ++pos_;
    if (pos_ == size_) return false;
    const size_t start = pos_;
    while (pos_ < size_ && !IsSpace(data_[pos_])) ++pos_;
    const std::string_view token(data_ + start, pos_ - start);
    if (!ParseDouble(token, value))
      Fail("{}: malformed number '{}' in PLY data ({} {})", path_.string(),
           token, element, index);
    return true;
  }

  const char* data_;
  size_t pos_;
  size_t size_;
  PlyEncoding encoding_;
  bool swap_;
  const fs::path& path_;
};

std::string Plural(const std::string& element) {
  if (element == "vertex") return "vertices";
  if (element == "face") return "faces";
  return "'" + element + "' elements";
}

[[noreturn]] void FailTruncated(const fs::path& path, const PlyElement& e,
                                int64_t done) {
  Fail("{}: truncated PLY data: expected {} {}, file ends after {}",
       path.string(), e.count, Plural(e.name), done);
}

// Roles of vertex / face properties.
enum class PlyRole {
  kSkip,
  kX,
  kY,
  kZ,
  kNx,
  kNy,
  kNz,
  kRed,
  kGreen,
  kBlue,
  kU,
  kV,
  kIndices,
  kTexcoord,
};

PlyRole VertexRole(const std::string& n) {
  static const std::map<std::string, PlyRole> kRoles = {
      {"x", PlyRole::kX},
      {"y", PlyRole::kY},
      {"z", PlyRole::kZ},
      {"nx", PlyRole::kNx},
      {"ny", PlyRole::kNy},
      {"nz", PlyRole::kNz},
      {"red", PlyRole::kRed},
      {"green", PlyRole::kGreen},
      {"blue", PlyRole::kBlue},
      {"diffuse_red", PlyRole::kRed},
      {"diffuse_green", PlyRole::kGreen},
      {"diffuse_blue", PlyRole::kBlue},
      {"s", PlyRole::kU},
      {"t", PlyRole::kV},
      {"u", PlyRole::kU},
      {"v", PlyRole::kV},
      {"texture_u", PlyRole::kU},
      {"texture_v", PlyRole::kV},
      {"texture_s", PlyRole::kU},
      {"texture_t", PlyRole::kV},
  };
  const auto it = kRoles.find(n);
  return it == kRoles.end() ? PlyRole::kSkip : it->second;
}

// Integer colours are scaled by their type's range.
double ColorScale(PlyType type) {
  switch (type) {
    case PlyType::kFloat32:
    case PlyType::kFloat64:
      return 1.0;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 1.0 / 65535.0;
    default:
      return 1.0 / 255.0;
  }
}

bool ToIndex(double v, int64_t* out) {
  if (!(v >= -2147483648.0 && v <= 4294967295.0) || std::floor(v) != v)
    return false;
  *out = static_cast<int64_t>(v);
  return true;
}

TriangleMesh ReadPly(const fs::path& path, const MeshReadOptions& options) {
  const std::string name = path.string();
  const std::string bytes = ReadFile(path);
  const PlyHeader header = ParsePlyHeader(bytes, path);
  PlyDataReader reader(bytes, header.data_offset, header.encoding, path);

  int64_t num_vertices = -1;
  for (const PlyElement& e : header.elements)
    if (e.name == "vertex") num_vertices = e.count;
  if (num_vertices < 0) Fail("{}: PLY file has no vertex element", name);
  if (num_vertices > std::numeric_limits<int>::max())
    Fail("{}: too many vertices ({})", name, num_vertices);

  std::vector<double> xyz, normals, colors, uv_per_vertex;
  std::vector<int> faces, face_uvs;
  std::vector<double> corner_uvs;
  bool has_normals = false, has_colors = false, has_vertex_uv = false;
  bool has_face_uv = false;

  std::vector<double> list_values;
  std::vector<int64_t> polygon;
  for (const PlyElement& e : header.elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    std::vector<PlyRole> roles(e.properties.size(), PlyRole::kSkip);
    std::vector<double> scale(e.properties.size(), 1.0);
    // Don't trust the header count for allocation: a corrupt count would
    // allocate gigabytes before the truncation is noticed.
    const size_t reserve = static_cast<size_t>(
        std::min<int64_t>(e.count, reader.Remaining() / 3 + 1));
    if (is_vertex) {
      int found = 0, found_n = 0, found_c = 0, found_uv = 0;
      for (size_t p = 0; p < e.properties.size(); ++p) {
        const PlyProperty& prop = e.properties[p];
        if (prop.is_list) continue;
        roles[p] = VertexRole(prop.name);
        switch (roles[p]) {
          case PlyRole::kX:
          case PlyRole::kY:
          case PlyRole::kZ:
            ++found;
            break;
          case PlyRole::kNx:
          case PlyRole::kNy:
          case PlyRole::kNz:
            ++found_n;
            break;
          case PlyRole::kRed:
          case PlyRole::kGreen:
          case PlyRole::kBlue:
            scale[p] = ColorScale(prop.type);
            ++found_c;
            break;
          case PlyRole::kU:
          case PlyRole::kV:
            ++found_uv;
            break;
          default:
            break;
        }
      }
      if (found != 3)
        Fail("{}: PLY vertex element needs properties x, y and z", name);
      has_normals = found_n == 3;
      has_colors = found_c == 3;
      has_vertex_uv = found_uv == 2;
      xyz.reserve(reserve * 3);
      if (has_normals) normals.reserve(reserve * 3);
      if (has_colors) colors.reserve(reserve * 3);
      if (has_vertex_uv) uv_per_vertex.reserve(reserve * 2);
    } else if (is_face) {
      bool found = false;
      for (size_t p = 0; p < e.properties.size(); ++p) {
        const PlyProperty& prop = e.properties[p];
        if (prop.is_list && !found &&
            (prop.name == "vertex_indices" || prop.name == "vertex_index")) {
          if (IsFloatType(prop.type))
            Fail("{}: PLY face indices must be integers", name);
          roles[p] = PlyRole::kIndices;
          found = true;
        } else if (prop.is_list && prop.name == "texcoord" && !has_face_uv) {
          roles[p] = PlyRole::kTexcoord;
          has_face_uv = true;
        }
      }
      if (!found) Fail("{}: PLY face element has no vertex_indices list", name);
      faces.reserve(reserve * 3);
      if (has_face_uv) face_uvs.reserve(reserve * 3);
    }

    reader.element = e.name.c_str();
    double v[12];  // one scalar per role
    for (int64_t i = 0; i < e.count; ++i) {
      reader.index = i;
      std::fill(std::begin(v), std::end(v), 0.0);
      polygon.clear();
      list_values.clear();
      for (size_t p = 0; p < e.properties.size(); ++p) {
        const PlyProperty& prop = e.properties[p];
        double value = 0;
        if (!prop.is_list) {
          if (!reader.Read(prop.type, &value)) FailTruncated(path, e, i);
          const int r = static_cast<int>(roles[p]);
          if (roles[p] != PlyRole::kSkip && r < 12) v[r] = value * scale[p];
          continue;
        }
        double count_value = 0;
        int64_t count = 0;
        if (!reader.Read(prop.count_type, &count_value))
          FailTruncated(path, e, i);
        if (!ToIndex(count_value, &count) || count < 0)
          Fail("{}: bad list length {} in PLY {} {}", name, count_value, e.name,
               i);
        for (int64_t k = 0; k < count; ++k) {
          if (!reader.Read(prop.type, &value)) FailTruncated(path, e, i);
          if (roles[p] == PlyRole::kIndices) {
            int64_t index = 0;
            if (!ToIndex(value, &index))
              Fail("{}: face {} has a non-integer vertex index {}", name, i,
                   value);
            if (index < 0 || index >= num_vertices)
              Fail(
                  "{}: face {} refers to vertex {}, but the file has {} "
                  "vertices",
                  name, i, index, num_vertices);
            polygon.push_back(index);
          } else if (roles[p] == PlyRole::kTexcoord) {
            list_values.push_back(value);
          }
        }
      }
      if (is_vertex) {
        const double x = v[static_cast<int>(PlyRole::kX)];
        const double y = v[static_cast<int>(PlyRole::kY)];
        const double z = v[static_cast<int>(PlyRole::kZ)];
        if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
          Fail("{}: vertex {} has a NaN or Inf coordinate", name, i);
        xyz.insert(xyz.end(), {x, y, z});
        if (has_normals)
          normals.insert(normals.end(), {v[static_cast<int>(PlyRole::kNx)],
                                         v[static_cast<int>(PlyRole::kNy)],
                                         v[static_cast<int>(PlyRole::kNz)]});
        if (has_colors)
          colors.insert(colors.end(), {v[static_cast<int>(PlyRole::kRed)],
                                       v[static_cast<int>(PlyRole::kGreen)],
                                       v[static_cast<int>(PlyRole::kBlue)]});
        if (has_vertex_uv)
          uv_per_vertex.insert(uv_per_vertex.end(),
                               {v[static_cast<int>(PlyRole::kU)],
                                v[static_cast<int>(PlyRole::kV)]});
      } else if (is_face) {
        const int n = static_cast<int>(polygon.size());
        if (n < 3)
          Fail("{}: face {} has {} vertices (need at least 3)", name, i, n);
        if (has_face_uv && list_values.size() != 2 * polygon.size())
          Fail(
              "{}: face {} has {} texture coordinates for {} vertices "
              "(expected {})",
              name, i, list_values.size(), n, 2 * n);
        const int uv_base = static_cast<int>(corner_uvs.size() / 2);
        if (has_face_uv)
          corner_uvs.insert(corner_uvs.end(), list_values.begin(),
                            list_values.end());
        // Fan triangulation keeps triangles unchanged.
        for (int k = 1; k + 1 < n; ++k) {
          faces.insert(faces.end(), {static_cast<int>(polygon[0]),
                                     static_cast<int>(polygon[k]),
                                     static_cast<int>(polygon[k + 1])});
          if (has_face_uv)
            face_uvs.insert(face_uvs.end(),
                            {uv_base, uv_base + k, uv_base + k + 1});
        }
      }
    }
  }

  if (num_vertices == 0) Fail("{}: mesh has no vertices", name);
  TriangleMesh mesh;
  mesh.vertices = ToMatrixX3(xyz);
  mesh.faces = ToMatrixX3(faces);
  if (has_normals) mesh.vertex_normals = ToMatrixX3(normals);
  if (has_colors) mesh.vertex_colors = ToMatrixX3(colors);
  if (has_face_uv) {
    mesh.uvs = ToMatrixX2(corner_uvs);
    mesh.face_uvs = ToMatrixX3(face_uvs);
  } else if (has_vertex_uv) {
    mesh.uvs = ToMatrixX2(uv_per_vertex);
    mesh.face_uvs = mesh.faces;
  }
  if (options.load_texture && !header.texture_files.empty())
    mesh.texture = LoadTextureOrWarn(
        ReferencedPath(DirOf(path), header.texture_files.front()), path);
  mesh.Check(name);
  return mesh;
}

// ---------------------------------------------------------------------------
// PLY writing.

class PlyWriter {
 public:
  explicit PlyWriter(bool binary) : binary_(binary) {}

  template <typename T>
  void Put(T value) {
    if (binary_) {
      char b[sizeof(T)];
      std::memcpy(b, &value, sizeof(T));
      if (!little_) std::reverse(b, b + sizeof(T));
      out_.append(b, sizeof(T));
    } else {
      if (!line_start_) out_ += ' ';
      if constexpr (sizeof(T) == 1)
        fmt::format_to(std::back_inserter(out_), "{}", static_cast<int>(value));
      else
        fmt::format_to(std::back_inserter(out_), "{}", value);  // shortest
      line_start_ = false;
    }
  }
  void EndRow() {
    if (!binary_) out_ += '\n';
    line_start_ = true;
  }
  std::string& bytes() { return out_; }

 private:
  bool binary_;
  bool little_ = HostIsLittleEndian();
  bool line_start_ = true;
  std::string out_;
};

std::string PlyBytes(const TriangleMesh& mesh, PlyFormat format,
                     const std::string& texture_name) {
  const bool binary = format == PlyFormat::kBinary;
  const bool normals = mesh.vertex_normals.rows() > 0;
  const bool colors = mesh.HasColors();
  const bool uvs = mesh.HasUvs();
  PlyWriter w(binary);
  std::string& out = w.bytes();
  out += "ply\n";
  out += binary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
  out += "comment written by diffustereo\n";
  if (!texture_name.empty())
    out += "comment TextureFile " + texture_name + "\n";
  out += fmt::format("element vertex {}\n", mesh.NumVertices());
  // Double keeps metre coordinates exact through a round trip.
  out += "property double x\nproperty double y\nproperty double z\n";
  if (normals)
    out += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors)
    out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += fmt::format("element face {}\n", mesh.NumFaces());
  out += "property list uchar int vertex_indices\n";
  if (uvs) out += "property list uchar float texcoord\n";
  out += "end_header\n";
  for (int i = 0; i < mesh.NumVertices(); ++i) {
    for (int k = 0; k < 3; ++k) w.Put<double>(mesh.vertices(i, k));
    if (normals)
      for (int k = 0; k < 3; ++k)
        w.Put<float>(static_cast<float>(mesh.vertex_normals(i, k)));
    if (colors)
      for (int k = 0; k < 3; ++k)
        w.Put<uint8_t>(ColorToByte(mesh.vertex_colors(i, k)));
    w.EndRow();
  }
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    w.Put<uint8_t>(3);
    for (int k = 0; k < 3; ++k) w.Put<int32_t>(mesh.faces(f, k));
    if (uvs) {
      w.Put<uint8_t>(6);
      for (int k = 0; k < 3; ++k)
        for (int c = 0; c < 2; ++c)
          w.Put<float>(static_cast<float>(mesh.uvs(mesh.face_uvs(f, k), c)));
    }
    w.EndRow();
  }
  return std::move(out);
}

void WritePly(const fs::path& path, const TriangleMesh& mesh,
              const MeshWriteOptions& options) {
  std::string texture_name;
  if (!mesh.texture.empty()) {
    texture_name = path.stem().string() + "_texture.png";
    WriteImageAtomic(DirOf(path) / texture_name, mesh.texture);
  }
  WriteFileAtomic(path, PlyBytes(mesh, options.ply_format, texture_name));
}

// ---------------------------------------------------------------------------
// OBJ / MTL.

// Material name -> diffuse texture path (empty when none).
std::map<std::string, fs::path> ReadMtl(const fs::path& mtl) {
  std::map<std::string, fs::path> materials;
  const std::string bytes = ReadFile(mtl);
  const fs::path dir = DirOf(mtl);
  std::string current;
  std::vector<std::string_view> tokens;
  size_t pos = 0;
  while (pos < bytes.size()) {
    const size_t nl = bytes.find('\n', pos);
    const size_t end = nl == std::string::npos ? bytes.size() : nl;
    std::string_view line(bytes.data() + pos, end - pos);
    pos = nl == std::string::npos ? bytes.size() : nl + 1;
    SplitWhitespace(line, &tokens);
    if (tokens.empty() || tokens[0][0] == '#') continue;
    if (tokens[0] == "newmtl") {
      current = std::string(Trim(line.substr(line.find("newmtl") + 6)));
      materials[current];
    } else if (tokens[0] == "map_Kd" && tokens.size() >= 2) {
      // Skip options ("-s 1 1 1", "-clamp on", ...); the rest is the file.
      size_t t = 1;
      while (t + 1 < tokens.size() && tokens[t][0] == '-') {
        const std::string_view opt = tokens[t++];
        if (opt == "-o" || opt == "-s" || opt == "-t") {
          double unused;
          for (int k = 0; k < 3 && t + 1 < tokens.size() &&
                          ParseDouble(tokens[t], &unused);
               ++k)
            ++t;
        } else if (opt == "-mm") {
          t = std::min(t + 2, tokens.size() - 1);
        } else {
          t = std::min(t + 1, tokens.size() - 1);
        }
      }
      const size_t at = static_cast<size_t>(tokens[t].data() - line.data());
      materials[current] = ReferencedPath(dir, line.substr(at));
    }
  }
  return materials;
}

TriangleMesh ReadObj(const fs::path& path, const MeshReadOptions& options) {
  const std::string name = path.string();
  const std::string bytes = ReadFile(path);
  const std::set<std::string> wanted(options.obj_groups.begin(),
                                     options.obj_groups.end());

  std::vector<double> positions, colors, texcoords, normals;
  int64_t num_colored = 0;
  double max_color = 0;
  std::vector<int> faces, face_uvs;
  int64_t tris_with_uv = 0, tris_without_uv = 0;
  bool normals_per_vertex = true;  // every kept corner has vn == v
  std::vector<std::string> current_groups = {"default"};
  std::string current_object, current_material;
  bool group_matches = wanted.empty() || wanted.count("default");
  bool object_matches = false;
  std::set<std::string> groups_seen = {"default"};
  std::vector<std::string> mtllibs, materials_used;

  std::vector<std::string_view> tokens;
  std::vector<int> corner_v, corner_vt;
  size_t pos = 0;
  int64_t line_no = 0;
  while (pos < bytes.size()) {
    const size_t nl = bytes.find('\n', pos);
    const size_t end = nl == std::string::npos ? bytes.size() : nl;
    std::string_view line(bytes.data() + pos, end - pos);
    pos = nl == std::string::npos ? bytes.size() : nl + 1;
    ++line_no;
    const size_t hash = line.find('#');
    if (hash != std::string_view::npos) line = line.substr(0, hash);
    SplitWhitespace(line, &tokens);
    if (tokens.empty()) continue;
    const std::string_view key = tokens[0];
    const int n = static_cast<int>(tokens.size()) - 1;
    // Rest of the line after the keyword (names may contain spaces).
    const auto rest = [&]() {
      return std::string(
          Trim(line.substr(key.data() - line.data() + key.size())));
    };
    const auto number = [&](std::string_view token) {
      double value = 0;
      if (!ParseDouble(token, &value))
        Fail("{}:{}: malformed number '{}'", name, line_no, token);
      if (!std::isfinite(value))
        Fail("{}:{}: value '{}' is NaN or Inf", name, line_no, token);
      return value;
    };

    if (key == "v") {
      if (n < 3)
        Fail("{}:{}: truncated vertex: expected 3 coordinates, got {}", name,
             line_no, n);
      if (n != 3 && n != 4 && n != 6)
        Fail(
            "{}:{}: malformed vertex: {} numbers (expected x y z [w] or "
            "x y z r g b)",
            name, line_no, n);
      for (int k = 1; k <= 3; ++k) positions.push_back(number(tokens[k]));
      if (n == 4) number(tokens[4]);  // w: validated, unused
      if (n == 6) {
        for (int k = 4; k <= 6; ++k) {
          colors.push_back(number(tokens[k]));
          max_color = std::max(max_color, colors.back());
        }
        ++num_colored;
      } else {
        colors.insert(colors.end(), {1.0, 1.0, 1.0});
      }
    } else if (key == "vt") {
      if (n < 2)
        Fail(
            "{}:{}: truncated texture coordinate: expected u v, got {} "
            "numbers",
            name, line_no, n);
      if (n > 3)
        Fail("{}:{}: malformed texture coordinate: {} numbers", name, line_no,
             n);
      texcoords.push_back(number(tokens[1]));
      texcoords.push_back(number(tokens[2]));
      if (n == 3) number(tokens[3]);
    } else if (key == "vn") {
      if (n != 3)
        Fail("{}:{}: {} normal: expected 3 numbers, got {}", name, line_no,
             n < 3 ? "truncated" : "malformed", n);
      for (int k = 1; k <= 3; ++k) normals.push_back(number(tokens[k]));
    } else if (key == "f") {
      if (n < 3)
        Fail("{}:{}: truncated face: {} vertices (need at least 3)", name,
             line_no, n);
      corner_v.clear();
      corner_vt.clear();
      bool all_vt = true;
      for (int c = 1; c <= n; ++c) {
        const std::string_view corner = tokens[c];
        std::string_view parts[3];
        int num_parts = 0;
        size_t start = 0;
        for (;;) {
          const size_t slash = corner.find('/', start);
          if (num_parts == 3)
            Fail("{}:{}: malformed face vertex '{}'", name, line_no, corner);
          parts[num_parts++] = corner.substr(
              start, slash == std::string_view::npos ? slash : slash - start);
          if (slash == std::string_view::npos) break;
          start = slash + 1;
        }
        // Resolves a 1-based or negative (relative) index against `count`
        // entries defined so far; -1 when the part is empty.
        const auto resolve = [&](std::string_view s, int64_t count,
                                 const char* what) -> int {
          if (s.empty()) return -1;
          int64_t index = 0;
          if (!ParseInt(s, &index))
            Fail("{}:{}: malformed index '{}' in face vertex '{}'", name,
                 line_no, s, corner);
          const int64_t resolved = index < 0 ? count + index : index - 1;
          if (index == 0 || resolved < 0 || resolved >= count)
            Fail("{}:{}: face refers to {} {}, but only {} are defined so far",
                 name, line_no, what, index, count);
          return static_cast<int>(resolved);
        };
        if (parts[0].empty())
          Fail("{}:{}: malformed face vertex '{}'", name, line_no, corner);
        const int v = resolve(parts[0], positions.size() / 3, "vertex");
        const int vt = num_parts > 1 ? resolve(parts[1], texcoords.size() / 2,
                                               "texture coordinate")
                                     : -1;
        const int vn = num_parts > 2
                           ? resolve(parts[2], normals.size() / 3, "normal")
                           : -1;
        corner_v.push_back(v);
        corner_vt.push_back(vt);
        all_vt = all_vt && vt >= 0;
        if (vn != v) normals_per_vertex = false;
      }
      if (!group_matches && !object_matches) continue;
      if (std::find(materials_used.begin(), materials_used.end(),
                    current_material) == materials_used.end())
        materials_used.push_back(current_material);
      for (int k = 1; k + 1 < n; ++k) {
        faces.insert(faces.end(), {corner_v[0], corner_v[k], corner_v[k + 1]});
        if (all_vt) {
          face_uvs.insert(face_uvs.end(),
                          {corner_vt[0], corner_vt[k], corner_vt[k + 1]});
          ++tris_with_uv;
        } else {
          ++tris_without_uv;
        }
      }
    } else if (key == "g") {
      current_groups.clear();
      for (int k = 1; k <= n; ++k) current_groups.emplace_back(tokens[k]);
      if (current_groups.empty()) current_groups.push_back("default");
      group_matches = wanted.empty();
      for (const std::string& g : current_groups) {
        groups_seen.insert(g);
        if (wanted.count(g)) group_matches = true;
      }
    } else if (key == "o") {
      current_object = rest();
      groups_seen.insert(current_object);
      object_matches = wanted.count(current_object) > 0;
    } else if (key == "usemtl") {
      current_material = rest();
    } else if (key == "mtllib") {
      mtllibs.push_back(rest());
    }
    // Other statements (s, l, p, vp, curves) carry nothing we use.
  }

  for (const std::string& g : options.obj_groups) {
    if (!groups_seen.count(g)) {
      std::string seen;
      for (const std::string& s : groups_seen)
        seen += (seen.empty() ? "" : ", ") + s;
      Fail("{}: group '{}' not found (groups in file: {})", name, g, seen);
    }
  }
  if (positions.empty()) Fail("{}: mesh has no vertices", name);

  TriangleMesh mesh;
  mesh.vertices = ToMatrixX3(positions);
  mesh.faces = ToMatrixX3(faces);
  const int64_t nv = mesh.NumVertices();
  if (num_colored == nv) {
    mesh.vertex_colors = ToMatrixX3(colors);
    // Some exporters write 0..255 instead of 0..1 (the margin tolerates
    // rounding just above 1).
    if (max_color > 1.5) mesh.vertex_colors /= 255.0;
    mesh.vertex_colors = mesh.vertex_colors.cwiseMax(0.0).cwiseMin(1.0);
  } else if (num_colored > 0) {
    LogWarning("{}: only {} of {} vertices have colours; ignoring colours",
               name, num_colored, nv);
  }
  if (tris_with_uv > 0 && tris_without_uv == 0) {
    mesh.uvs = ToMatrixX2(texcoords);
    mesh.face_uvs = ToMatrixX3(face_uvs);
  } else if (tris_with_uv > 0) {
    LogWarning("{}: only some faces have texture coordinates; ignoring them",
               name);
  }
  if (normals_per_vertex && !faces.empty() &&
      static_cast<int64_t>(normals.size() / 3) == nv)
    mesh.vertex_normals = ToMatrixX3(normals);

  if (options.load_texture && !mtllibs.empty()) {
    std::map<std::string, fs::path> materials;
    for (const std::string& lib : mtllibs) {
      fs::path mtl = ReferencedPath(DirOf(path), lib);
      std::error_code ec;
      if (!fs::is_regular_file(mtl, ec)) {
        LogWarning(
            "{}: material file {} not found; continuing without "
            "texture",
            name, mtl.string());
        continue;
      }
      for (auto& [m, tex] : ReadMtl(mtl)) materials.emplace(m, tex);
    }
    std::vector<fs::path> textures;
    for (const std::string& m : materials_used) {
      const auto it = materials.find(m);
      if (it != materials.end() && !it->second.empty() &&
          std::find(textures.begin(), textures.end(), it->second) ==
              textures.end())
        textures.push_back(it->second);
    }
    if (textures.empty() && materials_used == std::vector<std::string>{""})
      for (const auto& [m, tex] : materials)  // no usemtl: first texture
        if (!tex.empty()) {
          textures.push_back(tex);
          break;
        }
    if (textures.size() > 1)
      LogWarning("{}: faces use {} textures; keeping only {}", name,
                 textures.size(), textures.front().string());
    if (!textures.empty())
      mesh.texture = LoadTextureOrWarn(textures.front(), path);
  }
  mesh.Check(name);
  return mesh;
}

void WriteObj(const fs::path& path, const TriangleMesh& mesh) {
  const fs::path dir = DirOf(path);
  const std::string stem = path.stem().string();
  const bool textured = !mesh.texture.empty();
  const bool uvs = mesh.HasUvs();
  const bool normals = mesh.vertex_normals.rows() > 0;
  const bool colors = mesh.HasColors();
  // Texture and MTL first, so the OBJ never refers to a missing file.
  if (textured) {
    const std::string texture_name = stem + "_texture.png";
    WriteImageAtomic(dir / texture_name, mesh.texture);
    WriteFileAtomic(dir / (stem + ".mtl"),
                    "# written by diffustereo\nnewmtl material_0\n"
                    "Ka 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd " +
                        texture_name + "\n");
  }
  std::string out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "# written by diffustereo: {} vertices, {} faces\n",
                 mesh.NumVertices(), mesh.NumFaces());
  if (textured) fmt::format_to(it, "mtllib {}.mtl\nusemtl material_0\n", stem);
  // "{}" prints the shortest decimal that reads back to the same double.
  for (int i = 0; i < mesh.NumVertices(); ++i) {
    fmt::format_to(it, "v {} {} {}", mesh.vertices(i, 0), mesh.vertices(i, 1),
                   mesh.vertices(i, 2));
    if (colors)
      fmt::format_to(it, " {} {} {}", mesh.vertex_colors(i, 0),
                     mesh.vertex_colors(i, 1), mesh.vertex_colors(i, 2));
    out += '\n';
  }
  if (uvs)
    for (int i = 0; i < mesh.uvs.rows(); ++i)
      fmt::format_to(it, "vt {} {}\n", mesh.uvs(i, 0), mesh.uvs(i, 1));
  if (normals)
    for (int i = 0; i < mesh.NumVertices(); ++i)
      fmt::format_to(it, "vn {} {} {}\n", mesh.vertex_normals(i, 0),
                     mesh.vertex_normals(i, 1), mesh.vertex_normals(i, 2));
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    out += 'f';
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.faces(f, k) + 1;
      if (uvs && normals)
        fmt::format_to(it, " {}/{}/{}", v, mesh.face_uvs(f, k) + 1, v);
      else if (uvs)
        fmt::format_to(it, " {}/{}", v, mesh.face_uvs(f, k) + 1);
      else if (normals)
        fmt::format_to(it, " {}//{}", v, v);
      else
        fmt::format_to(it, " {}", v);
    }
    out += '\n';
  }
  WriteFileAtomic(path, out);
}

// ---------------------------------------------------------------------------
// Assimp.

cv::Mat DecodeEmbeddedTexture(const aiTexture& tex, const fs::path& path) {
  cv::Mat image;
  if (tex.mHeight == 0) {  // compressed (PNG/JPEG bytes), mWidth = size
    const cv::Mat raw(1, static_cast<int>(tex.mWidth), CV_8U,
                      const_cast<aiTexel*>(tex.pcData));
    image = cv::imdecode(raw, cv::IMREAD_COLOR);
  } else {  // raw BGRA texels
    const cv::Mat bgra(static_cast<int>(tex.mHeight),
                       static_cast<int>(tex.mWidth), CV_8UC4,
                       const_cast<aiTexel*>(tex.pcData));
    cv::cvtColor(bgra, image, cv::COLOR_BGRA2BGR);
  }
  if (image.empty()) Fail("{}: cannot decode embedded texture", path.string());
  return image;
}

TriangleMesh ReadWithAssimp(const fs::path& path,
                            const MeshReadOptions& options) {
  const std::string name = path.string();
  Assimp::Importer importer;
  // Only triangles: drop point and line primitives.
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE,
                              aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  const aiScene* scene =
      importer.ReadFile(name, aiProcess_Triangulate | aiProcess_SortByPType |
                                  aiProcess_JoinIdenticalVertices |
                                  aiProcess_ValidateDataStructure);
  if (scene == nullptr)
    Fail("{}: cannot read mesh ({})", name, importer.GetErrorString());
  if (scene->mNumMeshes == 0)
    Fail("{}: file contains no triangle meshes", name);

  // Mesh instances with their world transforms.
  std::vector<std::pair<unsigned, aiMatrix4x4>> instances;
  const auto visit = [&](const auto& self, const aiNode* node,
                         const aiMatrix4x4& parent) -> void {
    const aiMatrix4x4 world = parent * node->mTransformation;
    for (unsigned i = 0; i < node->mNumMeshes; ++i)
      instances.emplace_back(node->mMeshes[i], world);
    for (unsigned c = 0; c < node->mNumChildren; ++c)
      self(self, node->mChildren[c], world);
  };
  if (scene->mRootNode != nullptr)
    visit(visit, scene->mRootNode, aiMatrix4x4());
  if (instances.empty())
    for (unsigned m = 0; m < scene->mNumMeshes; ++m)
      instances.emplace_back(m, aiMatrix4x4());

  bool any_colors = false, any_uvs = false, all_normals = true;
  for (const auto& [m, t] : instances) {
    const aiMesh* mesh = scene->mMeshes[m];
    any_colors = any_colors || mesh->HasVertexColors(0);
    any_uvs = any_uvs || mesh->HasTextureCoords(0);
    all_normals = all_normals && mesh->HasNormals();
  }

  std::vector<double> xyz, colors, normals, uvs;
  std::vector<int> faces;
  const aiMaterial* material = nullptr;
  for (const auto& [m, transform] : instances) {
    const aiMesh* mesh = scene->mMeshes[m];
    const int base = static_cast<int>(xyz.size() / 3);
    aiMatrix3x3 normal_matrix(transform);
    const bool mirrored = normal_matrix.Determinant() < 0;
    normal_matrix.Inverse().Transpose();
    for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
      const aiVector3D p = transform * mesh->mVertices[i];
      xyz.insert(xyz.end(), {p.x, p.y, p.z});
      if (any_colors) {
        const aiColor4D c = mesh->HasVertexColors(0) ? mesh->mColors[0][i]
                                                     : aiColor4D(1, 1, 1, 1);
        colors.insert(colors.end(), {std::clamp<double>(c.r, 0, 1),
                                     std::clamp<double>(c.g, 0, 1),
                                     std::clamp<double>(c.b, 0, 1)});
      }
      if (all_normals) {
        const aiVector3D n =
            (normal_matrix * mesh->mNormals[i]).NormalizeSafe();
        normals.insert(normals.end(), {n.x, n.y, n.z});
      }
      if (any_uvs) {
        const aiVector3D t = mesh->HasTextureCoords(0)
                                 ? mesh->mTextureCoords[0][i]
                                 : aiVector3D(0, 0, 0);
        uvs.insert(uvs.end(), {t.x, t.y});
      }
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      // A mirroring transform flips the winding; undo it.
      const unsigned b = mirrored ? 2 : 1, c = mirrored ? 1 : 2;
      faces.insert(faces.end(), {base + static_cast<int>(face.mIndices[0]),
                                 base + static_cast<int>(face.mIndices[b]),
                                 base + static_cast<int>(face.mIndices[c])});
    }
    if (material == nullptr && mesh->mMaterialIndex < scene->mNumMaterials)
      material = scene->mMaterials[mesh->mMaterialIndex];
  }
  if (xyz.empty()) Fail("{}: mesh has no vertices", name);

  TriangleMesh mesh;
  mesh.vertices = ToMatrixX3(xyz);
  mesh.faces = ToMatrixX3(faces);
  if (any_colors) mesh.vertex_colors = ToMatrixX3(colors);
  if (all_normals) mesh.vertex_normals = ToMatrixX3(normals);
  if (any_uvs) {
    mesh.uvs = ToMatrixX2(uvs);
    mesh.face_uvs = mesh.faces;
  }
  if (options.load_texture && material != nullptr) {
    aiString texture;
    if (material->GetTexture(aiTextureType_BASE_COLOR, 0, &texture) ==
            AI_SUCCESS ||
        material->GetTexture(aiTextureType_DIFFUSE, 0, &texture) ==
            AI_SUCCESS) {
      if (const aiTexture* embedded =
              scene->GetEmbeddedTexture(texture.C_Str())) {
        mesh.texture = DecodeEmbeddedTexture(*embedded, path);
      } else {
        mesh.texture = LoadTextureOrWarn(
            ReferencedPath(DirOf(path), texture.C_Str()), path);
      }
    }
  }
  mesh.Check(name);
  return mesh;
}

bool AssimpReads(const std::string& extension) {
  Assimp::Importer importer;
  return importer.IsExtensionSupported(extension);
}

}  // namespace

void MeshReadOptions::Check() const {
  for (const std::string& g : obj_groups)
    if (g.empty()) Fail("mesh: an OBJ group name is empty");
}

TriangleMesh ReadMesh(const fs::path& path, const MeshReadOptions& options) {
  options.Check();
  const std::string ext = LowerExtension(path);
  if (!options.obj_groups.empty() && ext != ".obj")
    Fail("{}: group filtering (obj_groups) needs an .obj file", path.string());
  if (ext == ".ply") return ReadPly(path, options);
  if (ext == ".obj") return ReadObj(path, options);
  if (ext.empty() || !AssimpReads(ext))
    Fail(
        "{}: unknown mesh format '{}' (expected .ply, .obj or a format "
        "assimp reads, e.g. .glb .gltf .fbx .dae .stl .off)",
        path.string(), ext);
  RequireFile(path, "mesh file");
  return ReadWithAssimp(path, options);
}

void WriteMesh(const fs::path& path, const TriangleMesh& mesh,
               const MeshWriteOptions& options) {
  const std::string ext = LowerExtension(path);
  if (ext != ".ply" && ext != ".obj")
    Fail("{}: cannot write mesh format '{}' (use .ply or .obj)", path.string(),
         ext);
  mesh.Check(path.string());
  if (ext == ".ply")
    WritePly(path, mesh, options);
  else
    WriteObj(path, mesh);
}

}  // namespace diffustereo
