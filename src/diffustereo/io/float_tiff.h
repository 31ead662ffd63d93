// Float32 single-channel TIFF with lossless deflate compression and no
// predictor (libtiff): depth and flow maps are mostly zeros around the
// person, so this cuts them several-fold. OpenCV (IMREAD_UNCHANGED), GDAL and
// a plain tifffile (without imagecodecs) read it.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>

namespace diffustereo {

// `map` must be CV_32F. Written to `path` as given (callers make it atomic).
void WriteFloatTiff(const std::filesystem::path& path, const cv::Mat& map);

}  // namespace diffustereo
