#include "diffustereo/io/image.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/imgcodecs.hpp>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

TEST(Image, FloatTiffIsLosslessCompressedAndOpenCvReadable) {
  const fs::path dir = TestDir("tiff");
  cv::Mat depth = cv::Mat::zeros(512, 400, CV_32F);
  cv::randu(depth(cv::Rect(150, 50, 100, 400)), 1.5, 3.5);
  depth.at<float>(3, 7) = 1e-7f;  // tiny values survive
  WriteImageAtomic(dir / "d.tiff", depth);
  const cv::Mat read =
      cv::imread((dir / "d.tiff").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(read.type(), CV_32F);
  EXPECT_EQ(cv::norm(read, depth, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(ReadFloatMap(dir / "d.tiff"), depth, cv::NORM_INF), 0.0);
  // Mostly zeros: much smaller than the raw 4 bytes per pixel.
  EXPECT_LT(fs::file_size(dir / "d.tiff"), 512u * 400u * 4u / 3u);
}

// Users open the maps with Debian's python3-tifffile, which has no
// imagecodecs (installed by scripts/setup.sh): it must decode them exactly.
TEST(Image, FloatTiffReadsWithPlainTifffile) {
  const fs::path dir = TestDir("tifffile");
  cv::Mat depth = cv::Mat::zeros(300, 200, CV_32F);
  cv::randu(depth(cv::Rect(50, 40, 90, 200)), -2.0, 3.5);
  WriteImageAtomic(dir / "d.tiff", depth);
  WriteImageAtomic(dir / "d.npy", depth);
  const std::string command =
      "/usr/bin/python3 -c \"import sys, numpy, tifffile; a = "
      "tifffile.imread(sys.argv[1]);"
      " b = numpy.load(sys.argv[2]); print(a.dtype, a.shape, (a != "
      "b).sum())\" " +
      (dir / "d.tiff").string() + " " + (dir / "d.npy").string() + " 2>&1";
  FILE* pipe = ::popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buffer[256];
  while (std::fgets(buffer, sizeof buffer, pipe)) out += buffer;
  ASSERT_EQ(::pclose(pipe), 0)
      << out << "(scripts/setup.sh installs python3-tifffile)";
  EXPECT_EQ(out, "float32 (300, 200) 0\n");
}

TEST(Image, FloatNpyRoundTrip) {
  const fs::path dir = TestDir("npy");
  cv::Mat map(20, 30, CV_32F);
  cv::randu(map, -1, 1);
  WriteImageAtomic(dir / "m.npy", map);
  EXPECT_EQ(cv::norm(ReadFloatMap(dir / "m.npy"), map, cv::NORM_INF), 0.0);
}

TEST(Image, CorruptImageNamesTheFile) {
  const fs::path dir = TestDir("corrupt");
  WriteFileAtomic(dir / "bad.png", std::string("\x89PNG\r\n\x1a\nnot really"));
  try {
    ReadColorImage(dir / "bad.png");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.png"), std::string::npos);
  }
}

}  // namespace
}  // namespace diffustereo
