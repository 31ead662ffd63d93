#include "diffustereo/segment/person_mask.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {

void PersonMaskOptions::Check() const {
  if (!(color_sigmas > 0) || !(brighter_sigmas > 0) ||
      !(shadow_texture_sigmas > 0))
    Fail("masks: the thresholds in noise sigmas must be > 0");
  if (!(min_shadow_brightness > 0 && min_shadow_brightness < 1))
    Fail("masks: the shadow brightness must be within (0, 1), got {}",
         min_shadow_brightness);
  if (!(key_angle_rad > 0 && key_angle_rad < 1))
    Fail("masks: the key angle must be within (0, 1) rad, got {}",
         key_angle_rad);
  if (open_px < 0 || close_px < 0 || band_px < 0 || open_px > 20 ||
      close_px > 20 || band_px > 20)
    Fail("masks: morphology radii must be within 0..20 px");
  if (!(min_component_share >= 0 && min_component_share <= 1) ||
      !(max_hole_share >= 0 && max_hole_share <= 1))
    Fail("masks: component and hole shares must be within [0, 1]");
  if (grabcut_iterations < 1 || grabcut_iterations > 20)
    Fail("masks: grabcut iterations must be within 1..20");
}

namespace {

// Per-pixel classes before clean-up.
enum : uint8_t { kBackground = 0, kShadow = 1, kMaybePerson = 2, kPerson = 3 };

cv::Mat Disc(int radius_px) {
  return cv::getStructuringElement(
      cv::MORPH_ELLIPSE, cv::Size(2 * radius_px + 1, 2 * radius_px + 1));
}

cv::Mat Dilated(const cv::Mat& mask, int r) {
  if (r <= 0) return mask.clone();
  cv::Mat out;
  cv::dilate(mask, out, Disc(r));
  return out;
}

cv::Mat Eroded(const cv::Mat& mask, int r) {
  if (r <= 0) return mask.clone();
  cv::Mat out;
  cv::erode(mask, out, Disc(r));
  return out;
}

// Robust sigma of `diff`'s channel values (most pixels are background).
double NoiseSigma(const cv::Mat& diff) {
  std::vector<float> values;
  values.reserve(diff.total() * diff.channels() / 4 + 3);
  const cv::Mat flat = diff.reshape(1, 1);
  for (int i = 0; i < flat.cols; i += 4)
    values.push_back(std::abs(flat.at<float>(0, i)));
  auto mid = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), mid, values.end());
  return std::max(0.3, 1.4826 * static_cast<double>(*mid));
}

cv::Mat Float3(const cv::Mat& bgr) {
  cv::Mat f;
  bgr.convertTo(f, CV_32FC3);
  return f;
}

// The classification works on lightly blurred colours (less noise).
cv::Mat Blurred(const cv::Mat& f) {
  cv::Mat out;
  cv::GaussianBlur(f, out, cv::Size(0, 0), 0.8);
  return out;
}

// Weighted local mean of `values` (any channels) over the pixels where
// `weight` (CV_32F) is set; `support` gets the local weight.
cv::Mat LocalMean(const cv::Mat& values, const cv::Mat& weight, double sigma,
                  cv::Mat* support) {
  cv::Mat w3, num, den;
  if (values.channels() == 3) {
    cv::merge(std::vector<cv::Mat>{weight, weight, weight}, w3);
  } else {
    w3 = weight;
  }
  cv::GaussianBlur(values.mul(w3), num, cv::Size(0, 0), sigma);
  cv::GaussianBlur(weight, den, cv::Size(0, 0), sigma);
  *support = den;
  cv::Mat den3;
  if (values.channels() == 3) {
    cv::merge(std::vector<cv::Mat>{den, den, den}, den3);
  } else {
    den3 = den;
  }
  return num / cv::max(den3, 1e-6);
}

