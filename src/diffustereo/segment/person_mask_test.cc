#include "diffustereo/segment/person_mask.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <functional>
#include <opencv2/imgproc.hpp>

#include "diffustereo/body/body_model.h"
#include "diffustereo/body/test_body.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/segment/capture_masks.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

constexpr int kSize = 240;

// The "person": a body ellipse, an arm bar and a head disc.
bool InPerson(double x, double y) {
  const auto sq = [](double v) { return v * v; };
  const bool body = sq((x - 120) / 38) + sq((y - 140) / 70) <= 1;
  const bool arm = x >= 150 && x <= 205 && y >= 100 && y <= 114;
  const bool head = sq(x - 118) + sq(y - 52) <= sq(20);
  return body || arm || head;
}

// Share of darkening by the soft shadow on the floor, right of the feet.
double ShadowDarkening(double x, double y) {
  const double d = std::hypot((x - 165) / 55, (y - 212) / 16);
  return 0.55 * std::clamp((1.3 - d) / 0.6, 0.0, 1.0);
}

struct Scene {
  cv::Mat image, plate, exact;  // BGR8, BGR8, CV_8U at pixel centres
  cv::Mat shadow;               // CV_8U: darkened background, off the person
};

double Linear(double srgb8) { return std::pow(srgb8 / 255.0, 2.2); }
uint8_t Srgb8(double linear) {
  return cv::saturate_cast<uint8_t>(
      255.0 * std::pow(std::clamp(linear, 0.0, 1.0), 1 / 2.2));
}

// `backdrop(x, y)` in BGR8; the person wears a knit of two colours, with a
// patch of `dark` (a colour the backdrop darkened by a shadow could have)
// on the chest.
Scene MakeScene(const std::function<cv::Vec3b(int, int)>& backdrop,
                bool dark_patch = false) {
  Scene s;
  s.plate.create(kSize, kSize, CV_8UC3);
  s.image.create(kSize, kSize, CV_8UC3);
  s.exact = cv::Mat::zeros(kSize, kSize, CV_8U);
  s.shadow = cv::Mat::zeros(kSize, kSize, CV_8U);
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      const cv::Vec3b b = backdrop(x, y);
      s.plate.at<cv::Vec3b>(y, x) = b;
      const double dark = ShadowDarkening(x, y);
      cv::Vec3d sum(0, 0, 0);
      constexpr int kSub = 4;
      for (int sy = 0; sy < kSub; ++sy)
        for (int sx = 0; sx < kSub; ++sx) {
          const double px = x - 0.5 + (sx + 0.5) / kSub;
          const double py = y - 0.5 + (sy + 0.5) / kSub;
          cv::Vec3d c;
          if (InPerson(px, py)) {
            const bool knit = std::sin(px * 0.9) * std::sin(py * 0.7) > 0;
            c = knit ? cv::Vec3d(0.05, 0.12, 0.55)
                     : cv::Vec3d(0.10, 0.20, 0.35);
            if (dark_patch && std::abs(px - 120) < 12 &&
                std::abs(py - 130) < 12)
              for (int k = 0; k < 3; ++k) c[k] = 0.45 * Linear(b[k]);
          } else {
            for (int k = 0; k < 3; ++k)
              c[k] = Linear(b[k]) * (1 - ShadowDarkening(px, py));
          }
          sum += c;
        }
      for (int k = 0; k < 3; ++k)
        s.image.at<cv::Vec3b>(y, x)[k] = Srgb8(sum[k] / (kSub * kSub));
      if (InPerson(x, y)) {
        s.exact.at<uint8_t>(y, x) = 255;
      } else if (dark > 0.1) {
        s.shadow.at<uint8_t>(y, x) = 255;
      }
    }
  // Independent sensor noise on the photo and on the plate.
  for (cv::Mat* m : {&s.image, &s.plate}) {
    cv::Mat noise(m->size(), CV_32FC3), f;
    cv::RNG rng(m == &s.image ? 11 : 12);
    rng.fill(noise, cv::RNG::NORMAL, 0, 1.0);
    m->convertTo(f, CV_32FC3);
    f += noise;
    f.convertTo(*m, CV_8UC3);
  }
  return s;
}

cv::Vec3b Blobs(int x, int y) {
  // Smooth, colourful, like synth's random backdrop.
  return cv::Vec3b(
      cv::saturate_cast<uint8_t>(110 + 70 * std::sin(x * 0.03)),
      cv::saturate_cast<uint8_t>(120 + 60 * std::cos(y * 0.025)),
      cv::saturate_cast<uint8_t>(100 + 60 * std::sin((x + y) * 0.02)));
}

cv::Vec3b Green(int x, int y) {
  const double g = 0.9 - 0.3 * y / kSize + 0.1 * x / kSize;
  return cv::Vec3b(cv::saturate_cast<uint8_t>(50 * g),
                   cv::saturate_cast<uint8_t>(185 * g),
                   cv::saturate_cast<uint8_t>(40 * g));
}

int Overlap(const cv::Mat& mask, const cv::Mat& region) {
  return cv::countNonZero(mask & region);
}

