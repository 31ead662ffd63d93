// What `diffustereo info` prints: cameras, ring order, neighbour pairs and
// which files a capture has.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "diffustereo/io/capture.h"

namespace diffustereo {

// JSON: {"dir", "cameras": [{"name", "width", "height", "fx", "fy", "cx",
// "cy", "distortion", "center_m": [x,y,z], "azimuth_deg", "image", "mask",
// "gt_depth"}], "ring_order": [names], "subject_center_m", "up",
// "pair_angles_deg": [min, max], "pairs": [{"m", "n", "angle_deg",
// "baseline_m", "stereo"}] (stereo partners in [min, max] (see
// ChooseStereoPartners), then the ring neighbours outside it, stereo =
// false), "without_partner": [names], "gt_mesh"}.
nlohmann::json DescribeCapture(const Capture& capture, double min_pair_deg = 20,
                               double max_pair_deg = 50);
// Human-readable tables of the same.
std::string FormatCaptureInfo(const nlohmann::json& info);

}  // namespace diffustereo
