#include "diffustereo/io/diffustereo_layout.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// One view's parameters as written to the .npy files (row-major).
struct View {
  std::string name;
  std::vector<double> K;   // 9
  std::vector<double> Rt;  // 12 (3x4) or 16 (4x4)
  bool K_float32 = false;
  bool Rt_float32 = false;
};

View MakeView(const std::string& name, double yaw_deg, double focal,
              bool K_float32, bool Rt_float32, bool four_by_four) {
  View v;
  v.name = name;
  v.K = {focal, 0, 7.5, 0, focal * 1.01, 5.25, 0, 0, 1};
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  const Eigen::Vector3d t(0.1, -0.3, 2.0 + yaw_deg / 360);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) v.Rt.push_back(R(r, c));
    v.Rt.push_back(t[r]);
  }
  if (four_by_four) v.Rt.insert(v.Rt.end(), {0, 0, 0, 1});
  v.K_float32 = K_float32;
  v.Rt_float32 = Rt_float32;
  return v;
}

void WriteNpy(const fs::path& path, const std::vector<double>& values,
              const std::vector<size_t>& shape, bool float32) {
  if (float32) {
    const std::vector<float> f(values.begin(), values.end());
    WriteNpyFloat32(path, f.data(), shape);
  } else {
    WriteNpyFloat64(path, values.data(), shape);
  }
}

cv::Mat ViewImage(int width, int height, int seed) {
  cv::Mat image(height, width, CV_8UC3);
  cv::randu(image, seed, 200 + seed);
  return image;
}

// Binary person silhouette with JPEG-like grey noise around 0 and 255.
cv::Mat NoisyMask(int width, int height) {
  cv::Mat mask(height, width, CV_8UC1);
  cv::randu(mask, 0, 25);
  cv::Mat noise(height, width, CV_8UC1);
  cv::randu(noise, 0, 25);
  const cv::Rect person(width / 4, height / 4, width / 2, height / 2);
  mask(person) = 255 - noise(person);
  return mask;
}

void WriteView(const fs::path& src, const std::string& subject,
               const View& view, int width, int height, int seed,
               bool with_mask = true) {
  const fs::path img = src / "img" / subject;
  const fs::path mask = src / "mask" / subject;
  const fs::path param = src / "parameter" / subject;
  fs::create_directories(img);
  fs::create_directories(mask);
  ASSERT_TRUE(cv::imwrite((img / (view.name + ".png")).string(),
                          ViewImage(width, height, seed)));
  if (with_mask) {
    ASSERT_TRUE(cv::imwrite((mask / (view.name + ".jpg")).string(),
                            NoisyMask(width, height),
                            {cv::IMWRITE_JPEG_QUALITY, 90}));
  }
  WriteNpy(param / (view.name + "_intrinsic.npy"), view.K, {3, 3},
           view.K_float32);
  WriteNpy(param / (view.name + "_extrinsic.npy"), view.Rt,
           view.Rt.size() == 16 ? std::vector<size_t>{4, 4}
                                : std::vector<size_t>{3, 4},
           view.Rt_float32);
}

// Views "0", "2", "10" (numeric order differs from lexicographic), mixing
// float32 / float64 and 3x4 / 4x4 extrinsics.
std::vector<View> SubjectViews(double focal) {
  return {MakeView("10", 240, focal, false, false, true),
          MakeView("0", 0, focal, false, false, false),
          MakeView("2", 120, focal, true, true, false)};
}

fs::path TwoSubjectFixture(const fs::path& root) {
  const fs::path src = root / "dataset";
  int seed = 0;
  for (const View& v : SubjectViews(20))
    WriteView(src, "0042", v, 16, 12, seed++);
  for (const View& v : SubjectViews(30))
    WriteView(src, "0517", v, 20, 10, seed++);
  return src;
}

// The value a .npy holds after its float32 or float64 storage.
double Stored(double v, bool float32) {
  return float32 ? static_cast<double>(static_cast<float>(v)) : v;
}

