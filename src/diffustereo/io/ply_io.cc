#include "diffustereo/io/ply_io.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io_internal.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo::mesh_io_internal {

namespace {

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  uint8_t first = 0;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

unsigned char ColorToByte(double c) {
  return static_cast<unsigned char>(
      std::lround(std::clamp(c, 0.0, 1.0) * 255.0));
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

}  // namespace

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

namespace {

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

}  // namespace

void WritePly(const fs::path& path, const TriangleMesh& mesh,
              const MeshWriteOptions& options) {
  std::string texture_name;
  if (!mesh.texture.empty()) {
    texture_name = path.stem().string() + "_texture.png";
    WriteImageAtomic(DirOf(path) / texture_name, mesh.texture);
  }
  WriteFileAtomic(path, PlyBytes(mesh, options.ply_format, texture_name));
}

}  // namespace diffustereo::mesh_io_internal