// Keeps components of at least `share` x the largest; returns how many
// were kept and dropped.
std::pair<int, int> KeepLargestComponents(cv::Mat& mask, double share) {
  cv::Mat labels, box, centroids;
  const int n =
      cv::connectedComponentsWithStats(mask, labels, box, centroids, 8, CV_32S);
  int largest = 0;
  for (int i = 1; i < n; ++i)
    largest = std::max(largest, box.at<int>(i, cv::CC_STAT_AREA));
  std::vector<uint8_t> keep(n, 0);
  int kept = 0;
  for (int i = 1; i < n; ++i)
    if (box.at<int>(i, cv::CC_STAT_AREA) >= share * largest) {
      keep[i] = 255;
      ++kept;
    }
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      mask.at<uint8_t>(y, x) = keep[labels.at<int>(y, x)];
  return {kept, n - 1 - kept};
}

// Fills enclosed background regions up to `max_area` px that are mostly
// shadow-like (darker than the background, same colour): dark cloth, not a
// gap between the limbs, which shows the unshadowed backdrop.
int FillShadowHoles(cv::Mat& mask, const cv::Mat& classes, double max_area) {
  cv::Mat background = mask == 0, labels, box, centroids;
  const int n = cv::connectedComponentsWithStats(background, labels, box,
                                                 centroids, 4, CV_32S);
  std::vector<int> shadow(n, 0);
  std::vector<uint8_t> border(n, 0);
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      const int l = labels.at<int>(y, x);
      if (l == 0) continue;
      if (x == 0 || y == 0 || x == mask.cols - 1 || y == mask.rows - 1)
        border[l] = 1;
      shadow[l] += classes.at<uint8_t>(y, x) == kShadow;
    }
  std::vector<uint8_t> fill(n, 0);
  int filled = 0;
  for (int i = 1; i < n; ++i) {
    const int area = box.at<int>(i, cv::CC_STAT_AREA);
    if (!border[i] && area <= max_area && (area < 16 || 2 * shadow[i] > area)) {
      fill[i] = 1;
      ++filled;
    }
  }
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      if (fill[labels.at<int>(y, x)]) mask.at<uint8_t>(y, x) = 255;
  return filled;
}

// Lets grabCut decide the pixels the colour test left open: person pixels
// that were no clear match, shadow-like pixels and a thin rim outside.
void RefineByGrabCut(const cv::Mat& image, const cv::Mat& classes,
                     const PersonMaskOptions& options, cv::Mat& mask) {
  const cv::Mat sure = Eroded(mask, 3) & (classes == kPerson);
  const cv::Mat rim = Dilated(mask, 3) & ~mask;
  cv::Mat labels(mask.size(), CV_8U, cv::Scalar(cv::GC_BGD));
  labels.setTo(cv::GC_PR_BGD, (classes == kShadow) | rim);
  labels.setTo(cv::GC_PR_FGD, mask);
  labels.setTo(cv::GC_FGD, sure);
  cv::Rect roi = cv::boundingRect(labels != cv::GC_BGD);
  roi = cv::Rect(roi.x - 8, roi.y - 8, roi.width + 16, roi.height + 16) &
        cv::Rect(0, 0, mask.cols, mask.rows);
  cv::Mat sub = labels(roi).clone();
  const int bgd = cv::countNonZero(sub == cv::GC_BGD);
  const int fgd = cv::countNonZero(sub == cv::GC_FGD);
  if (bgd < 64 || fgd < 64) return;  // no colour model to learn from
  cv::Mat bgd_model, fgd_model;
  // grabCut seeds its colour models' k-means from OpenCV's thread RNG: fix
  // it, so a view's mask does not depend on what ran before.
  cv::theRNG().state = 0x5eed;
  cv::grabCut(image(roi), sub, cv::Rect(), bgd_model, fgd_model,
              options.grabcut_iterations, cv::GC_INIT_WITH_MASK);
  mask.setTo(0);
  cv::Mat person = (sub == cv::GC_FGD) | (sub == cv::GC_PR_FGD);
  person.copyTo(mask(roi));
}