TEST(PersonMask, FromAPlateTheShapeIsExactAndItsShadowIsLeftOut) {
  const Scene s = MakeScene(Blobs);
  PersonMaskStats stats;
  const cv::Mat mask = PersonMaskFromPlate(s.image, s.plate, {}, &stats);
  EXPECT_GE(MaskIoU(mask, s.exact), 0.985);
  ASSERT_GT(cv::countNonZero(s.shadow), 1000);
  EXPECT_LT(Overlap(mask, s.shadow), 0.005 * cv::countNonZero(s.shadow));
  EXPECT_GT(stats.shadow_share, 0.02);
  EXPECT_NEAR(stats.noise_sigma, std::sqrt(2.0), 0.5);  // two noisy images
}

TEST(PersonMask, TheSubPixelBoundaryBeatsTheThresholdedDifference) {
  const Scene s = MakeScene(Blobs);
  PersonMaskOptions plain;
  plain.band_px = 0;
  plain.grabcut = false;
  const double rough =
      MaskIoU(PersonMaskFromPlate(s.image, s.plate, plain), s.exact);
  const double refined =
      MaskIoU(PersonMaskFromPlate(s.image, s.plate), s.exact);
  EXPECT_GT(refined, rough);
}

TEST(PersonMask, ShadowColouredClothInsideThePersonIsKept) {
  const Scene s = MakeScene(Blobs, /*dark_patch=*/true);
  const cv::Mat mask = PersonMaskFromPlate(s.image, s.plate);
  EXPECT_GE(MaskIoU(mask, s.exact), 0.98);
  EXPECT_EQ(mask.at<uint8_t>(130, 120), 255);
}

TEST(PersonMask, ChromaKeyOnAGreenScreenWithAShadow) {
  const Scene s = MakeScene(Green);
  const cv::Mat mask = PersonMaskFromChroma(s.image);
  EXPECT_GE(MaskIoU(mask, s.exact), 0.985);
  EXPECT_LT(Overlap(mask, s.shadow), 0.005 * cv::countNonZero(s.shadow));
}

TEST(PersonMask, BadPlatesAreClearErrors) {
  const Scene s = MakeScene(Blobs);
  EXPECT_THROW(
      {
        try {
          PersonMaskFromPlate(s.image, s.image);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("identical"), std::string::npos);
          throw;
        }
      },
      Error);
  cv::Mat small;
  cv::resize(s.plate, small, cv::Size(120, 120));
  EXPECT_THROW(PersonMaskFromPlate(s.image, small), Error);
  // An empty stage photographed twice: noise only, no person.
  const Scene empty = MakeScene([](int x, int y) { return Blobs(x, y); });
  cv::Mat plate_again = empty.plate.clone();
  cv::RNG rng(5);
  cv::Mat noise(plate_again.size(), CV_8UC3);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 4);
  plate_again += noise;
  EXPECT_THROW(PersonMaskFromPlate(plate_again, empty.plate), Error);
  // A grey border is no chroma key.
  EXPECT_THROW(PersonMaskFromChroma(s.image, cv::Vec3d(128, 128, 128)), Error);
}

TEST(CaptureMasks, RandomBackdropCaptureMatchesItsExactMasks) {
  const fs::path dir = TestDir("capture");
  SynthOptions synth;
  synth.seed = 3;
  synth.views = 4;
  synth.resolution = 256;
  synth.backdrop = Backdrop::kRandom;
  synth.person.subdivisions = 1;
  SynthesizeCapture(&BundledBody(), synth, dir);
  const Capture capture = ReadCapture(dir);
  for (const Camera& camera : capture.rig.cameras)
    ASSERT_TRUE(fs::is_regular_file(PlateWritePath(dir, camera.name)));

  CaptureMasksOptions options;
  options.background_dir = dir / "gt" / "background";
  options.output_dir = dir / "estimated";
  const std::vector<ViewMask> views =
      WriteCaptureMasks(capture, options, dir / "masks");
  ASSERT_EQ(views.size(), 4u);
  double mean = 0;
  for (const ViewMask& v : views) {
    ASSERT_TRUE(v.iou);
    EXPECT_GE(*v.iou, 0.95) << v.camera;
    mean += *v.iou / views.size();
    EXPECT_TRUE(fs::is_regular_file(dir / "estimated" / (v.camera + ".png")));
  }
  EXPECT_GE(mean, 0.96);
  // Existing masks stay unless --force.
  EXPECT_THROW(WriteCaptureMasks(capture, options), Error);

  // A plate of the wrong size: an error naming it, and nothing written.
  const fs::path bad = dir / "bad_plates";
  fs::create_directories(bad);
  for (const Camera& camera : capture.rig.cameras)
    fs::copy_file(PlateWritePath(dir, camera.name),
                  bad / (camera.name + ".png"));
  cv::Mat plate = ReadColorImage(bad / "cam01.png"), half;
  cv::resize(plate, half, cv::Size(128, 128));
  WriteImageAtomic(bad / "cam01.png", half);
  options.background_dir = bad;
  options.output_dir = dir / "from_bad";
  try {
    WriteCaptureMasks(capture, options);
    ADD_FAILURE() << "a wrongly sized plate was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cam01.png"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "from_bad" / "cam00.png"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace diffustereo