TEST(DiffuStereoLayout, ImportsChosenSubject) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  ImportOptions options;
  options.subject = "0517";
  ImportDiffuStereo(src, root / "capture", options);

  const Capture capture = ReadCapture(root / "capture");
  ASSERT_EQ(capture.rig.cameras.size(), 3u);
  const std::vector<View> views = SubjectViews(30);
  const std::vector<int> order = {1, 2, 0};  // "0", "2", "10"
  for (int i = 0; i < 3; ++i) {
    const Camera& c = capture.rig.cameras[i];
    const View& v = views[order[i]];
    EXPECT_EQ(c.name, v.name);
    EXPECT_EQ(c.width, 20);  // from the image, not the other subject
    EXPECT_EQ(c.height, 10);
    EXPECT_FALSE(c.HasDistortion());
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(c.K(r, k), Stored(v.K[3 * r + k], v.K_float32)) << c.name;
        EXPECT_NEAR(c.R(r, k), Stored(v.Rt[4 * r + k], v.Rt_float32), 1e-12)
            << c.name;
      }
      EXPECT_NEAR(c.t[r], Stored(v.Rt[4 * r + 3], v.Rt_float32), 1e-12)
          << c.name;
    }
    // Images copied byte for byte.
    EXPECT_EQ(ReadFile(capture.FindImage(c.name)),
              ReadFile(src / "img" / "0517" / (c.name + ".png")));
    const cv::Mat image = capture.LoadImage(i);
    EXPECT_EQ(image.size(), cv::Size(20, 10));
    // Masks: binary PNG, person inside, background outside.
    EXPECT_EQ(capture.FindMask(c.name).extension(), ".png");
    const cv::Mat mask = capture.LoadMask(i);
    const cv::Mat raw =
        cv::imread(capture.FindMask(c.name).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(raw.type(), CV_8UC1);
    EXPECT_EQ(cv::countNonZero((raw != 0) & (raw != 255)), 0) << c.name;
    EXPECT_EQ(mask.at<uint8_t>(5, 10), 255) << c.name;
    EXPECT_EQ(mask.at<uint8_t>(0, 0), 0) << c.name;
  }
}

TEST(DiffuStereoLayout, EverySubjectIsAFrameOfASequence) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  ImportOptions options;
  options.rows = RowConvention::kOpenCv;
  ImportDiffuStereoSequence(src, root / "seq", options, 30);
  const auto info =
      nlohmann::json::parse(ReadFile(root / "seq" / "sequence.json"));
  EXPECT_EQ(info["frames"], nlohmann::json({"0042", "0517"}));
  EXPECT_EQ(ReadCapture(root / "seq" / "0042").rig.cameras[0].width, 16);
  EXPECT_EQ(ReadCapture(root / "seq" / "0517").rig.cameras[0].width, 20);
}

TEST(DiffuStereoLayout, SeveralSubjectsNeedChoice) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  const std::string message =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", {}); });
  EXPECT_TRUE(Contains(message, "0042")) << message;
  EXPECT_TRUE(Contains(message, "0517")) << message;
  EXPECT_TRUE(Contains(message, "--subject")) << message;
  EXPECT_FALSE(fs::exists(root / "capture" / "cameras.json"));

  ImportOptions options;
  options.subject = "9999";
  const std::string unknown =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(unknown, "9999")) << unknown;
  EXPECT_TRUE(Contains(unknown, "0042")) << unknown;
}

TEST(DiffuStereoLayout, OnlySubjectTakenAndNamesSortedLexicographically) {
  const fs::path root = TestDir();
  const fs::path src = root / "dataset";
  int seed = 0;
  for (const char* name : {"left", "front", "back"}) {
    WriteView(src, "solo", MakeView(name, 40.0 * seed, 20, false, false, false),
              16, 12, seed, std::string(name) != "front");
    ++seed;
  }
  ImportDiffuStereo(src, root / "capture", {});
  const Capture capture = ReadCapture(root / "capture");
  ASSERT_EQ(capture.rig.cameras.size(), 3u);
  EXPECT_EQ(capture.rig.cameras[0].name, "back");
  EXPECT_EQ(capture.rig.cameras[1].name, "front");
  EXPECT_EQ(capture.rig.cameras[2].name, "left");
  // A missing mask only warns.
  EXPECT_TRUE(capture.FindMask("front").empty());
  EXPECT_FALSE(capture.FindMask("back").empty());
}