// Sub-pixel boundary: near the edge a pixel blends the person's colour F and
// the background's B (both local means from either side); the pixel is in
// where its blend weight is >= 1/2, as the exact mask's pixel centre is.
int RefineBoundary(const cv::Mat& image_f, const cv::Mat& background_f,
                   double noise_sigma, int band_px, cv::Mat& mask) {
  if (band_px <= 0) return 0;
  cv::Mat inner, outer;
  Eroded(mask, band_px + 1).convertTo(inner, CV_32F, 1.0 / 255);
  cv::Mat(~Dilated(mask, band_px + 1)).convertTo(outer, CV_32F, 1.0 / 255);
  cv::Mat inner_w, outer_w;
  const cv::Mat person = LocalMean(image_f, inner, 3.0, &inner_w);
  const cv::Mat back = LocalMean(background_f, outer, 3.0, &outer_w);
  const cv::Mat band = Dilated(mask, band_px) & ~Eroded(mask, band_px);
  const double min_contrast2 = 3 * std::pow(6 * noise_sigma, 2);
  int refined = 0;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      if (!band.at<uint8_t>(y, x) || inner_w.at<float>(y, x) < 0.02f ||
          outer_w.at<float>(y, x) < 0.02f)
        continue;
      const cv::Vec3f f = person.at<cv::Vec3f>(y, x);
      const cv::Vec3f b = back.at<cv::Vec3f>(y, x);
      const cv::Vec3f d = f - b;
      const double d2 = d.dot(d);
      if (d2 < min_contrast2) continue;
      const double a = (image_f.at<cv::Vec3f>(y, x) - b).dot(d) / d2;
      mask.at<uint8_t>(y, x) = a >= 0.5 ? 255 : 0;
      ++refined;
    }
  return refined;
}

// Clean-up shared by both modes: classes -> binary mask.
cv::Mat FinishMask(const cv::Mat& image, const cv::Mat& classes,
                   const cv::Mat& image_f, const cv::Mat& background_f,
                   double noise_sigma, const PersonMaskOptions& options,
                   PersonMaskStats& stats) {
  cv::Mat mask = classes >= kMaybePerson;
  if (options.open_px > 0)
    cv::morphologyEx(mask, mask, cv::MORPH_OPEN, Disc(options.open_px));
  if (options.close_px > 0)
    cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, Disc(options.close_px));
  const double min_area = 1e-3 * mask.total();
  if (cv::countNonZero(mask) < min_area)
    Fail(
        "no person found: fewer than 0.1 % of the pixels differ from the "
        "background");
  std::tie(stats.components_kept, stats.components_dropped) =
      KeepLargestComponents(mask, options.min_component_share);
  stats.holes_filled = FillShadowHoles(
      mask, classes, options.max_hole_share * cv::countNonZero(mask));
  if (options.grabcut) {
    RefineByGrabCut(image, classes, options, mask);
    KeepLargestComponents(mask, options.min_component_share);
  }
  stats.boundary_pixels_refined =
      RefineBoundary(image_f, background_f, noise_sigma, options.band_px, mask);
  KeepLargestComponents(mask, options.min_component_share);
  if (cv::countNonZero(mask) < min_area) Fail("no person found after clean-up");
  stats.foreground_share =
      static_cast<double>(cv::countNonZero(mask)) / mask.total();
  stats.shadow_share =
      static_cast<double>(cv::countNonZero(classes == kShadow)) / mask.total();
  return mask;
}

void CheckBgr8(const cv::Mat& image, const char* what) {
  if (image.empty() || image.type() != CV_8UC3)
    Fail("masks: the {} must be a non-empty 8-bit colour image", what);
}

}  // namespace

