// The capture directory, the unit every command reads (docs/formats.md):
//
//   CAPTURE/cameras.json          the rig (schema in the README)
//   CAPTURE/images/<name>.png|jpg colour images
//   CAPTURE/masks/<name>.png      255 = person
//   CAPTURE/gt/mesh.ply           optional ground-truth mesh
//   CAPTURE/gt/depth/<name>.tiff  optional ground-truth depth, float32 metres
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"

namespace diffustereo {

// cameras.json <-> Rig. Reading throws Error naming the file and the camera on
// broken JSON, wrong types, missing keys, or a camera failing Camera::Check.
Rig ReadCamerasJson(const std::filesystem::path& path);
Rig ParseCamerasJson(const std::string& text, const std::string& what);
void WriteCamerasJson(const Rig& rig, const std::filesystem::path& path);

struct Capture {
  std::filesystem::path dir;  // may be empty for a capture held in memory
  Rig rig;                    // as in cameras.json (distortion kept)
  // Held in memory instead of files (the Python API's from_arrays): one
  // image (BGR8) and one mask (CV_8U, 0 or 255) per camera, in rig order.
  // Empty: read from `dir`. Either vector may be empty on its own.
  std::vector<cv::Mat> images, masks;
  // The undistorted rig the coarse stage refined from the images (its
  // WORKDIR/cameras_refined.json), which the stages after it use instead of
  // rig's; empty when the given rig was kept. Images are still undistorted
  // with `rig`'s intrinsics and distortion.
  Rig refined_rig;

  std::filesystem::path CamerasPath() const { return dir / "cameras.json"; }
  // Existing image/mask of camera `name` (any of .png .jpg .jpeg), or ""
  // if there is none (always "" without a `dir`).
  std::filesystem::path FindImage(const std::string& name) const;
  std::filesystem::path FindMask(const std::string& name) const;
  // "" without a `dir`.
  std::filesystem::path GtMeshPath() const {
    return dir.empty() ? std::filesystem::path() : dir / "gt" / "mesh.ply";
  }
  bool HasMask(int index) const;  // in memory or as a file
  // Existing GT depth (.tiff .tif .npy), or "".
  std::filesystem::path FindGtDepth(const std::string& name) const;

  // Colour image (BGR8) / mask (0 or 255) / GT depth of camera `index`,
  // undistorted when the camera has distortion, so that it matches
  // rig.cameras[index].Undistorted(). Throws Error if the file is missing,
  // undecodable, or its size differs from cameras.json.
  cv::Mat LoadImage(int index) const;
  cv::Mat LoadMask(int index) const;
  cv::Mat LoadGtDepth(int index) const;

  // The rig after undistortion: what the loaded images obey. The refined
  // rig when there is one.
  Rig UndistortedRig() const;
  // rig after undistortion, ignoring refined_rig.
  Rig GivenUndistortedRig() const;
};

// WORKDIR/cameras_refined.json, written by the coarse stage when it refined
// the rig.
std::filesystem::path RefinedCamerasPath(const std::filesystem::path& workdir);

// Sets capture->refined_rig to `refined`. Throws Error naming `what` when
// its cameras are not the capture's (names, order, image sizes) or have
// distortion.
void SetRefinedRig(Rig refined, const std::string& what, Capture* capture);

// Sets capture->refined_rig from `cameras_path` (e.g. RefinedCamerasPath of
// a work directory) when it exists, clears it otherwise; returns whether it
// set it. Throws Error naming the file when it is broken or its cameras are
// not the capture's (names, order, image sizes) or have distortion.
bool UseRefinedRig(const std::filesystem::path& cameras_path,
                   Capture* capture);

// Reads DIR/cameras.json; images and masks are found on demand.
Capture ReadCapture(const std::filesystem::path& dir);

// DIR/<name>.png|.jpg|.jpeg, the first that exists, or "".
std::filesystem::path FindImageFile(const std::filesystem::path& dir,
                                    const std::string& name);

// Paths where a writer puts camera `name`'s files.
std::filesystem::path ImageWritePath(const std::filesystem::path& dir,
                                     const std::string& name);
std::filesystem::path MaskWritePath(const std::filesystem::path& dir,
                                    const std::string& name);
std::filesystem::path GtDepthWritePath(const std::filesystem::path& dir,
                                       const std::string& name);

}  // namespace diffustereo
