#include "diffustereo/io/capture.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

Camera MakeCamera(const std::string& name, double yaw_deg, bool distorted) {
  Camera c;
  c.name = name;
  c.width = 64;
  c.height = 48;
  c.K << 70.123456789012345, 0, 31.7, 0, 71.25, 23.3, 0, 0, 1;
  c.R = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY())
            .toRotationMatrix() *
        Eigen::AngleAxisd(0.1, Eigen::Vector3d(1, 2, 3).normalized())
            .toRotationMatrix();
  c.t = Eigen::Vector3d(0.1, -0.2 / 3, 2.5 + yaw_deg / 1000);
  if (distorted) c.dist << -0.21, 0.034, 1e-3, -2e-4, 1.0 / 3e3;
  return c;
}

// One camera's JSON with the given field texts.
std::string CameraJson(
    const std::string& width = "64",
    const std::string& K = "[[100, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
    const std::string& R = "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
    const std::string& t = "[0, 0, 2]", const std::string& name = "cam0") {
  return "{\"name\": \"" + name + "\", \"width\": " + width +
         ", \"height\": 48, \"K\": " + K + ", \"R\": " + R + ", \"t\": " + t +
         "}";
}

std::string RigJson(const std::string& cameras) {
  return "{\"version\": 1, \"cameras\": [" + cameras + "]}";
}

void ExpectSameCamera(const Camera& a, const Camera& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_LT((a.K - b.K).cwiseAbs().maxCoeff(), 1e-12) << a.name;
  EXPECT_LT((a.R - b.R).cwiseAbs().maxCoeff(), 1e-12) << a.name;
  EXPECT_LT((a.t - b.t).cwiseAbs().maxCoeff(), 1e-12) << a.name;
  EXPECT_LT((a.dist - b.dist).cwiseAbs().maxCoeff(), 1e-12) << a.name;
}

TEST(CaptureJson, RoundTripExact) {
  Rig rig;
  rig.cameras = {MakeCamera("cam0", 0, false), MakeCamera("cam1", 45, true),
                 MakeCamera("side view", 90, false)};
  const fs::path path = TestDir() / "cameras.json";
  WriteCamerasJson(rig, path);
  const Rig back = ReadCamerasJson(path);
  ASSERT_EQ(back.cameras.size(), rig.cameras.size());
  for (size_t i = 0; i < rig.cameras.size(); ++i)
    ExpectSameCamera(back.cameras[i], rig.cameras[i]);
  EXPECT_FALSE(back.cameras[0].HasDistortion());
  EXPECT_TRUE(back.cameras[1].HasDistortion());
}

TEST(CaptureJson, FlatMatricesAndFourDistortionTermsAccepted) {
  const Rig rig = ParseCamerasJson(
      RigJson("{\"name\": \"a\", \"width\": 64, \"height\": 48, \"K\": [100, "
              "0, 31.5, 0, 100, 23.5, 0, 0, 1], \"R\": [1, 0, 0, 0, 1, 0, 0, "
              "0, 1], \"t\": [0, 0, 2], \"dist\": [-0.1, 0.01, 0, 0]}"),
      "flat.json");
  ASSERT_EQ(rig.cameras.size(), 1u);
  EXPECT_DOUBLE_EQ(rig.cameras[0].K(0, 2), 31.5);
  EXPECT_DOUBLE_EQ(rig.cameras[0].dist[0], -0.1);
  EXPECT_DOUBLE_EQ(rig.cameras[0].dist[4], 0);
}

TEST(CaptureJson, BrokenJsonNamesFile) {
  const fs::path path = TestDir() / "cameras.json";
  WriteFileAtomic(path, RigJson(CameraJson()).substr(0, 40));
  const std::string message = ErrorOf([&] { ReadCamerasJson(path); });
  EXPECT_TRUE(Contains(message, path.string())) << message;
  EXPECT_TRUE(Contains(message, "JSON")) << message;
}

