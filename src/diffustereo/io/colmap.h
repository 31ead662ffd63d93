// COLMAP text models (cameras.txt, images.txt, points3D.txt) <-> Rig.
//
// COLMAP stores world->camera poses like we do (x_cam = R x_world + t, with R
// as the quaternion QW QX QY QZ) but puts pixel centres at +0.5: a COLMAP
// principal point cx is our cx + 0.5. Reading subtracts 0.5, writing adds it.
//
// Building a capture directory from a COLMAP workspace is ImportColmap in
// diffustereo_layout.h.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "diffustereo/geometry/rig.h"

namespace diffustereo {

struct ColmapModel {
  // One camera per image of images.txt, in file order. Camera::name is the
  // stem of the image NAME ("frames/cam03.jpg" -> "cam03"); if two stems
  // collide, the NAME without extension with '/' replaced by '_'
  // ("cam0/0001.png" -> "cam0_0001").
  Rig rig;
  // NAME as written in images.txt (relative to the image folder), same order
  // as rig.cameras: where the image files are.
  std::vector<std::string> image_names;
};

// Reads `model_dir`/cameras.txt and images.txt. Camera models: SIMPLE_PINHOLE,
// PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, and FULL_OPENCV when k4 = k5 = k6 =
// 0. Image sizes come from cameras.txt. Throws Error naming the file and line
// on a missing file, a wrong field count, an unparsable or non-finite number,
// an unknown camera id or model, a non-positive focal or size, or a zero
// quaternion.
ColmapModel ReadColmapText(const std::filesystem::path& model_dir);

// Writes cameras.txt, images.txt and an empty points3D.txt into `model_dir`
// (created if needed), each atomically. One COLMAP camera per Camera: PINHOLE
// without distortion, OPENCV with (FULL_OPENCV if k3 != 0, which OPENCV
// cannot hold). NAME = <camera name>.png. COLMAP has no skew: a non-zero K(0,1)
// is dropped with a warning. Throws Error if the rig fails Rig::Check.
void WriteColmapText(const Rig& rig, const std::filesystem::path& model_dir);

}  // namespace diffustereo
