#include "diffustereo/io/capture_info.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "diffustereo/geometry/primitives.h"

namespace diffustereo {
namespace {

TEST(CaptureInfo, DescribesRingPairsAndFiles) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("ds_info_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  RingRigOptions ring;
  ring.num_cameras = 6;
  ring.width = 40;
  ring.height = 30;
  ring.height_m = ring.target.y();  // level ring: pair angle = 60 degrees
  ring.radius_m = 2.0;
  Capture capture;
  capture.dir = dir;
  capture.rig = MakeRingRig(ring);
  WriteCamerasJson(capture.rig, capture.CamerasPath());
  std::filesystem::create_directories(dir / "images");
  cv::imwrite((dir / "images" / "cam03.jpg").string(),
              cv::Mat::zeros(30, 40, CV_8UC3));

  const nlohmann::json info = DescribeCapture(ReadCapture(dir));
  ASSERT_EQ(info["cameras"].size(), 6u);
  ASSERT_EQ(info["pairs"].size(), 12u);
  for (const auto& pair : info["pairs"]) {
    EXPECT_NEAR(pair["angle_deg"].get<double>(), 60.0, 1e-9);
    EXPECT_NEAR(pair["baseline_m"].get<double>(), 2.0, 1e-9);
  }
  EXPECT_EQ(info["ring_order"][1].get<std::string>(), "cam01");
  EXPECT_TRUE(info["cameras"][3]["image"].get<bool>());
  EXPECT_FALSE(info["cameras"][2]["image"].get<bool>());
  EXPECT_FALSE(info["gt_mesh"].get<bool>());
  EXPECT_NE(FormatCaptureInfo(info).find("60.00°"), std::string::npos);
}

}  // namespace
}  // namespace diffustereo
