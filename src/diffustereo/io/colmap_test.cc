#include "diffustereo/io/colmap.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/diffustereo_layout.h"
#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

Camera RingCamera(const std::string& name, double yaw_deg, int width,
                  int height) {
  Camera c;
  c.name = name;
  c.width = width;
  c.height = height;
  c.K << 1.1 * width, 0, 0.5 * width - 0.3, 0, 1.12 * width, 0.5 * height + 0.2,
      0, 0, 1;
  // Looking at the origin from a ring of radius 2.5 m.
  const Eigen::Matrix3d yaw =
      Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  c.R = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()).toRotationMatrix() *
        yaw;
  c.t = Eigen::Vector3d(0.01 * yaw_deg / 90, -0.1, 2.5);
  return c;
}

Rig ThreeCameraRig(int width, int height) {
  Rig rig;
  rig.cameras = {RingCamera("cam_a", 0, width, height),
                 RingCamera("cam_b", 120, width, height),
                 RingCamera("cam_c", 240, width, height)};
  rig.cameras[1].dist << -0.12, 0.03, 1e-3, -5e-4, 0;    // OPENCV
  rig.cameras[2].dist << 0.05, -0.01, 0, 2e-4, 0.00123;  // needs k3
  return rig;
}

// Fields of the non-comment lines of a text file.
std::vector<std::vector<std::string>> DataLines(const fs::path& path) {
  std::vector<std::vector<std::string>> out;
  std::istringstream in(ReadFile(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::vector<std::string> f;
    std::string s;
    while (fields >> s) f.push_back(s);
    out.push_back(f);
  }
  return out;
}

TEST(Colmap, ExportImportRoundTrip) {
  const Rig rig = ThreeCameraRig(64, 48);
  const fs::path dir = TestDir() / "model";
  WriteColmapText(rig, dir);
  EXPECT_TRUE(fs::is_regular_file(dir / "points3D.txt"));

  // cameras.txt holds COLMAP's +0.5 principal point.
  const auto cameras = DataLines(dir / "cameras.txt");
  ASSERT_EQ(cameras.size(), 3u);
  EXPECT_EQ(cameras[0][1], "PINHOLE");
  EXPECT_EQ(cameras[1][1], "OPENCV");
  EXPECT_EQ(cameras[2][1], "FULL_OPENCV");
  EXPECT_NEAR(std::stod(cameras[0][6]), rig.cameras[0].K(0, 2) + 0.5, 1e-12);
  EXPECT_NEAR(std::stod(cameras[0][7]), rig.cameras[0].K(1, 2) + 0.5, 1e-12);
  const auto images = DataLines(dir / "images.txt");
  ASSERT_EQ(images.size(), 3u);  // the empty 2D point lines are skipped here
  EXPECT_EQ(images[1][9], "cam_b.png");

  const ColmapModel model = ReadColmapText(dir);
  ASSERT_EQ(model.rig.cameras.size(), 3u);
  EXPECT_EQ(model.image_names,
            (std::vector<std::string>{"cam_a.png", "cam_b.png", "cam_c.png"}));
  for (size_t i = 0; i < 3; ++i) {
    const Camera& a = model.rig.cameras[i];
    const Camera& b = rig.cameras[i];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.width, b.width);
    EXPECT_EQ(a.height, b.height);
    EXPECT_LT((a.K - b.K).cwiseAbs().maxCoeff(), 1e-9) << a.name;
    EXPECT_LT((a.R - b.R).cwiseAbs().maxCoeff(), 1e-9) << a.name;
    EXPECT_LT((a.t - b.t).cwiseAbs().maxCoeff(), 1e-9) << a.name;
    EXPECT_LT((a.dist - b.dist).cwiseAbs().maxCoeff(), 1e-12) << a.name;
  }
}

