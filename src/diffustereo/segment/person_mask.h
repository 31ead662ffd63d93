// Person masks without a hand segmentation: from a clean plate of the empty
// stage (colour difference that tolerates the person's shadows) or from a
// green screen (chroma key), then clean-up, the largest components and a
// sub-pixel boundary from a local two-colour blend.
#pragma once

#include <opencv2/core.hpp>
#include <optional>

namespace diffustereo {

struct PersonMaskOptions {
  // Foreground where the colour differs from the background's (after any
  // darkening by a shadow) by more than this many noise sigmas.
  double color_sigmas = 6.0;
  // ... or is brighter than the plate by this many sigmas.
  double brighter_sigmas = 6.0;
  // A shadow keeps at least this share of the plate's brightness; darker is
  // the person.
  double min_shadow_brightness = 0.3;
  // A darkened region whose brightness ratio to the plate varies more than
  // this many noise sigmas in a 5x5 window carries a texture the plate does
  // not have: the person, not a shadow.
  double shadow_texture_sigmas = 4.0;
  // Chroma key: foreground where the colour's angle to the key colour
  // exceeds this (radians), or it is darker than min_shadow_brightness x key.
  double key_angle_rad = 0.15;
  int open_px = 1;   // morphological opening radius (noise specks)
  int close_px = 2;  // closing radius (cracks)
  // Components smaller than this share of the largest are dropped.
  double min_component_share = 0.02;
  // Enclosed background regions up to this share of the person that look
  // like shadow (darker than the plate, same colour) are filled: dark cloth.
  double max_hole_share = 0.02;
  bool grabcut = true;  // decide the ambiguous pixels by colour models
  int grabcut_iterations = 3;
  int band_px = 2;  // half-width of the sub-pixel boundary refinement
  void Check() const;
};

struct PersonMaskStats {
  double noise_sigma = 0;       // estimated sensor noise, 8-bit levels
  double foreground_share = 0;  // of the image
  double shadow_share = 0;      // darkened-background pixels, of the image
  int components_kept = 0, components_dropped = 0;
  int holes_filled = 0;
  int boundary_pixels_refined = 0;
};

// `image` and `plate`: H x W BGR8 of the same camera. Returns H x W CV_8U,
// 255 = person. Throws Error if the sizes differ, the plate equals the image
// (nothing to segment) or no person-sized region differs.
cv::Mat PersonMaskFromPlate(const cv::Mat& image, const cv::Mat& plate,
                            const PersonMaskOptions& options = {},
                            PersonMaskStats* stats = nullptr);

// Chroma key against `key_bgr` (8-bit levels); without one, the median
// colour of the image border (the screen must reach the edges). Throws Error
// if the border is not a saturated colour or no person-sized region differs.
cv::Mat PersonMaskFromChroma(const cv::Mat& image,
                             std::optional<cv::Vec3d> key_bgr = std::nullopt,
                             const PersonMaskOptions& options = {},
                             PersonMaskStats* stats = nullptr);

// Intersection over union of two masks (non-zero = in); 1 if both empty.
double MaskIoU(const cv::Mat& a, const cv::Mat& b);

}  // namespace diffustereo
