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
// "pairs": [{"m", "n", "angle_deg", "baseline_m"}], "gt_mesh"}.
nlohmann::json DescribeCapture(const Capture& capture);
// Human-readable tables of the same.
std::string FormatCaptureInfo(const nlohmann::json& info);

}  // namespace diffustereo
