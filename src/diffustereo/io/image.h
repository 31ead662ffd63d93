// Image reading and atomic writing with clear errors.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

namespace diffustereo {

// 8-bit BGR colour image; throws Error naming the file if missing or not
// decodable.
cv::Mat ReadColorImage(const std::filesystem::path& path);
// 8-bit single channel, values 0 or 255 (thresholded at 128: JPEG masks).
// Colour masks are converted to grey first.
cv::Mat ReadMaskImage(const std::filesystem::path& path);
// 8-bit single channel as stored (label maps such as the coarse stage's
// status maps).
cv::Mat ReadGreyImage(const std::filesystem::path& path);
// Float32 single-channel map (depth in metres) from .tiff/.tif (32-bit float)
// or .npy; throws Error if the file is not single-channel float.
cv::Mat ReadFloatMap(const std::filesystem::path& path);

// Writes via a temp file and rename; the format comes from the extension.
// Float maps go to .tiff (32-bit float) or .npy.
void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace diffustereo
