#include "diffustereo/io/image.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/float_tiff.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace {
// libjpeg decodes a JPEG cut short with grey rows and only a warning: refuse
// one whose last scan (SOS, FF DA) is not followed by the end marker (FF D9).
// Entropy-coded data cannot hold FF D9 (FF is stuffed), so this is exact.
bool JpegComplete(const std::string& bytes) {
  const size_t sos = bytes.rfind("\xFF\xDA");
  return bytes.size() >= 4 && bytes.compare(0, 2, "\xFF\xD8") == 0 &&
         sos != std::string::npos &&
         bytes.find("\xFF\xD9", sos) != std::string::npos;
}

// One read of the file (clear errors), then decode from memory.
cv::Mat ReadAny(const fs::path& path, int flags, const char* what) {
  RequireFile(path, what);
  const std::string bytes = ReadFile(path);
  const std::string ext = LowerExtension(path);
  if ((ext == ".jpg" || ext == ".jpeg") && !JpegComplete(bytes))
    Fail("{}: cannot decode {} (truncated or corrupt JPEG: no end marker)",
         path.string(), what);
  cv::Mat image;
  try {
    image = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U,
                                 const_cast<char*>(bytes.data())),
                         flags);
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

cv::Mat ReadGreyImage(const fs::path& path) {
  return ReadAny(path, cv::IMREAD_GRAYSCALE, "grey image");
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
  // Encode in memory, then one checked write: OpenCV's file writers do not
  // report a full disk.
  std::vector<uchar> bytes;
  bool ok = false;
  try {
    ok = cv::imencode(ext, image, bytes);
  } catch (const cv::Exception& e) {
    Fail("{}: cannot encode image ({})", path.string(), e.what());
  }
  if (!ok) Fail("{}: cannot encode image", path.string());
  WriteFileAtomic(path, std::string(bytes.begin(), bytes.end()));
}

}  // namespace diffustereo