TEST(CaptureJson, WrongTypesRejected) {
  const std::string width = ErrorOf(
      [] { ParseCamerasJson(RigJson(CameraJson("\"100\"")), "w.json"); });
  EXPECT_TRUE(Contains(width, "w.json")) << width;
  EXPECT_TRUE(Contains(width, "cam0")) << width;
  EXPECT_TRUE(Contains(width, "width")) << width;

  const std::string k8 = ErrorOf([] {
    ParseCamerasJson(
        RigJson(CameraJson("64", "[100, 0, 31.5, 0, 100, 23.5, 0, 0]")),
        "k.json");
  });
  EXPECT_TRUE(Contains(k8, "k.json")) << k8;
  EXPECT_TRUE(Contains(k8, "'K'")) << k8;
  EXPECT_TRUE(Contains(k8, "3x3")) << k8;

  EXPECT_THROW(ParseCamerasJson(RigJson(CameraJson("64.5")), "f.json"), Error);
  EXPECT_THROW(ParseCamerasJson(RigJson(CameraJson("64",
                                                   "[[100, 0, 31.5], "
                                                   "[0, 100, 23.5]]")),
                                "rows.json"),
               Error);
  EXPECT_THROW(
      ParseCamerasJson(
          RigJson(CameraJson("64",
                             "[[100, 0, 31.5], [0, 100, "
                             "23.5], [0, 0, 1]]",
                             "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[0, 0]")),
          "t.json"),
      Error);
  EXPECT_THROW(ParseCamerasJson("[1, 2]", "array.json"), Error);
  EXPECT_THROW(ParseCamerasJson("{\"cameras\": [{\"width\": 3}]}", "n.json"),
               Error);
}

TEST(CaptureJson, NonPositiveFocalRejected) {
  for (const char* K : {"[[0, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
                        "[[100, 0, 31.5], [0, -5, 23.5], [0, 0, 1]]"}) {
    const std::string message = ErrorOf(
        [&] { ParseCamerasJson(RigJson(CameraJson("64", K)), "f.json"); });
    EXPECT_TRUE(Contains(message, "focal")) << message;
    EXPECT_TRUE(Contains(message, "cam0")) << message;
    EXPECT_TRUE(Contains(message, "f.json")) << message;
  }
}

TEST(CaptureJson, NonRotationRejected) {
  const std::string message = ErrorOf([] {
    ParseCamerasJson(
        RigJson(CameraJson("64", "[[100, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
                           "[[1.01, 0, 0], [0, 1, 0], [0, 0, 1]]")),
        "r.json");
  });
  EXPECT_TRUE(Contains(message, "rotation")) << message;
  EXPECT_TRUE(Contains(message, "cam0")) << message;
  // A reflection (det -1) is not a rotation either.
  const std::string reflection = ErrorOf([] {
    ParseCamerasJson(
        RigJson(CameraJson("64", "[[100, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
                           "[[-1, 0, 0], [0, 1, 0], [0, 0, 1]]")),
        "r.json");
  });
  EXPECT_TRUE(Contains(reflection, "rotation")) << reflection;
}

TEST(CaptureJson, NonNumberRejected) {
  // JSON has no NaN: a writer that emits "NaN" or null must be refused.
  for (const char* t : {"[0, \"NaN\", 2]", "[0, null, 2]"}) {
    const std::string message = ErrorOf([&] {
      ParseCamerasJson(RigJson(CameraJson(
                           "64", "[[100, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
                           "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", t)),
                       "nan.json");
    });
    EXPECT_TRUE(Contains(message, "nan.json")) << message;
    EXPECT_TRUE(Contains(message, "'t'")) << message;
    EXPECT_TRUE(Contains(message, "number")) << message;
  }
  // A bare NaN token is not JSON at all.
  EXPECT_THROW(
      ParseCamerasJson(RigJson(CameraJson(
                           "64", "[[100, 0, 31.5], [0, 100, 23.5], [0, 0, 1]]",
                           "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[0, NaN, 2]")),
                       "nan.json"),
      Error);
}

