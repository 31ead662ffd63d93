// Synthetic captures: a generated (or given) person rendered from a ring rig
// with exact ground truth, written as a capture directory.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/synth/mannequin.h"
#include "diffustereo/synth/person.h"

namespace diffustereo {

struct SynthOptions {
  uint64_t seed = 0;
  int views = 8;          // cameras on the ring
  int resolution = 1024;  // square images, pixels
  // Extra cameras at these azimuths (degrees) from camera 0, named
  // extra<deg>: the 20/30/45 degree pairs of the stereo evaluation.
  std::vector<double> extra_angles_deg;
  // Render this mesh (OBJ/PLY/GLB...) instead of a generated person.
  std::string mesh_path;
  bool center_mesh = false;      // --mesh: feet on y = 0, centred
  double scale_to_height_m = 0;  // --mesh: scale to this height (0 = keep)
  // Render a mannequin (not the body model) instead of a generated person.
  bool mannequin = false;
  MannequinOptions mannequin_options;
  // Calibration error written to cameras.json (images stay exact).
  double calib_noise_mm = 0, calib_noise_deg = 0;
  // Each written camera's focal length off by this share (percent), with a
  // random sign per camera.
  double focal_noise_percent = 0;
  // Per-camera placement jitter of the true rig.
  double jitter_mm = 0, jitter_deg = 0;
  int supersample = 2;       // s x s samples per pixel
  double noise_sigma = 1.0;  // sensor noise, 8-bit levels
  double blur_sigma_px = 0.0;
  Backdrop backdrop = Backdrop::kPlain;
  double specular = 0.0;  // Blinn-Phong weight of the cloth sheen
  PersonOptions person;
  // Render from this rig instead of framing one on the person (the frames
  // of a sequence share one).
  std::optional<Rig> rig;
  std::function<void(int, int)> progress;  // views rendered, total
  void Check() const;                      // throws Error on a bad option
};

struct SynthResult {
  std::string description;  // of the person
  Rig rig;                  // the true rig
  int num_triangles = 0;
};

// Generates and writes one capture into `out_dir`. `body` is needed unless
// options.mesh_path or options.mannequin is set. Validates everything before
// writing anything.
SynthResult SynthesizeCapture(const BodyModel* body,
                              const SynthOptions& options,
                              const std::filesystem::path& out_dir);

struct SequenceOptions {
  SynthOptions synth;  // the person (seed), rig and rendering
  int frames = 8;
  double fps = 30;
  int keyframe_every = 15;  // frames between keyframe poses
  bool force = false;       // redo finished frames
  void Check() const;
};

// One generated person moving smoothly: frame f blends the keyframe poses
// f / K and f / K + 1 (K = keyframe_every) with a smoothstep, seen by one
// rig framed on all keyframes. Writes DIR/<frame, 4 digits>/ captures
// (frames with a cameras.json are kept: resumable) and DIR/sequence.json.
// `progress(frame, frames)` after each frame.
void SynthesizeSequence(const BodyModel& body, const SequenceOptions& options,
                        const std::filesystem::path& dir,
                        const std::function<void(int, int)>& progress = {});

// The rig preset for a person with surface points `points` (#P x 3):
// cameras evenly on a ring of radius 2-3 m (from `seed`) at chest height, all
// looking at the body centre, one focal length that frames the person in
// every view.
Rig MakeSynthRig(const MatrixX3dR& points, const SynthOptions& options);

// Calibration error: every camera moved by `mm` in a random direction and
// turned by `deg` about a random axis.
Rig PerturbRig(const Rig& rig, double mm, double deg, uint64_t seed);

// Focal error: every camera's focal lengths scaled by 1 +- percent / 100
// (the sign drawn per camera), the principal point kept.
Rig PerturbFocal(const Rig& rig, double percent, uint64_t seed);

// A grid of the capture's images (tiles of `tile_px`), labelled, for people
// to look at.
cv::Mat ContactSheet(const std::filesystem::path& capture_dir, int tile_px,
                     const std::string& title);

}  // namespace diffustereo