TEST(DiffuStereoLayout, MissingExtrinsicNamed) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  const fs::path extrinsic = src / "parameter" / "0042" / "2_extrinsic.npy";
  fs::remove(extrinsic);
  ImportOptions options;
  options.subject = "0042";
  const std::string message =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(message, extrinsic.string())) << message;
  EXPECT_FALSE(fs::exists(root / "capture" / "cameras.json"));
}

TEST(DiffuStereoLayout, ExtrinsicShapeChecked) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  ImportOptions options;
  options.subject = "0042";
  const fs::path extrinsic = src / "parameter" / "0042" / "10_extrinsic.npy";

  // 4x4 whose last row is not [0 0 0 1]: refused, naming the file.
  View v = MakeView("10", 240, 20, false, false, true);
  v.Rt[15] = 2;
  WriteNpy(extrinsic, v.Rt, {4, 4}, false);
  const std::string last_row =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(last_row, extrinsic.string())) << last_row;
  EXPECT_TRUE(Contains(last_row, "shape")) << last_row;

  // 3x3: wrong shape.
  WriteNpy(extrinsic, std::vector<double>(v.Rt.begin(), v.Rt.begin() + 9),
           {3, 3}, false);
  const std::string shape =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(shape, extrinsic.string())) << shape;
  EXPECT_TRUE(Contains(shape, "(3, 3)")) << shape;

  // Not a rotation: Camera::Check's message, with the files.
  v = MakeView("10", 240, 20, false, false, false);
  v.Rt[0] *= 1.01;
  WriteNpy(extrinsic, v.Rt, {3, 4}, false);
  const std::string rotation =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(rotation, "rotation")) << rotation;
  EXPECT_TRUE(Contains(rotation, "10_extrinsic.npy")) << rotation;

  // Back to 4x4 with [0 0 0 1]: accepted.
  WriteNpy(extrinsic, MakeView("10", 240, 20, false, false, true).Rt, {4, 4},
           false);
  ImportDiffuStereo(src, root / "capture", options);
  EXPECT_EQ(ReadCapture(root / "capture").rig.cameras.size(), 3u);
}

TEST(DiffuStereoLayout, IntrinsicShapeAndMissingImageNamed) {
  const fs::path root = TestDir();
  const fs::path src = TwoSubjectFixture(root);
  ImportOptions options;
  options.subject = "0042";
  const fs::path intrinsic = src / "parameter" / "0042" / "0_intrinsic.npy";
  const std::vector<double> k6 = {20, 0, 7.5, 0, 20, 5.25};
  WriteNpy(intrinsic, k6, {2, 3}, false);
  const std::string shape =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(shape, intrinsic.string())) << shape;
  EXPECT_TRUE(Contains(shape, "3x3")) << shape;

  WriteNpy(intrinsic, SubjectViews(20)[1].K, {3, 3}, false);
  fs::remove(src / "img" / "0042" / "2.png");
  const std::string image =
      ErrorOf([&] { ImportDiffuStereo(src, root / "capture", options); });
  EXPECT_TRUE(Contains(image, "'2'")) << image;
  EXPECT_TRUE(Contains(image, (src / "img" / "0042").string())) << image;
  EXPECT_FALSE(fs::exists(root / "capture" / "cameras.json"));

  const std::string no_layout =
      ErrorOf([&] { ImportDiffuStereo(root / "nothing", root / "c", {}); });
  EXPECT_TRUE(Contains(no_layout, (root / "nothing" / "img").string()))
      << no_layout;
}