TEST(CaptureCamera, CheckRejectsNaN) {
  Camera c = MakeCamera("cam0", 0, false);
  EXPECT_NO_THROW(c.Check());
  c.t.y() = std::numeric_limits<double>::quiet_NaN();
  const std::string message = ErrorOf([&] { c.Check(); });
  EXPECT_TRUE(Contains(message, "cam0")) << message;
  EXPECT_TRUE(Contains(message, "NaN")) << message;
  c = MakeCamera("cam0", 0, true);
  c.dist[1] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(c.Check(), Error);
}

TEST(CaptureJson, DuplicateNamesRejected) {
  const std::string message = ErrorOf([] {
    ParseCamerasJson(RigJson(CameraJson() + ", " + CameraJson()), "dup.json");
  });
  EXPECT_TRUE(Contains(message, "dup.json")) << message;
  EXPECT_TRUE(Contains(message, "cam0")) << message;
  EXPECT_TRUE(Contains(message, "twice")) << message;
  EXPECT_THROW(ParseCamerasJson(RigJson(""), "empty.json"), Error);
}

TEST(CaptureDir, MissingCamerasJsonNamesPath) {
  const fs::path dir = TestDir();
  const std::string message = ErrorOf([&] { ReadCapture(dir); });
  EXPECT_TRUE(Contains(message, (dir / "cameras.json").string())) << message;
  const std::string no_dir = ErrorOf([&] { ReadCapture(dir / "absent"); });
  EXPECT_TRUE(Contains(no_dir, (dir / "absent").string())) << no_dir;
}

// A capture with one camera of `camera`'s size.
Capture WriteCapture(const fs::path& dir, const Camera& camera) {
  Rig rig;
  rig.cameras = {camera};
  WriteCamerasJson(rig, dir / "cameras.json");
  return ReadCapture(dir);
}

TEST(CaptureDir, LoadImageRoundTripAndWrongSize) {
  const fs::path dir = TestDir();
  const Capture capture = WriteCapture(dir, MakeCamera("cam0", 0, false));
  const std::string missing = ErrorOf([&] { capture.LoadImage(0); });
  EXPECT_TRUE(Contains(missing, "cam0")) << missing;

  cv::Mat image(48, 64, CV_8UC3);
  cv::randu(image, 0, 255);
  WriteImageAtomic(ImageWritePath(dir, "cam0"), image);
  const cv::Mat loaded = capture.LoadImage(0);
  ASSERT_EQ(loaded.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(loaded, image, cv::NORM_INF), 0);
  EXPECT_EQ(capture.FindImage("cam0"), ImageWritePath(dir, "cam0"));

  const fs::path wrong = ImageWritePath(dir, "cam0");
  WriteImageAtomic(wrong, cv::Mat(47, 64, CV_8UC3, cv::Scalar::all(9)));
  const std::string message = ErrorOf([&] { capture.LoadImage(0); });
  EXPECT_TRUE(Contains(message, wrong.string())) << message;
  EXPECT_TRUE(Contains(message, "cameras.json")) << message;
  EXPECT_TRUE(Contains(message, "64x47")) << message;

  WriteFileAtomic(wrong, std::string("not a png"));
  const std::string corrupt = ErrorOf([&] { capture.LoadImage(0); });
  EXPECT_TRUE(Contains(corrupt, wrong.string())) << corrupt;
}

