#include "diffustereo/io/float_tiff.h"

#include <tiffio.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {

void WriteFloatTiff(const std::filesystem::path& path, const cv::Mat& map) {
  DS_CHECK(map.type() == CV_32F);
  TIFFSetWarningHandler(nullptr);
  TIFF* tif = TIFFOpen(path.c_str(), "w");
  if (!tif) Fail("{}: cannot open for writing", path.string());
  const int rows_per_strip = 64;
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(map.cols));
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(map.rows));
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 32);
  TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_IEEEFP);
  TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
  // No predictor: tifffile without the (unpackaged) imagecodecs decodes
  // plain deflate only; the maps are mostly zeros, which deflate removes.
  TIFFSetField(tif, TIFFTAG_ZIPQUALITY, 6);
  TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, rows_per_strip);
  bool ok = true;
  std::vector<float> row(map.cols);
  for (int y = 0; y < map.rows && ok; ++y) {
    // libtiff may modify the buffer it is given, so pass a copy.
    const float* src = map.ptr<float>(y);
    row.assign(src, src + map.cols);
    ok = TIFFWriteScanline(tif, row.data(), static_cast<uint32_t>(y), 0) == 1;
  }
  // Flush reports a failed write of the last strip or the directory.
  errno = 0;
  ok = ok && TIFFFlush(tif) == 1;
  const int error = errno;
  TIFFClose(tif);
  if (!ok)
    Fail("{}: TIFF write failed ({})", path.string(),
         error ? std::strerror(error) : "disk full?");
}

}  // namespace diffustereo
