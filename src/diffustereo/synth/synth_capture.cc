#include "diffustereo/synth/synth_capture.h"

#include <Eigen/Geometry>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/body/body_io.h"
#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/random.h"

namespace diffustereo {

void SynthOptions::Check() const {
  if (views < 2) Fail("synth: --views must be at least 2, got {}", views);
  if (views > 128) Fail("synth: --views must be at most 128, got {}", views);
  if (resolution <= 0 || resolution > 8192)
    Fail("synth: --resolution must be within 1..8192, got {}", resolution);
  if (resolution < 32)
    Fail("synth: --resolution {} is too small to see a person (min 32)",
         resolution);
  for (double a : extra_angles_deg)
    if (!(std::abs(a) > 0 && std::abs(a) < 360))
      Fail("synth: extra camera angle {} must be within (0, 360)", a);
  if (!(calib_noise_mm >= 0 && calib_noise_deg >= 0 && jitter_mm >= 0 &&
        jitter_deg >= 0))
    Fail("synth: calibration noise and jitter must be >= 0");
  if (!(focal_noise_percent >= 0 && focal_noise_percent < 50))
    Fail("synth: --focal-noise must be within 0..50 %, got {}",
         focal_noise_percent);
  if (!(scale_to_height_m >= 0)) Fail("synth: --scale-to-height must be >= 0");
  if (supersample < 1 || supersample > 8)
    Fail("synth: --supersample must be within 1..8, got {}", supersample);
  if (!(noise_sigma >= 0 && blur_sigma_px >= 0 && specular >= 0))
    Fail("synth: noise, blur and specular must be >= 0");
  person.Check();
  if (mannequin) {
    if (!mesh_path.empty())
      Fail("synth: --mannequin and --mesh exclude each other");
    mannequin_options.Check();
  }
}

namespace {

Eigen::Vector3d RandomUnit(Random& rng) {
  Eigen::Vector3d v(rng.Normal(), rng.Normal(), rng.Normal());
  return v.norm() > 1e-12 ? Eigen::Vector3d(v.normalized())
                          : Eigen::Vector3d::UnitX();
}

Camera Perturbed(const Camera& camera, double mm, double deg, Random& rng) {
  Camera out = camera;
  const Eigen::Vector3d center = camera.Center() + RandomUnit(rng) * mm * 1e-3;
  const Eigen::Matrix3d turn =
      Eigen::AngleAxisd(deg * M_PI / 180, RandomUnit(rng)).toRotationMatrix();
  out.R = turn * camera.R;
  out.t = -out.R * center;
  return out;
}

}  // namespace

Rig PerturbRig(const Rig& rig, double mm, double deg, uint64_t seed) {
  Random rng(seed ^ 0xC0FFEEull);
  Rig out = rig;
  for (Camera& camera : out.cameras) camera = Perturbed(camera, mm, deg, rng);
  return out;
}

Rig PerturbFocal(const Rig& rig, double percent, uint64_t seed) {
  Random rng(seed ^ 0xF0CA1ull);
  Rig out = rig;
  for (Camera& camera : out.cameras) {
    const double f = 1 + (rng.Uniform(0, 1) < 0.5 ? -1 : 1) * percent / 100;
    camera.K(0, 0) *= f;
    camera.K(0, 1) *= f;
    camera.K(1, 1) *= f;
  }
  return out;
}

Rig MakeSynthRig(const MatrixX3dR& points, const SynthOptions& options) {
  Random rng(options.seed ^ 0x5EEDull);
  DS_CHECK(points.rows() > 0);
  const Eigen::Vector3d lo = points.colwise().minCoeff().transpose();
  const Eigen::Vector3d hi = points.colwise().maxCoeff().transpose();
  const double height = hi.y() - lo.y();
  const double radius = rng.Uniform(2.0, 3.0);
  const double start = rng.Uniform(0, 360);
  const Eigen::Vector3d target(0.5 * (lo.x() + hi.x()), lo.y() + 0.5 * height,
                               0.5 * (lo.z() + hi.z()));
  const double cam_y = lo.y() + 0.72 * height;  // chest height
  std::vector<std::pair<std::string, double>> placements;
  for (int i = 0; i < options.views; ++i)
    placements.push_back(
        {fmt::format("cam{:02d}", i), start + 360.0 * i / options.views});
  for (double a : options.extra_angles_deg)
    placements.push_back({fmt::format("extra{:g}", a), start + a});

  Rig rig;
  const int res = options.resolution;
  for (const auto& [name, azimuth] : placements) {
    const double a = azimuth * M_PI / 180;
    Eigen::Vector3d center(target.x() + radius * std::sin(a), cam_y,
                           target.z() + radius * std::cos(a));
    Eigen::Vector3d look = target;
    if (options.jitter_mm > 0 || options.jitter_deg > 0) {
      center += RandomUnit(rng) * options.jitter_mm * 1e-3;
      look +=
          RandomUnit(rng) * radius * std::tan(options.jitter_deg * M_PI / 180);
    }
    rig.cameras.push_back(LookAtCamera(name, res, res, 1.0, center, look));
  }
  // One focal for all: the largest that keeps every sampled surface point
  // inside every view with a 5 % margin.
  double focal = 1e30;
  const double half_px = 0.5 * (res - 1) / 1.05;
  for (const Camera& camera : rig.cameras)
    for (int v = 0; v < points.rows(); v += 7) {
      const Eigen::Vector3d p = camera.CamFromWorld(points.row(v).transpose());
      if (p.z() <= 0.1) Fail("synth: the person reaches behind a camera");
      focal =
          std::min(focal, half_px * p.z() / std::max(1e-9, std::abs(p.x())));
      focal =
          std::min(focal, half_px * p.z() / std::max(1e-9, std::abs(p.y())));
    }
  for (Camera& camera : rig.cameras) {
    camera.K(0, 0) = camera.K(1, 1) = focal;
  }
  return rig;
}

SynthResult SynthesizeCapture(const BodyModel* body,
                              const SynthOptions& options,
                              const std::filesystem::path& out_dir) {
  options.Check();
  SynthResult result;
  Person person;
  TriangleMesh given;
  const TriangleMesh* mesh = nullptr;
  AlbedoFunction albedo;
  if (options.mannequin) {
    given = MakeMannequin(options.seed, options.mannequin_options);
    mesh = &given;
    albedo = MeshAlbedo(given);
    result.description =
        fmt::format("mannequin{}, {:.2f} m",
                    options.mannequin_options.skirt ? " in a skirt" : "",
                    options.mannequin_options.height_m);
  } else if (!options.mesh_path.empty()) {
    given = ReadMesh(options.mesh_path);
    if (given.NumFaces() == 0) Fail("{}: mesh has no faces", options.mesh_path);
    given.Check(options.mesh_path);
    if (options.scale_to_height_m > 0) {
      const double h = given.MaxCorner().y() - given.MinCorner().y();
      if (!(h > 0))
        Fail("{}: mesh has no height (flat in y)", options.mesh_path);
      given.vertices *= options.scale_to_height_m / h;
    }
    if (options.center_mesh) {
      const Eigen::Vector3d lo = given.MinCorner(), hi = given.MaxCorner();
      given.vertices.rowwise() -= Eigen::RowVector3d(
          0.5 * (lo.x() + hi.x()), lo.y(), 0.5 * (lo.z() + hi.z()));
    }
    if (given.vertex_normals.rows() != given.NumVertices())
      given.ComputeVertexNormals();
    mesh = &given;
    albedo = MeshAlbedo(given);
    result.description = "mesh " + options.mesh_path;
  } else {
    DS_CHECK(body != nullptr);
    person = GeneratePerson(*body, options.seed, options.person);
    mesh = &person.mesh;
    albedo = [&person](int, int f, double u, double v) {
      return person.Albedo(f, u, v);
    };
    result.description = person.description;
  }
  result.num_triangles = mesh->NumFaces();
  result.rig =
      options.rig ? *options.rig : MakeSynthRig(mesh->vertices, options);

  // Lights fixed in world space, 1-3 of them, from above the horizon.
  Random rng(options.seed ^ 0x11647ull);
  CaptureWriteOptions write;
  write.color.supersample = options.supersample;
  write.color.lighting.lights.clear();
  const int num_lights = 1 + rng.Index(3);
  double total = 0;
  for (int i = 0; i < num_lights; ++i) {
    const double az = rng.Uniform(0, 2 * M_PI), el = rng.Uniform(0.2, 1.3);
    Light light;
    light.direction_to_light = Eigen::Vector3d(
        std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
    light.intensity = rng.Uniform(0.4, 1.0);
    total += light.intensity;
    write.color.lighting.lights.push_back(light);
  }
  for (Light& l : write.color.lighting.lights) l.intensity *= 0.9 / total;
  write.color.lighting.ambient = rng.Uniform(0.25, 0.45);
  write.color.lighting.specular = options.specular;
  write.backdrop = options.backdrop;
  const double grey = rng.Uniform(0.2, 0.6);
  write.backdrop_rgb =
      Eigen::Vector3d(grey, grey, grey * rng.Uniform(0.9, 1.1));
  write.noise_sigma = options.noise_sigma;
  write.blur_sigma_px = options.blur_sigma_px;
  write.seed = options.seed;
  write.progress = options.progress;
  if (options.calib_noise_mm > 0 || options.calib_noise_deg > 0)
    write.written_rig = PerturbRig(result.rig, options.calib_noise_mm,
                                   options.calib_noise_deg, options.seed);
  if (options.focal_noise_percent > 0)
    write.written_rig = PerturbFocal(
        write.written_rig.cameras.empty() ? result.rig : write.written_rig,
        options.focal_noise_percent, options.seed);

  // The GT mesh carries the colours people see in a viewer.
  const bool generated = options.mesh_path.empty() && !options.mannequin;
  TriangleMesh gt = generated ? person.ColoredMesh() : given;
  const RayCaster caster(*mesh);
  RenderCapture(caster, gt, albedo, result.rig, out_dir, write);

  nlohmann::json info;
  info["seed"] = options.seed;
  info["description"] = result.description;
  info["triangles"] = result.num_triangles;
  if (generated) info["height_m"] = person.height_m;
  info["calib_noise"] = {options.calib_noise_mm, options.calib_noise_deg};
  info["focal_noise_percent"] = options.focal_noise_percent;
  WriteFileAtomic(out_dir / "gt" / "synth.json", info.dump(2) + "\n");
  if (generated)
    WriteFileAtomic(out_dir / "gt" / "body.json",
                    BodyJson(*body, person.body).dump(2) + "\n");
  return result;
}

cv::Mat ContactSheet(const std::filesystem::path& capture_dir, int tile_px,
                     const std::string& title) {
  const Capture capture = ReadCapture(capture_dir);
  const int n = static_cast<int>(capture.rig.cameras.size());
  const int cols = std::min(n, 4), rows = (n + cols - 1) / cols;
  const int header = 28;
  cv::Mat sheet(header + rows * tile_px, cols * tile_px, CV_8UC3,
                cv::Scalar(24, 24, 24));
  cv::putText(sheet, title, {8, 19}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
              cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    const Camera& camera = capture.rig.cameras[i];
    cv::Mat image = ReadColorImage(capture.FindImage(camera.name));
    const double s =
        static_cast<double>(tile_px) / std::max(image.cols, image.rows);
    cv::Mat tile;
    cv::resize(image, tile, cv::Size(), s, s, cv::INTER_AREA);
    const int x = (i % cols) * tile_px, y = header + (i / cols) * tile_px;
    tile.copyTo(sheet(cv::Rect(x, y, tile.cols, tile.rows)));
    cv::putText(sheet, camera.name, {x + 6, y + 18}, cv::FONT_HERSHEY_SIMPLEX,
                0.5, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  return sheet;
}

void SequenceOptions::Check() const {
  synth.Check();
  if (!synth.mesh_path.empty() || synth.mannequin)
    Fail("synth-sequence: generated people only (no --mesh or --mannequin)");
  if (frames < 1 || frames > 100000)
    Fail("synth-sequence: --frames must be within 1..100000, got {}", frames);
  if (!(fps > 0)) Fail("synth-sequence: --fps must be > 0");
  if (keyframe_every < 1)
    Fail("synth-sequence: --keyframe-every must be >= 1, got {}",
         keyframe_every);
}

namespace {

// Keyframe `key` and blend of frame `frame`, eased so that the motion is C1.
std::pair<int, double> KeyAndBlend(int frame, int every) {
  const int key = frame / every;
  const double t = static_cast<double>(frame % every) / every;
  return {key, t * t * (3 - 2 * t)};
}

}  // namespace

void SynthesizeSequence(const BodyModel& body, const SequenceOptions& options,
                        const fs::path& dir,
                        const std::function<void(int, int)>& progress) {
  options.Check();
  // One rig for every frame, framed on the keyframe poses and half-way
  // between them (coarse meshes: only the extent matters).
  SynthOptions synth = options.synth;
  if (!synth.rig) {
    PersonOptions coarse = synth.person;
    coarse.subdivisions = 0;
    MatrixX3dR points(0, 3);
    const int keys = (options.frames - 1) / options.keyframe_every + 1;
    for (int k = 0; k < keys; ++k)
      for (double blend : {0.0, 0.5}) {
        coarse.pose_key = k;
        coarse.pose_blend = blend;
        const MatrixX3dR v =
            GeneratePerson(body, synth.seed, coarse).mesh.vertices;
        points.conservativeResize(points.rows() + v.rows(), 3);
        points.bottomRows(v.rows()) = v;
      }
    synth.rig = MakeSynthRig(points, synth);
  }
  nlohmann::json info;
  info["seed"] = synth.seed;
  info["frames"] = options.frames;
  info["fps"] = options.fps;
  info["keyframe_every"] = options.keyframe_every;
  info["frame_dirs"] = nlohmann::json::array();
  for (int f = 0; f < options.frames; ++f) {
    const std::string name = fmt::format("{:04d}", f);
    info["frame_dirs"].push_back(name);
    const fs::path frame_dir = dir / name;
    std::error_code ec;
    if (options.force || !fs::exists(frame_dir / "cameras.json", ec)) {
      SynthOptions frame = synth;
      std::tie(frame.person.pose_key, frame.person.pose_blend) =
          KeyAndBlend(f, options.keyframe_every);
      SynthesizeCapture(&body, frame, frame_dir);
    }
    if (progress) progress(f + 1, options.frames);
  }
  WriteFileAtomic(dir / "sequence.json", info.dump(2) + "\n");
}

}  // namespace diffustereo
