#include "diffustereo/fuzz/fuzz_targets.h"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/colmap.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/stereo/model_file.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

std::string Bytes(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

// The first `count` - 1 parts end at a separator; the last takes the rest.
std::vector<std::string> Split(const std::string& bytes, int count) {
  std::vector<std::string> parts;
  size_t at = 0;
  for (int i = 0; i + 1 < count; ++i) {
    const size_t end = bytes.find(kFuzzFileSeparator, at);
    if (end == std::string::npos) break;
    parts.push_back(bytes.substr(at, end - at));
    at = end + sizeof(kFuzzFileSeparator) - 1;
  }
  parts.push_back(bytes.substr(at));
  while (static_cast<int>(parts.size()) < count) parts.emplace_back();
  return parts;
}

fs::path g_scratch;

void RemoveScratch() {
  std::error_code ec;
  fs::remove_all(g_scratch, ec);
}

// Per-process scratch directory (in memory where /dev/shm exists), removed
// at exit.
const fs::path& Scratch() {
  if (g_scratch.empty()) {
    std::error_code ec;
    const fs::path base = fs::is_directory("/dev/shm", ec)
                              ? fs::path("/dev/shm")
                              : fs::temp_directory_path();
    g_scratch = base / ("ds_fuzz_" + std::to_string(getpid()));
    fs::create_directories(g_scratch);
    std::atexit(RemoveScratch);
    SetLogLevel(LogLevel::kError);  // parsers warn; fuzzing is not reading
  }
  return g_scratch;
}

// Runs a parser; an Error is a refusal, anything else escapes.
template <typename F>
bool Refusable(F&& parse) {
  try {
    parse();
    return true;
  } catch (const Error&) {
    return false;
  }
}

void CheckMesh(const TriangleMesh& mesh) {
  // The reader promises a mesh that passes its own check.
  mesh.Check("fuzzed mesh");
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      DS_CHECK(mesh.faces(f, k) >= 0 && mesh.faces(f, k) < mesh.NumVertices());
}

}  // namespace

bool FuzzCamerasJson(const uint8_t* data, size_t size) {
  return Refusable([&] {
    const Rig rig = ParseCamerasJson(Bytes(data, size), "cameras.json");
    for (const Camera& c : rig.cameras) {
      DS_CHECK(c.width > 0 && c.height > 0);
      DS_CHECK(c.K.allFinite() && c.R.allFinite() && c.t.allFinite());
    }
  });
}

bool FuzzColmapText(const uint8_t* data, size_t size) {
  const std::vector<std::string> parts = Split(Bytes(data, size), 2);
  const fs::path dir = Scratch() / "colmap";
  WriteFileAtomic(dir / "cameras.txt", parts[0]);
  WriteFileAtomic(dir / "images.txt", parts[1]);
  return Refusable([&] {
    const ColmapModel model = ReadColmapText(dir);
    DS_CHECK(model.rig.cameras.size() == model.image_names.size());
    for (const Camera& c : model.rig.cameras)
      DS_CHECK(c.K.allFinite() && c.R.allFinite() && c.t.allFinite());
  });
}

bool FuzzNpy(const uint8_t* data, size_t size) {
  return Refusable([&] {
    const NpyArray a = ParseNpy(Bytes(data, size), "array.npy");
    size_t n = 1;
    for (size_t d : a.shape) n *= d;
    DS_CHECK(n == a.data.size());
  });
}

bool FuzzPly(const uint8_t* data, size_t size) {
  const fs::path path = Scratch() / "mesh.ply";
  WriteFileAtomic(path, Bytes(data, size));
  MeshReadOptions options;
  options.load_texture = false;
  return Refusable([&] { CheckMesh(ReadMesh(path, options)); });
}

bool FuzzObj(const uint8_t* data, size_t size) {
  const std::vector<std::string> parts = Split(Bytes(data, size), 2);
  const fs::path dir = Scratch() / "obj";
  WriteFileAtomic(dir / "mesh.obj", parts[0]);
  WriteFileAtomic(dir / "mesh.mtl", parts[1]);
  MeshReadOptions options;
  options.load_texture = false;
  return Refusable([&] { CheckMesh(ReadMesh(dir / "mesh.obj", options)); });
}

bool FuzzModelFile(const uint8_t* data, size_t size) {
  const std::string bytes = Bytes(data, size);
  return Refusable([&] {
    const ModelFile file = ParseModelFile(bytes, "model.dsm");
    file.config.Check();
    int64_t floats = 0;
    for (const ModelFileTensor& t : file.tensors) floats += t.numel;
    DS_CHECK(file.payload_offset + floats * sizeof(float) == bytes.size());
  });
}

const std::vector<FuzzTarget>& FuzzTargets() {
  static const std::vector<FuzzTarget> targets = {
      {"cameras_json", FuzzCamerasJson},
      {"colmap_text", FuzzColmapText},
      {"npy", FuzzNpy},
      {"ply", FuzzPly},
      {"obj", FuzzObj},
      {"model_file", FuzzModelFile}};
  return targets;
}

}  // namespace diffustereo
