// demo: the README's first command. Builds a sample capture from the bundled
// body model, then runs every stage that exists so far.
#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>

#include "diffustereo/exe/commands.h"
#include "diffustereo/exe/data_dir.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/capture_info.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

struct DemoOptions {
  std::string out = "out/demo";
  int resolution = 1024;
  int views = 8;
  void Check() const {
    if (resolution < 64 || resolution > 8192)
      Fail("demo: --resolution must be within 64..8192, got {}", resolution);
    if (views < 2) Fail("demo: --views must be at least 2, got {}", views);
  }
};

// The MakeHuman base body in metres, feet on the floor, centred.
TriangleMesh LoadSampleBody() {
  MeshReadOptions read;
  read.obj_groups = {"body"};
  read.load_texture = false;
  const fs::path path = DataDir() / "makehuman" / "base.obj";
  TriangleMesh mesh = RemoveUnreferencedVertices(ReadMesh(path, read));
  if (mesh.NumFaces() == 0) Fail("{}: no 'body' group", path.string());
  mesh.vertices *= 0.1;  // decimetres -> metres
  const Eigen::Vector3d lo = mesh.MinCorner(), hi = mesh.MaxCorner();
  const Eigen::RowVector3d shift(-(lo.x() + hi.x()) / 2, -lo.y(),
                                 -(lo.z() + hi.z()) / 2);
  mesh.vertices.rowwise() += shift;
  mesh.ComputeVertexNormals();
  return mesh;
}

void RunDemo(const DemoOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const fs::path capture_dir = fs::path(options.out) / "capture";
  LogInfo("demo: rendering a sample capture ({} views, {}x{}) into {}",
          options.views, options.resolution, options.resolution,
          capture_dir.string());
  const TriangleMesh body = LoadSampleBody();
  RingRigOptions ring;
  ring.num_cameras = options.views;
  ring.width = ring.height = options.resolution;
  ring.radius_m = 2.5;
  ring.fov_deg = 45;
  const Rig rig = MakeRingRig(ring);
  CaptureWriteOptions write;
  write.progress = [](int done, int total) {
    LogInfo("  rendered view {}/{}", done, total);
  };
  RenderCapture(body, rig, capture_dir, write);

  const Capture capture = ReadCapture(capture_dir);
  std::cout << FormatCaptureInfo(DescribeCapture(capture));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::cout << fmt::format(
      "\ndemo: capture ready in {:.1f} s: {}\n"
      "stages not built yet: synthetic clothed people (issue 3), coarse "
      "visual hull (4), diffusion stereo (5, 6), fusion (7), reconstruct + "
      "report (8)\n",
      seconds, capture_dir.string());
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto options = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "demo", "Build a sample capture and run every available stage on it");
  cmd->add_option("-o,--output", options->out, "Output directory")
      ->capture_default_str();
  cmd->add_option("--resolution", options->resolution, "Image size (pixels)")
      ->capture_default_str();
  cmd->add_option("--views", options->views, "Number of cameras")
      ->capture_default_str();
  cmd->callback([options] { RunDemo(*options); });
}

}  // namespace diffustereo