// Two balls off the axis: silhouettes only the right cameras explain.
cv::Mat BallsMask(const Camera& camera) {
  const std::vector<std::pair<Eigen::Vector3d, double>> balls = {
      {Eigen::Vector3d(0.25, 1.25, 0.1), 0.2},
      {Eigen::Vector3d(-0.2, 0.6, -0.15), 0.25}};
  cv::Mat mask = cv::Mat::zeros(camera.height, camera.width, CV_8U);
  const Eigen::Vector3d o = camera.Center();
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) {
      const Eigen::Vector3d d = camera.PixelRay(Eigen::Vector2d(x, y));
      for (const auto& [center, radius] : balls) {
        const double along = (center - o).dot(d);
        if ((o + along * d - center).norm() <= radius)
          mask.at<uint8_t>(y, x) = 255;
      }
    }
  return mask;
}

TEST(DiffuStereoLayout, RowsBottomUpIntrinsicsAreDetectedFromTheMasks) {
  const fs::path root = TestDir();
  const fs::path src = root / "dataset";
  RingRigOptions ring;
  ring.num_cameras = 6;
  ring.width = 80;
  ring.height = 64;
  ring.fov_deg = 60;
  const Rig rig = MakeRingRig(ring);
  // Stored as renders with rows bottom-up keep them (DeepMultiCap): K of
  // the flipped image, [R|t] of a world mirrored in x.
  const Eigen::Matrix3d flip_y = Eigen::Vector3d(1, -1, 1).asDiagonal();
  const Eigen::Matrix3d mirror_x = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  Rig as_opencv = rig;
  std::vector<cv::Mat> masks;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& c = rig.cameras[i];
    Camera& stored = as_opencv.cameras[i];
    stored.name = std::to_string(i);
    stored.K(1, 2) = c.height - c.K(1, 2);
    stored.R = flip_y * c.R * mirror_x;
    stored.t = flip_y * c.t;
    View v;
    v.name = stored.name;
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) {
        v.K.push_back(stored.K(r, k));
        v.Rt.push_back(stored.R(r, k));
      }
      v.Rt.push_back(stored.t[r]);
    }
    WriteView(src, "s", v, c.width, c.height, static_cast<int>(i),
              /*with_mask=*/false);
    masks.push_back(BallsMask(c));
    ASSERT_TRUE(cv::imwrite((src / "mask" / "s" / (v.name + ".png")).string(),
                            masks.back()));
  }
  const double right = SilhouetteAgreement(rig, masks);
  const double wrong = SilhouetteAgreement(as_opencv, masks);
  EXPECT_GT(right, 0.9);
  EXPECT_LT(wrong, right - 0.1);  // the margin the importer asks for

  ImportDiffuStereo(src, root / "auto", {});
  const Rig imported = ReadCapture(root / "auto").rig;
  ASSERT_EQ(imported.cameras.size(), rig.cameras.size());
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    EXPECT_LT((imported.cameras[i].K - rig.cameras[i].K).norm(), 1e-9);
    EXPECT_LT((imported.cameras[i].R - rig.cameras[i].R).norm(), 1e-9);
    EXPECT_LT((imported.cameras[i].t - rig.cameras[i].t).norm(), 1e-9);
  }
  // Asked for OpenCV's reading, it is taken as stored.
  ImportOptions opencv;
  opencv.rows = RowConvention::kOpenCv;
  ImportDiffuStereo(src, root / "opencv", opencv);
  EXPECT_NEAR(ReadCapture(root / "opencv").rig.cameras[0].K(1, 2),
              as_opencv.cameras[0].K(1, 2), 1e-9);
  EXPECT_THROW(ParseRowConvention("upside-down"), Error);
}

TEST(DiffuStereoLayout, ASubjectThatIsAPathIsRefused) {
  ImportOptions o;
  o.subject = "../elsewhere";
  EXPECT_TRUE(Contains(ErrorOf([&] { ImportDiffuStereo("src", "out", o); }),
                       "folder name"));
}

}  // namespace
}  // namespace diffustereo