TEST(CaptureInMemory, ImagesAndMasksComeFromMemoryAndAreChecked) {
  Capture capture;  // no directory: nothing is looked up on disk
  capture.rig.cameras = {MakeCamera("cam0", 0, false)};
  const Camera& cam = capture.rig.cameras[0];
  cv::Mat image(cam.height, cam.width, CV_8UC3);
  cv::randu(image, 0, 255);
  capture.images = {image};
  EXPECT_FALSE(capture.HasMask(0));
  capture.masks = {cv::Mat(cam.height, cam.width, CV_8UC1, cv::Scalar(255))};
  EXPECT_TRUE(capture.HasMask(0));
  EXPECT_TRUE(capture.GtMeshPath().empty());
  EXPECT_TRUE(capture.FindGtDepth("cam0").empty());
  cv::Mat loaded = capture.LoadImage(0);
  EXPECT_EQ(cv::norm(loaded, image, cv::NORM_INF), 0);
  loaded.setTo(0);  // a copy: the capture keeps its image
  EXPECT_GT(cv::norm(capture.LoadImage(0), cv::NORM_INF), 0);
  EXPECT_EQ(capture.LoadMask(0).at<uint8_t>(0, 0), 255);

  capture.images = {image(cv::Rect(0, 0, cam.width - 1, cam.height))};
  const std::string size = ErrorOf([&] { capture.LoadImage(0); });
  EXPECT_TRUE(Contains(size, "cam0") && Contains(size, "63x48")) << size;
  capture.masks = {cv::Mat(cam.height, cam.width, CV_32F)};
  const std::string type = ErrorOf([&] { capture.LoadMask(0); });
  EXPECT_TRUE(Contains(type, "mask of camera 'cam0'")) << type;
  capture.masks.push_back(capture.masks[0]);
  const std::string count = ErrorOf([&] { capture.LoadMask(0); });
  EXPECT_TRUE(Contains(count, "2 masks for 1 cameras")) << count;
}

TEST(CaptureDir, MaskThresholded) {
  const fs::path dir = TestDir();
  const Capture capture = WriteCapture(dir, MakeCamera("cam0", 0, false));
  cv::Mat grey(48, 64, CV_8UC1, cv::Scalar(50));
  grey(cv::Rect(0, 0, 32, 48)).setTo(200);
  grey.at<uint8_t>(5, 40) = 128;  // the threshold itself counts as person
  grey.at<uint8_t>(6, 40) = 127;
  WriteImageAtomic(MaskWritePath(dir, "cam0"), grey);
  const cv::Mat mask = capture.LoadMask(0);
  ASSERT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(mask.at<uint8_t>(10, 10), 255);
  EXPECT_EQ(mask.at<uint8_t>(10, 50), 0);
  EXPECT_EQ(mask.at<uint8_t>(5, 40), 255);
  EXPECT_EQ(mask.at<uint8_t>(6, 40), 0);

  // A JPEG mask with compression noise around 0 and 255 comes back binary.
  fs::remove(MaskWritePath(dir, "cam0"));
  cv::Mat jpeg_src(48, 64, CV_8UC1, cv::Scalar(0));
  cv::circle(jpeg_src, {32, 24}, 15, cv::Scalar(255), -1);
  const fs::path jpg = dir / "masks" / "cam0.jpg";
  ASSERT_TRUE(
      cv::imwrite(jpg.string(), jpeg_src, {cv::IMWRITE_JPEG_QUALITY, 40}));
  const cv::Mat jpeg = capture.LoadMask(0);
  EXPECT_EQ(cv::countNonZero((jpeg != 0) & (jpeg != 255)), 0);
  EXPECT_EQ(jpeg.at<uint8_t>(24, 32), 255);
  EXPECT_EQ(jpeg.at<uint8_t>(2, 2), 0);
}

TEST(CaptureDir, UndistortsAtLoad) {
  Camera camera;
  camera.name = "lens";
  camera.width = 80;
  camera.height = 60;
  camera.K << 50, 0, 39.5, 0, 50, 29.5, 0, 0, 1;
  camera.t = Eigen::Vector3d(0, 0, 2);
  camera.dist << -0.2, 0, 0, 0, 0;
  const fs::path dir = TestDir();
  const Capture capture = WriteCapture(dir, camera);

  // A dot seen at undistorted pixel `u` lands at the distorted pixel `d`.
  const Eigen::Vector2d u(68, 50);
  const Eigen::Vector2d d =
      camera.PixelFromNormalized(camera.Undistorted().NormalizedFromPixel(u));
  ASSERT_GT((d - u).norm(), 2.0);  // the test would be void otherwise
  cv::Mat image(60, 80, CV_8UC3, cv::Scalar::all(0));
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const double r2 = (x - d.x()) * (x - d.x()) + (y - d.y()) * (y - d.y());
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b::all(cv::saturate_cast<uint8_t>(255 * std::exp(-r2 / 2.0)));
    }
  WriteImageAtomic(ImageWritePath(dir, "lens"), image);

  const cv::Mat loaded = capture.LoadImage(0);
  ASSERT_EQ(loaded.size(), image.size());
  double sum = 0, sx = 0, sy = 0;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const double w = loaded.at<cv::Vec3b>(y, x)[1];
      if (w < 8) continue;  // ignore interpolation dust
      sum += w;
      sx += w * x;
      sy += w * y;
    }
  ASSERT_GT(sum, 0);
  const Eigen::Vector2d centroid(sx / sum, sy / sum);
  EXPECT_LT((centroid - u).norm(), 0.5)
      << "dot at " << centroid.transpose() << ", expected " << u.transpose()
      << " (distorted at " << d.transpose() << ")";
  // The undistorted rig carries no distortion.
  EXPECT_FALSE(capture.UndistortedRig().cameras[0].HasDistortion());
}

