#include "diffustereo/io/obj_io.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io_internal.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo::mesh_io_internal {

namespace {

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

}  // namespace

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

}  // namespace diffustereo::mesh_io_internal
