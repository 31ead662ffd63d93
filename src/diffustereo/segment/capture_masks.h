// `masks`: a capture's person masks from clean plates of the empty stage or
// from a green screen, written as CAPTURE/masks/<camera>.png.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "diffustereo/io/capture.h"
#include "diffustereo/segment/person_mask.h"

namespace diffustereo {

struct CaptureMasksOptions {
  // One plate per camera, <name>.png|jpg|jpeg, the size of its image.
  std::filesystem::path background_dir;
  bool chroma = false;               // green screen instead of plates
  std::optional<cv::Vec3d> key_bgr;  // chroma: default the border's colour
  std::filesystem::path output_dir;  // "" = CAPTURE/masks
  bool force = false;                // overwrite existing masks
  PersonMaskOptions mask;
  // Plates or a chroma key were asked for.
  bool Enabled() const { return chroma || !background_dir.empty(); }
  void Check() const;
};

struct ViewMask {
  std::string camera;
  PersonMaskStats stats;
  std::optional<double> iou;  // against the reference mask, when given
};

// Computes every camera's mask (in the image's own, distorted geometry),
// then writes them all; nothing is written if any view fails. With
// `reference_dir` (masks to compare with, same names), fills ViewMask::iou.
// Throws Error naming the file: missing or wrongly sized plate, a plate equal
// to its image, no person found, existing masks without `force`.
std::vector<ViewMask> WriteCaptureMasks(
    const Capture& capture, const CaptureMasksOptions& options,
    const std::filesystem::path& reference_dir = {});

// True when the capture has a mask for none of its cameras.
bool CaptureHasNoMasks(const Capture& capture);

}  // namespace diffustereo