TEST(CaptureDir, RefinedRigReplacesTheUndistortedRigNotTheImages) {
  const fs::path dir = TestDir();
  const Camera given = MakeCamera("cam0", 0, true);
  Capture capture = WriteCapture(dir, given);
  cv::Mat image(48, 64, CV_8UC3);
  cv::randu(image, 0, 255);
  WriteImageAtomic(ImageWritePath(dir, "cam0"), image);
  const cv::Mat before = capture.LoadImage(0);

  // No file: the given rig, and an earlier refined rig is dropped.
  const fs::path work = dir / "work";
  capture.refined_rig.cameras = {given.Undistorted()};
  EXPECT_FALSE(UseRefinedRig(RefinedCamerasPath(work), &capture));
  EXPECT_TRUE(capture.refined_rig.cameras.empty());

  Rig refined;
  refined.cameras = {MakeCamera("cam0", 0.05, false)};
  refined.cameras[0].K(0, 0) *= 1.01;
  WriteCamerasJson(refined, RefinedCamerasPath(work));
  ASSERT_TRUE(UseRefinedRig(RefinedCamerasPath(work), &capture));
  ExpectSameCamera(capture.UndistortedRig().cameras[0], refined.cameras[0]);
  ExpectSameCamera(capture.GivenUndistortedRig().cameras[0],
                   given.Undistorted());
  // The images are undistorted with the given camera, as before.
  EXPECT_EQ(cv::norm(capture.LoadImage(0), before, cv::NORM_INF), 0);

  // Not the capture's cameras: named, and nothing is set.
  auto error_with = [&](const Camera& c) {
    Rig wrong;
    wrong.cameras = {c};
    WriteCamerasJson(wrong, RefinedCamerasPath(work));
    const std::string message =
        ErrorOf([&] { UseRefinedRig(RefinedCamerasPath(work), &capture); });
    EXPECT_TRUE(capture.refined_rig.cameras.empty());
    EXPECT_TRUE(Contains(message, RefinedCamerasPath(work).string()))
        << message;
    return message;
  };
  EXPECT_TRUE(Contains(error_with(MakeCamera("other", 0, false)), "other"));
  Camera small = MakeCamera("cam0", 0, false);
  small.width = 32;
  EXPECT_TRUE(Contains(error_with(small), "32x48"));
  EXPECT_TRUE(Contains(error_with(given), "distortion"));
  Rig two;
  two.cameras = {given.Undistorted(), MakeCamera("cam1", 40, false)};
  const std::string count =
      ErrorOf([&] { SetRefinedRig(two, "two.json", &capture); });
  EXPECT_TRUE(Contains(count, "two.json")) << count;
  EXPECT_TRUE(Contains(count, "2 cameras")) << count;
  Rig broken;
  broken.cameras = {given.Undistorted()};
  broken.cameras[0].K(0, 0) = 0;
  const std::string focal =
      ErrorOf([&] { SetRefinedRig(broken, "broken.json", &capture); });
  EXPECT_TRUE(Contains(focal, "broken.json")) << focal;
  EXPECT_TRUE(capture.refined_rig.cameras.empty());
}

}  // namespace
}  // namespace diffustereo