cv::Mat PersonMaskFromPlate(const cv::Mat& image, const cv::Mat& plate,
                            const PersonMaskOptions& options,
                            PersonMaskStats* stats) {
  options.Check();
  CheckBgr8(image, "image");
  CheckBgr8(plate, "plate");
  if (image.size() != plate.size())
    Fail("the plate is {}x{} but the image is {}x{}", plate.cols, plate.rows,
         image.cols, image.rows);
  cv::Mat absdiff;
  cv::absdiff(image, plate, absdiff);
  double max_diff = 0;
  cv::minMaxLoc(absdiff.reshape(1), nullptr, &max_diff);
  if (max_diff <= 2)
    Fail(
        "the plate is identical to the image: the empty stage must be "
        "recorded without the person");
  PersonMaskStats local;
  PersonMaskStats& s = stats ? *stats : local;
  const cv::Mat image_f = Float3(image), plate_f = Float3(plate);
  const cv::Mat ib = Blurred(image_f), bb = Blurred(plate_f);
  const double sigma = NoiseSigma(ib - bb);
  s.noise_sigma = NoiseSigma(image_f - plate_f);

  // Brightness ratio and colour distortion against the plate.
  cv::Mat alpha(image.size(), CV_32F), classes(image.size(), CV_8U);
  cv::Mat distortion(image.size(), CV_32F), plate_norm(image.size(), CV_32F);
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3f i = ib.at<cv::Vec3f>(y, x) + cv::Vec3f(1, 1, 1);
      const cv::Vec3f b = bb.at<cv::Vec3f>(y, x) + cv::Vec3f(1, 1, 1);
      const float a = i.dot(b) / b.dot(b);
      alpha.at<float>(y, x) = a;
      distortion.at<float>(y, x) = cv::norm(i - a * b);
      plate_norm.at<float>(y, x) = static_cast<float>(cv::norm(b));
    }
  // A shadow is smooth in the ratio; cloth has texture the plate lacks.
  cv::Mat smooth, detail, texture;
  cv::GaussianBlur(alpha, smooth, cv::Size(0, 0), 2.0);
  detail = (alpha - smooth).mul(alpha - smooth);
  cv::blur(detail, texture, cv::Size(5, 5));
  const double tc = options.color_sigmas * sigma;
  const double tb = options.brighter_sigmas * sigma;
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) {
      const float a = alpha.at<float>(y, x), cd = distortion.at<float>(y, x);
      const float b_norm = plate_norm.at<float>(y, x);
      const float up = (a - 1) * b_norm;  // brighter than the plate, levels
      uint8_t c = kBackground;
      if (cd > 2 * tc || up > 2 * tb ||
          a < 0.7 * options.min_shadow_brightness) {
        c = kPerson;
      } else if (cd > tc || up > tb || a < options.min_shadow_brightness) {
        c = kMaybePerson;
      } else if (-up > tb) {
        const double rms = std::sqrt(texture.at<float>(y, x)) * b_norm;
        c = rms > options.shadow_texture_sigmas * sigma ? kMaybePerson
                                                        : kShadow;
      }
      classes.at<uint8_t>(y, x) = c;
    }
  // The background each boundary pixel blends with: the plate, darkened as
  // the nearby background is (shadows reach the feet).
  cv::Mat bg_weight, support;
  cv::Mat(classes <= kShadow).convertTo(bg_weight, CV_32F, 1.0 / 255);
  cv::Mat ratio = LocalMean(alpha, bg_weight, 6.0, &support);
  ratio.setTo(1.f, support < 0.02f);
  cv::Mat ratio3;
  cv::merge(std::vector<cv::Mat>{ratio, ratio, ratio}, ratio3);
  const cv::Mat background_f = plate_f.mul(ratio3);
  return FinishMask(image, classes, image_f, background_f, s.noise_sigma,
                    options, s);
}