TEST(Colmap, HandWrittenModelParsed) {
  const fs::path dir = TestDir();
  WriteFileAtomic(dir / "cameras.txt",
                  "# Camera list with one line of data per camera:\n"
                  "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                  "1 SIMPLE_PINHOLE 100 80 120 50 40\n"
                  "\n"
                  "2 PINHOLE 100 80 110 115 49.5 40.25\r\n"
                  "3 SIMPLE_RADIAL 100 80 120 50 40 -0.1\n"
                  "4 RADIAL 100 80 120 50 40 -0.1 0.02\n"
                  "5 OPENCV 100 80 120 121 50 40 -0.1 0.02 0.001 -0.002\n");
  const double s = std::sqrt(0.5);
  WriteFileAtomic(
      dir / "images.txt",
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n" +
          fmt::format("7 {} 0 {} 0 0.5 -0.25 3 1 frames/front.jpg\n", s, s) +
          "\n"
          "8 2 0 0 0 1 2 3 2 side.png\r\n"
          "10.5 20.25 -1 30 40 17\r\n"
          "9 1 0 0 0 0 0 1 3 c3.png\n"
          "1 2 -1\n"
          "10 1 0 0 0 0 0 1 4 c4.png\n"
          "\n"
          "11 1 0 0 0 0 0 1 5 c5.png\n");  // last point line may be absent
  const ColmapModel model = ReadColmapText(dir);
  ASSERT_EQ(model.rig.cameras.size(), 5u);
  EXPECT_EQ(model.image_names[0], "frames/front.jpg");
  EXPECT_EQ(model.image_names[1], "side.png");

  const Camera& front = model.rig.cameras[0];
  EXPECT_EQ(front.name, "front");
  EXPECT_EQ(front.width, 100);
  EXPECT_EQ(front.height, 80);
  Eigen::Matrix3d K;
  K << 120, 0, 49.5, 0, 120, 39.5, 0, 0, 1;
  EXPECT_LT((front.K - K).cwiseAbs().maxCoeff(), 1e-12);
  Eigen::Matrix3d R;  // 90 degrees about +y
  R << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  EXPECT_LT((front.R - R).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((front.t - Eigen::Vector3d(0.5, -0.25, 3)).norm(), 1e-12);
  EXPECT_FALSE(front.HasDistortion());

  const Camera& side = model.rig.cameras[1];
  EXPECT_EQ(side.name, "side");
  K << 110, 0, 49, 0, 115, 39.75, 0, 0, 1;
  EXPECT_LT((side.K - K).cwiseAbs().maxCoeff(), 1e-12);
  // QW = 2 is normalized to the identity.
  EXPECT_LT((side.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(),
            1e-12);

  EXPECT_DOUBLE_EQ(model.rig.cameras[2].dist[0], -0.1);
  EXPECT_DOUBLE_EQ(model.rig.cameras[3].dist[1], 0.02);
  const Camera& opencv = model.rig.cameras[4];
  EXPECT_DOUBLE_EQ(opencv.K(1, 1), 121);
  EXPECT_DOUBLE_EQ(opencv.dist[2], 0.001);
  EXPECT_DOUBLE_EQ(opencv.dist[3], -0.002);
  EXPECT_DOUBLE_EQ(opencv.dist[4], 0);
}

// A one-camera model with the given camera and image lines.
fs::path OneCameraModel(const std::string& camera_line,
                        const std::string& image_line) {
  const fs::path dir = TestDir();
  WriteFileAtomic(dir / "cameras.txt", "# cameras\n" + camera_line + "\n");
  WriteFileAtomic(dir / "images.txt", "# images\n" + image_line + "\n\n");
  return dir;
}

constexpr char kGoodCamera[] = "1 PINHOLE 16 12 20 20 8 6";
constexpr char kGoodImage[] = "1 1 0 0 0 0 0 2 1 a.png";

TEST(Colmap, UnknownModelNamed) {
  const fs::path dir =
      OneCameraModel("1 FISHEYE_XYZ 16 12 20 8 6 0.1", kGoodImage);
  const std::string message = ErrorOf([&] { ReadColmapText(dir); });
  EXPECT_TRUE(Contains(message, "FISHEYE_XYZ")) << message;
  EXPECT_TRUE(Contains(message, (dir / "cameras.txt").string() + ":2"))
      << message;
  // FULL_OPENCV with a rational term is another model.
  EXPECT_THROW(
      ReadColmapText(OneCameraModel(
          "1 FULL_OPENCV 16 12 20 20 8 6 0 0 0 0 0 0.1 0 0", kGoodImage)),
      Error);
}

TEST(Colmap, MissingFilesNamed) {
  const fs::path dir = TestDir();
  WriteFileAtomic(dir / "cameras.txt", std::string(kGoodCamera) + "\n");
  const std::string message = ErrorOf([&] { ReadColmapText(dir); });
  EXPECT_TRUE(Contains(message, (dir / "images.txt").string())) << message;
  // A binary model gets a hint on how to convert it.
  WriteFileAtomic(dir / "images.bin", std::string("\0\0", 2));
  const std::string binary = ErrorOf([&] { ReadColmapText(dir); });
  EXPECT_TRUE(Contains(binary, "model_converter")) << binary;
  const std::string none = ErrorOf([&] { ReadColmapText(dir / "nothing"); });
  EXPECT_TRUE(Contains(none, (dir / "nothing" / "cameras.txt").string()))
      << none;
}

TEST(Colmap, MalformedLinesNamed) {
  struct Case {
    std::string camera_line, image_line, file, expect;
  };
  const std::vector<Case> cases = {
      {kGoodCamera, "1 1 0 abc 0 0 0 2 1 a.png", "images.txt:2", "abc"},
      {kGoodCamera, "1 1 0 0 0 0 0 2 1", "images.txt:2", "fields"},
      {kGoodCamera, "1 1 0 0 0 0 nan 2 1 a.png", "images.txt:2", "TY"},
      {kGoodCamera, "1 0 0 0 0 0 0 2 1 a.png", "images.txt:2", "zero"},
      {kGoodCamera, "1 1 0 0 0 0 0 2 9 a.png", "images.txt:2", "CAMERA_ID 9"},
      {"1 PINHOLE 16 12 20 20 8", kGoodImage, "cameras.txt:2", "expects 4"},
      {"1 PINHOLE 16 12 20 20 8 6 7", kGoodImage, "cameras.txt:2", "found 5"},
      {"1 PINHOLE 16 x12 20 20 8 6", kGoodImage, "cameras.txt:2", "HEIGHT"},
      {"1 PINHOLE 16 12 0 20 8 6", kGoodImage, "cameras.txt:2", "focal"},
      {"1 SIMPLE_PINHOLE 16 12 -3 8 6", kGoodImage, "cameras.txt:2", "focal"},
      {"1 PINHOLE 0 12 20 20 8 6", kGoodImage, "cameras.txt:2", "size"},
      {"1 PINHOLE 16 12 20 inf 8 6", kGoodImage, "cameras.txt:2", "finite"},
      {"1 PINHOLE 16 12 20 20 8 6\n1 PINHOLE 16 12 20 20 8 6", kGoodImage,
       "cameras.txt:3", "twice"},
  };
  for (const Case& c : cases) {
    const fs::path dir = OneCameraModel(c.camera_line, c.image_line);
    const std::string message = ErrorOf([&] { ReadColmapText(dir); });
    EXPECT_TRUE(Contains(message, (dir / c.file).string())) << message;
    EXPECT_TRUE(Contains(message, c.expect)) << message;
  }
}

TEST(Colmap, MissingPointLinesDetected) {
  const fs::path dir = TestDir();
  WriteFileAtomic(dir / "cameras.txt", std::string(kGoodCamera) + "\n");
  // Image lines back to back: the second would be eaten as 2D points.
  WriteFileAtomic(dir / "images.txt",
                  "1 1 0 0 0 0 0 2 1 a.png\n2 1 0 0 0 0 0 3 1 b.png\n");
  const std::string message = ErrorOf([&] { ReadColmapText(dir); });
  EXPECT_TRUE(Contains(message, "images.txt:2")) << message;
  EXPECT_TRUE(Contains(message, "2D point")) << message;
}

TEST(Colmap, CollidingStemsKeepFolders) {
  const fs::path dir = TestDir();
  WriteFileAtomic(dir / "cameras.txt", std::string(kGoodCamera) + "\n");
  WriteFileAtomic(dir / "images.txt",
                  "1 1 0 0 0 0 0 2 1 cam0/0001.png\n\n"
                  "2 1 0 0 0 0 0 3 1 cam1/0001.png\n\n"
                  "3 1 0 0 0 0 0 4 1 cam2/other.png\n\n");
  const ColmapModel model = ReadColmapText(dir);
  ASSERT_EQ(model.rig.cameras.size(), 3u);
  EXPECT_EQ(model.rig.cameras[0].name, "cam0_0001");
  EXPECT_EQ(model.rig.cameras[1].name, "cam1_0001");
  EXPECT_EQ(model.rig.cameras[2].name, "other");
}

cv::Mat TestImage(int width, int height, int seed) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b((x * 13 + seed * 50) % 256, (y * 17 + seed * 20) % 256,
                    (x * y + seed) % 256);
  return image;
}

TEST(ColmapImport, BuildsReadableCapture) {
  const fs::path root = TestDir();
  const fs::path src = root / "workspace";
  const fs::path out = root / "capture";
  Rig rig = ThreeCameraRig(16, 12);
  rig.cameras[1].dist.setZero();  // compare pixels exactly
  rig.cameras[2].dist.setZero();
  WriteColmapText(rig, src / "sparse" / "0");
  fs::create_directories(src / "images");
  fs::create_directories(src / "masks");
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(
        cv::imwrite((src / "images" / (rig.cameras[i].name + ".png")).string(),
                    TestImage(16, 12, i)));
  cv::Mat mask(12, 16, CV_8UC1, cv::Scalar(30));
  mask(cv::Rect(4, 2, 8, 8)).setTo(220);
  ASSERT_TRUE(cv::imwrite((src / "masks" / "cam_a.png").string(), mask));
  ASSERT_TRUE(cv::imwrite((src / "masks" / "cam_b.jpg").string(), mask));
  // cam_c has no mask: a warning, not an error.

  ImportColmap(src, out);
  const Capture capture = ReadCapture(out);
  ASSERT_EQ(capture.rig.cameras.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const Camera& c = capture.rig.cameras[i];
    EXPECT_EQ(c.name, rig.cameras[i].name);
    EXPECT_LT((c.K - rig.cameras[i].K).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((c.R - rig.cameras[i].R).cwiseAbs().maxCoeff(), 1e-9);
    const cv::Mat image = capture.LoadImage(i);
    EXPECT_EQ(cv::norm(image, TestImage(16, 12, i), cv::NORM_INF), 0) << i;
    // Bytes copied as they are.
    EXPECT_EQ(ReadFile(capture.FindImage(c.name)),
              ReadFile(src / "images" / (c.name + ".png")));
  }
  for (int i = 0; i < 2; ++i) {
    const cv::Mat m = capture.LoadMask(i);
    EXPECT_EQ(m.at<uint8_t>(5, 7), 255) << i;
    EXPECT_EQ(m.at<uint8_t>(0, 0), 0) << i;
    EXPECT_EQ(cv::countNonZero((m != 0) & (m != 255)), 0) << i;
  }
  EXPECT_TRUE(capture.FindMask("cam_c").empty());
}

TEST(ColmapImport, SequenceOfFramesSharesOneCalibrationAndResumes) {
  const fs::path root = TestDir();
  const fs::path src = root / "take";
  const fs::path out = root / "seq";
  Rig rig = ThreeCameraRig(16, 12);
  rig.cameras[1].dist.setZero();  // compare pixels exactly
  rig.cameras[2].dist.setZero();
  WriteColmapText(rig, src / "sparse");
  for (const std::string frame : {"10", "2", "1"})
    for (int i = 0; i < 3; ++i) {
      const fs::path dir = src / "frames" / frame / "images";
      fs::create_directories(dir);
      ASSERT_TRUE(cv::imwrite((dir / (rig.cameras[i].name + ".png")).string(),
                              TestImage(16, 12, i + std::stoi(frame))));
    }
  fs::create_directories(src / "frames" / "notes");  // no images/: ignored
  ImportColmapSequence(src, out, 25);
  const auto info = nlohmann::json::parse(ReadFile(out / "sequence.json"));
  EXPECT_EQ(info["frames"], nlohmann::json({"1", "2", "10"}));
  EXPECT_EQ(info["fps"], 25);
  for (const std::string frame : {"1", "2", "10"}) {
    const Capture capture = ReadCapture(out / frame);
    ASSERT_EQ(capture.rig.cameras.size(), 3u);
    EXPECT_EQ(ReadFile(out / frame / "cameras.json"),
              ReadFile(out / "1" / "cameras.json"));
    EXPECT_EQ(cv::norm(capture.LoadImage(2),
                       TestImage(16, 12, 2 + std::stoi(frame)), cv::NORM_INF),
              0)
        << frame;
  }
  // A second run imports only what is missing.
  fs::remove_all(out / "2");
  const auto before = fs::last_write_time(out / "1" / "cameras.json");
  ImportColmapSequence(src, out, 25);
  EXPECT_TRUE(fs::exists(out / "2" / "cameras.json"));
  EXPECT_EQ(fs::last_write_time(out / "1" / "cameras.json"), before);
  // A broken frame names its file.
  fs::remove(src / "frames" / "10" / "images" / "cam_b.png");
  fs::remove_all(out / "10");
  try {
    ImportColmapSequence(src, out, 25);
    FAIL() << "a missing image was not noticed";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("frames/10/images/cam_b.png"),
              std::string::npos)
        << e.what();
  }
}

TEST(ColmapImport, ModelInRootAndImagesInSubfolders) {
  const fs::path root = TestDir();
  const fs::path src = root / "workspace";
  WriteFileAtomic(src / "cameras.txt", "1 SIMPLE_RADIAL 16 12 20 8 6 -0.05\n");
  WriteFileAtomic(src / "images.txt",
                  "1 1 0 0 0 0 0 2 1 left/img.bmp\n\n"
                  "2 0.9 0 0.1 0 0 0 2 1 right/img2.JPG\n\n");
  fs::create_directories(src / "images" / "left");
  fs::create_directories(src / "images" / "right");
  ASSERT_TRUE(cv::imwrite((src / "images" / "left" / "img.bmp").string(),
                          TestImage(16, 12, 1)));
  ASSERT_TRUE(cv::imwrite((src / "images" / "right" / "img2.JPG").string(),
                          TestImage(16, 12, 2)));
  fs::create_directories(src / "masks" / "left");
  ASSERT_TRUE(cv::imwrite((src / "masks" / "left" / "img.bmp.png").string(),
                          cv::Mat(12, 16, CV_8UC1, cv::Scalar(255))));
  ImportColmap(src, root / "capture");
  const Capture capture = ReadCapture(root / "capture");
  ASSERT_EQ(capture.rig.cameras.size(), 2u);
  // BMP is re-encoded as PNG; an upper-case .JPG gets a lower-case name.
  EXPECT_EQ(capture.FindImage("img").filename(), "img.png");
  EXPECT_EQ(capture.FindImage("img2").filename(), "img2.jpg");
  EXPECT_EQ(capture.LoadImage(0).size(), cv::Size(16, 12));
  EXPECT_EQ(capture.LoadImage(1).size(), cv::Size(16, 12));
  EXPECT_EQ(capture.LoadMask(0).at<uint8_t>(3, 3), 255);
  EXPECT_TRUE(capture.FindMask("img2").empty());
  EXPECT_DOUBLE_EQ(capture.rig.cameras[0].dist[0], -0.05);
}

TEST(ColmapImport, ErrorsNameFilesAndLeaveNoCamerasJson) {
  const fs::path root = TestDir();
  const fs::path src = root / "workspace";
  const fs::path out = root / "capture";
  const Rig rig = ThreeCameraRig(16, 12);
  WriteColmapText(rig, src / "sparse");
  fs::create_directories(src / "images");
  ASSERT_TRUE(cv::imwrite((src / "images" / "cam_a.png").string(),
                          TestImage(16, 12, 0)));
  ASSERT_TRUE(cv::imwrite((src / "images" / "cam_b.png").string(),
                          TestImage(15, 12, 1)));
  // A previous import's cameras.json must not survive a failed one.
  WriteFileAtomic(out / "cameras.json", std::string("{}"));

  const std::string size = ErrorOf([&] { ImportColmap(src, out); });
  EXPECT_TRUE(Contains(size, (src / "images" / "cam_b.png").string())) << size;
  EXPECT_TRUE(Contains(size, "15x12")) << size;
  EXPECT_TRUE(Contains(size, "cameras.txt")) << size;
  EXPECT_FALSE(fs::exists(out / "cameras.json"));

  ASSERT_TRUE(cv::imwrite((src / "images" / "cam_b.png").string(),
                          TestImage(16, 12, 1)));
  const std::string missing = ErrorOf([&] { ImportColmap(src, out); });
  EXPECT_TRUE(Contains(missing, (src / "images" / "cam_c.png").string()))
      << missing;
  EXPECT_FALSE(fs::exists(out / "cameras.json"));

  WriteFileAtomic(src / "images" / "cam_c.png", std::string("garbage"));
  const std::string corrupt = ErrorOf([&] { ImportColmap(src, out); });
  EXPECT_TRUE(Contains(corrupt, (src / "images" / "cam_c.png").string()))
      << corrupt;

  const std::string no_model = ErrorOf([&] { ImportColmap(root / "x", out); });
  EXPECT_TRUE(Contains(no_model, "sparse")) << no_model;
}

}  // namespace
}  // namespace diffustereo
