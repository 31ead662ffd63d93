#include "diffustereo/io/image.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/float_tiff.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace {
cv::Mat ReadAny(const fs::path& path, int flags, const char* what) {
  RequireFile(path, what);
  cv::Mat image;
  try {
    image = cv::imread(path.string(), flags);
  } catch (const cv::Exception& e) {
    Fail("{}: cannot decode {} ({})", path.string(), what, e.what());
  }
  if (image.empty())
    Fail("{}: cannot decode {} (corrupt or unsupported format)", path.string(),
         what);
  return image;
}
}  // namespace

cv::Mat ReadColorImage(const fs::path& path) {
  return ReadAny(path, cv::IMREAD_COLOR, "image");
}

cv::Mat ReadMaskImage(const fs::path& path) {
  cv::Mat grey = ReadAny(path, cv::IMREAD_GRAYSCALE, "mask");
  cv::Mat mask;
  cv::threshold(grey, mask, 127, 255, cv::THRESH_BINARY);
  return mask;
}

cv::Mat ReadFloatMap(const fs::path& path) {
  cv::Mat map;
  if (LowerExtension(path) == ".npy") {
    const NpyArray array = ReadNpy(path);
    if (array.shape.size() != 2)
      Fail("{}: expected a 2-D array (H x W), got {} dimensions", path.string(),
           array.shape.size());
    map.create(static_cast<int>(array.shape[0]),
               static_cast<int>(array.shape[1]), CV_32F);
    for (size_t i = 0; i < array.data.size(); ++i)
      map.ptr<float>()[i] = static_cast<float>(array.data[i]);
  } else {
    map = ReadAny(path, cv::IMREAD_UNCHANGED, "float map");
    if (map.type() != CV_32F)
      Fail("{}: expected a single-channel 32-bit float image", path.string());
  }
  if (!cv::checkRange(map))
    Fail("{}: float map contains NaN or Inf", path.string());
  return map;
}

void WriteImageAtomic(const fs::path& path, const cv::Mat& image) {
  DS_CHECK(!image.empty());
  if (LowerExtension(path) == ".npy") {
    DS_CHECK(image.type() == CV_32F);
    const cv::Mat contiguous = image.isContinuous() ? image : image.clone();
    WriteNpyFloat32(
        path, contiguous.ptr<float>(),
        {static_cast<size_t>(image.rows), static_cast<size_t>(image.cols)});
    return;
  }
  const std::string ext = LowerExtension(path);
  if (image.type() == CV_32F && (ext == ".tiff" || ext == ".tif")) {
    WriteFileAtomic(path,
                    [&](const fs::path& tmp) { WriteFloatTiff(tmp, image); });
    return;
  }
  WriteFileAtomic(path, [&](const fs::path& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp.string(), image);
    } catch (const cv::Exception& e) {
      Fail("{}: cannot write image ({})", path.string(), e.what());
    }
    if (!ok) Fail("{}: cannot write image", path.string());
  });
}

}  // namespace diffustereo