cv::Mat PersonMaskFromChroma(const cv::Mat& image,
                             std::optional<cv::Vec3d> key_bgr,
                             const PersonMaskOptions& options,
                             PersonMaskStats* stats) {
  options.Check();
  CheckBgr8(image, "image");
  if (image.cols < 16 || image.rows < 16)
    Fail("masks: the image is too small for a chroma key ({}x{})", image.cols,
         image.rows);
  if (!key_bgr) {
    // Median of the border, per channel.
    std::vector<uint8_t> ch[3];
    const int m = std::max(2, std::min(image.cols, image.rows) / 50);
    for (int y = 0; y < image.rows; ++y)
      for (int x = 0; x < image.cols; ++x) {
        if (x >= m && y >= m && x < image.cols - m && y < image.rows - m)
          continue;
        const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
        for (int c = 0; c < 3; ++c) ch[c].push_back(p[c]);
      }
    cv::Vec3d key;
    for (int c = 0; c < 3; ++c) {
      auto mid = ch[c].begin() + ch[c].size() / 2;
      std::nth_element(ch[c].begin(), mid, ch[c].end());
      key[c] = *mid;
    }
    key_bgr = key;
  }
  const cv::Vec3f k(static_cast<float>((*key_bgr)[0] + 1),
                    static_cast<float>((*key_bgr)[1] + 1),
                    static_cast<float>((*key_bgr)[2] + 1));
  const cv::Vec3f grey(1, 1, 1);
  const double key_saturation = std::acos(
      std::clamp(k.dot(grey) / (cv::norm(k) * cv::norm(grey)), -1.0, 1.0));
  if (key_saturation < 0.25)
    Fail(
        "the key colour ({:.0f}, {:.0f}, {:.0f} BGR) is nearly grey: a "
        "chroma key needs a coloured screen that reaches the image border",
        (*key_bgr)[0], (*key_bgr)[1], (*key_bgr)[2]);
  PersonMaskStats local;
  PersonMaskStats& s = stats ? *stats : local;
  const cv::Mat raw = Float3(image), ib = Blurred(raw);
  cv::Mat classes(image.size(), CV_8U);
  const double tau = options.key_angle_rad;
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3f i = ib.at<cv::Vec3f>(y, x) + grey;
      const float a = i.dot(k) / k.dot(k);
      const double angle =
          std::atan2(cv::norm(i - a * k), std::max(1e-6f, a) * cv::norm(k));
      uint8_t c = kBackground;
      if (angle > 2 * tau || a < 0.7 * options.min_shadow_brightness) {
        c = kPerson;
      } else if (angle > tau || a < options.min_shadow_brightness) {
        c = kMaybePerson;
      } else if (a < 0.85) {
        c = kShadow;
      }
      classes.at<uint8_t>(y, x) = c;
    }
  // Noise from the screen's own pixel-to-pixel variation.
  cv::Mat smooth;
  cv::GaussianBlur(raw, smooth, cv::Size(0, 0), 2.0);
  cv::Mat screen_diff = raw - smooth;
  screen_diff.setTo(cv::Scalar::all(0), classes != kBackground);
  s.noise_sigma = NoiseSigma(screen_diff);
  // The background a boundary pixel blends with: the screen nearby.
  cv::Mat bg_weight, support;
  cv::Mat(classes <= kShadow).convertTo(bg_weight, CV_32F, 1.0 / 255);
  const cv::Mat background_f = LocalMean(raw, bg_weight, 6.0, &support);
  return FinishMask(image, classes, raw, background_f, s.noise_sigma, options,
                    s);
}

double MaskIoU(const cv::Mat& a, const cv::Mat& b) {
  DS_CHECK(a.size() == b.size());
  const int inter = cv::countNonZero((a != 0) & (b != 0));
  const int uni = cv::countNonZero((a != 0) | (b != 0));
  return uni == 0 ? 1.0 : static_cast<double>(inter) / uni;
}

}  // namespace diffustereo
