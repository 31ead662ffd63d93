#include "diffustereo/coarse/mvs.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/geometry/image_sampling.h"
#include "diffustereo/geometry/pair_geometry.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void MvsOptions::Check() const {
  if (!(scale >= 0 && scale <= 1))
    Fail("mvs: matching scale {} must be within [0, 1] (0 = auto)", scale);
  if (!(relative_scale > 0 && relative_scale <= 1))
    Fail("mvs: relative matching scale {} must be within (0, 1]",
         relative_scale);
  if (window_radius < 1 || window_radius > 7)
    Fail("mvs: window radius {} must be within 1..7", window_radius);
  if (!(label_step_px > 0 && label_step_px <= 4))
    Fail("mvs: label step {} px must be within (0, 4]", label_step_px);
  if (max_labels < 3 || max_labels > 512)
    Fail("mvs: max labels {} must be within 3..512", max_labels);
  if (!(front_margin_m >= 0 && max_band_m > 0))
    Fail("mvs: band margins must be positive");
  if (!(min_texture >= 0) || !(max_match_cost > 0 && max_match_cost <= 2))
    Fail("mvs: texture and cost thresholds out of range");
  if (neighbours < 1 || consistency_neighbours < 1 || consistency_views < 1)
    Fail("mvs: neighbour counts must be >= 1");
  if (!(consistency_m > 0)) Fail("mvs: consistency tolerance must be positive");
  sgm.Check();
}

void HullBands(const std::vector<Camera>& cameras, const TriangleMesh& hull,
               const MvsOptions& options, std::vector<cv::Mat>* near_m,
               std::vector<cv::Mat>* far_m) {
  const RayCaster caster(hull);
  RenderOptions render;
  render.normals = false;
  render.ids = false;
  near_m->assign(cameras.size(), cv::Mat());
  far_m->assign(cameras.size(), cv::Mat());
  // Far enough behind any person-sized hull to start a ray back from.
  constexpr double kBehind = 5.0;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const Camera& cam = cameras[i];
    const cv::Mat front = caster.Render(cam, render).depth_m;
    cv::Mat near(front.size(), CV_32F, cv::Scalar(0));
    cv::Mat far(front.size(), CV_32F, cv::Scalar(0));
    const Eigen::Vector3d center = cam.Center(), axis = cam.ViewDirection();
    ParallelFor(front.rows, [&](int64_t y) {
      for (int x = 0; x < front.cols; ++x) {
        const float z = front.at<float>(y, x);
        if (!(z > 0)) continue;
        const Eigen::Vector3d dir = cam.PixelRay({x, y});
        const double cos = dir.dot(axis);
        const double t_front = z / cos;
        // The last exit is the first hit of the reversed ray from behind.
        const RayHit hit =
            caster.Cast(center + (t_front + kBehind) * dir, -dir, kBehind);
        const double t_exit =
            hit.hit ? t_front + kBehind - hit.distance_m : t_front;
        const double z_exit = std::max(static_cast<double>(z), t_exit * cos);
        near.at<float>(y, x) =
            static_cast<float>(std::max(1e-3, z - options.front_margin_m));
        far.at<float>(y, x) =
            static_cast<float>(std::min(z_exit, z + options.max_band_m));
      }
    });
    (*near_m)[i] = near;
    (*far_m)[i] = far;
  }
}

void DepthBands(const std::vector<cv::Mat>& depth_m, double half_width_m,
                std::vector<cv::Mat>* near_m, std::vector<cv::Mat>* far_m) {
  near_m->clear();
  far_m->clear();
  for (const cv::Mat& d : depth_m) {
    cv::Mat valid = d > 0;
    cv::Mat near = d - half_width_m, far = d + half_width_m;
    near.setTo(0, ~valid | (near <= 0));
    far.setTo(0, ~valid);
    near_m->push_back(near);
    far_m->push_back(far);
  }
}

namespace {

// The value stored in MvsResult::status (CV_8U).
constexpr uint8_t Code(MatchStatus s) { return static_cast<uint8_t>(s); }

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

cv::Mat Box(const cv::Mat& a, int r) {
  cv::Mat out;
  cv::boxFilter(a, out, CV_32F, cv::Size(2 * r + 1, 2 * r + 1),
                cv::Point(-1, -1), true, cv::BORDER_REPLICATE);
  return out;
}

// Into a preallocated `out` (no allocation per label).
void BoxInto(const cv::Mat& a, int r, cv::Mat* out) {
  cv::boxFilter(a, *out, CV_32F, cv::Size(2 * r + 1, 2 * r + 1),
                cv::Point(-1, -1), true, cv::BORDER_REPLICATE);
}

// What one view's search needs.
struct ViewSearch {
  const Camera* m = nullptr;
  std::vector<const Camera*> n;
  std::vector<const cv::Mat*> gray_n;
  cv::Mat gray_m, near, far;  // full matching-scale maps of m
};

struct ViewMatch {
  cv::Mat depth;   // CV_32F, confident depth, 0 = none
  cv::Mat status;  // CV_8U, MatchStatus
  int64_t pixels = 0, matched = 0;
};

// Depth step (metres per label) so that one label moves the match by
// label_step_px in the most sensitive neighbour, at a typical pixel.
double LabelStep(const ViewSearch& s, const cv::Mat& valid,
                 const MvsOptions& o) {
  const cv::Moments mo = cv::moments(valid, true);
  Eigen::Vector2d p(mo.m10 / mo.m00, mo.m01 / mo.m00);
  std::vector<float> z;
  for (int y = 0; y < valid.rows; y += 4)
    for (int x = 0; x < valid.cols; x += 4)
      if (valid.at<uint8_t>(y, x)) z.push_back(s.near.at<float>(y, x));
  std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
  const double d = z[z.size() / 2], h = 0.01;
  double px_per_m = 0;
  for (const Camera* n : s.n)
    px_per_m = std::max(
        px_per_m,
        (FlowAt(*s.m, *n, p, d + h) - FlowAt(*s.m, *n, p, d)).norm() / h);
  return px_per_m > 0 ? o.label_step_px / px_per_m : 0.005;
}

// Adds (as a minimum) the ZNCC cost of neighbour `j` to `volume` over the
// region `roi` of m.
void AddNeighbourCost(const ViewSearch& s, size_t j, const cv::Rect& roi,
                      const cv::Mat& valid, const cv::Mat& m_img,
                      const cv::Mat& mean_m, const cv::Mat& var_m,
                      const cv::Mat& texture, double step,
                      double fallback_depth, const MvsOptions& o,
                      CostVolume* volume) {
  const Camera& m = *s.m;
  const Camera& n = *s.n[j];
  const Eigen::Matrix3d rel = n.R * m.R.transpose();
  const Eigen::Matrix3d A = n.K * rel * m.K.inverse();
  const Eigen::Vector3d b = n.K * (n.t - rel * m.t);
  const int H = roi.height, W = roi.width, r = o.window_radius;
  const float tau2 = static_cast<float>(o.min_texture * o.min_texture);
  // Homogeneous pixel of n = depth * a(pixel) + b.
  cv::Mat ax(H, W, CV_32F), ay(H, W, CV_32F), az(H, W, CV_32F);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const Eigen::Vector3d a = A * Eigen::Vector3d(x + roi.x, y + roi.y, 1);
      ax.at<float>(y, x) = static_cast<float>(a.x());
      ay.at<float>(y, x) = static_cast<float>(a.y());
      az.at<float>(y, x) = static_cast<float>(a.z());
    }
  const float bx = static_cast<float>(b.x()), by = static_cast<float>(b.y()),
              bz = static_cast<float>(b.z());
  const float max_x = static_cast<float>(n.width - 1),
              max_y = static_cast<float>(n.height - 1);
  cv::Mat map_x(H, W, CV_32F), map_y(H, W, CV_32F), inside(H, W, CV_8U);
  cv::Mat warped(H, W, CV_32F), product(H, W, CV_32F), mean_w(H, W, CV_32F),
      mean_ww(H, W, CV_32F), mean_mw(H, W, CV_32F);
  constexpr int kChunk = 16;
  constexpr float kNoEvidence = std::numeric_limits<float>::infinity();
  std::vector<cv::Mat> planes(kChunk);
  for (cv::Mat& p : planes) p.create(H, W, CV_32F);
  for (int k = 0; k < volume->labels; ++k) {
    const float offset = static_cast<float>(k * step);
    for (int y = 0; y < H; ++y) {
      const float* near = s.near.ptr<float>(y + roi.y) + roi.x;
      const uint8_t* ok = valid.ptr<uint8_t>(y);
      const float *pax = ax.ptr<float>(y), *pay = ay.ptr<float>(y),
                  *paz = az.ptr<float>(y);
      float* mx = map_x.ptr<float>(y);
      float* my = map_y.ptr<float>(y);
      uint8_t* in = inside.ptr<uint8_t>(y);
      for (int x = 0; x < W; ++x) {
        const float d =
            ok[x] ? near[x] + offset : static_cast<float>(fallback_depth);
        const float hz = d * paz[x] + bz;
        const float inv = hz > 1e-9f ? 1.0f / hz : 0.0f;
        mx[x] = hz > 1e-9f ? (d * pax[x] + bx) * inv : -1e4f;
        my[x] = hz > 1e-9f ? (d * pay[x] + by) * inv : -1e4f;
        in[x] = mx[x] >= 0 && my[x] >= 0 && mx[x] <= max_x && my[x] <= max_y;
      }
    }
    cv::remap(*s.gray_n[j], warped, map_x, map_y, cv::INTER_LINEAR,
              cv::BORDER_REPLICATE);
    BoxInto(warped, r, &mean_w);
    cv::multiply(warped, warped, product);
    BoxInto(product, r, &mean_ww);
    cv::multiply(m_img, warped, product);
    BoxInto(product, r, &mean_mw);
    cv::Mat& plane = planes[k % kChunk];
    for (int y = 0; y < H; ++y) {
      const uint8_t* ok = valid.ptr<uint8_t>(y);
      const uint8_t* in = inside.ptr<uint8_t>(y);
      const float* mm = mean_m.ptr<float>(y);
      const float* vm = var_m.ptr<float>(y);
      const float* tx = texture.ptr<float>(y);
      const float* mw = mean_w.ptr<float>(y);
      const float* mww = mean_ww.ptr<float>(y);
      const float* mmw = mean_mw.ptr<float>(y);
      float* c = plane.ptr<float>(y);
      for (int x = 0; x < W; ++x) {
        c[x] = kNoEvidence;
        if (!ok[x] || !in[x] || tx[x] < tau2) continue;
        const float var_w = mww[x] - mw[x] * mw[x];
        c[x] = 1.0f;
        if (var_w >= tau2)
          c[x] = std::clamp(
              1.0f - ZnccFromMoments(mm[x], mw[x], vm[x], var_w, mmw[x]), 0.0f,
              2.0f);
      }
    }
    // Labels go into the pixel-major volume a chunk at a time: one cache
    // line per pixel and chunk, not one per label.
    if (k % kChunk == kChunk - 1 || k == volume->labels - 1) {
      const int k0 = k - k % kChunk, count = k % kChunk + 1;
      for (int y = 0; y < H; ++y) {
        const uint8_t* ok = valid.ptr<uint8_t>(y);
        for (int x = 0; x < W; ++x) {
          if (!ok[x]) continue;
          float* slot = volume->At(y, x) + k0;
          for (int i = 0; i < count; ++i)
            slot[i] = std::min(slot[i], planes[i].at<float>(y, x));
        }
      }
    }
  }
}

// Small islands of depth unlike their surroundings are mismatches
// (repetitive texture, grazing surfaces): removed, as in SGM practice.
void RemoveSpeckles(const MvsOptions& o, cv::Mat* depth) {
  if (o.speckle_px <= 0) return;
  constexpr double kUnits = 2000;  // int16 depth in 0.5 mm (up to 16 m)
  cv::Mat q;
  depth->convertTo(q, CV_16S, kUnits);
  q.setTo(0, *depth <= 0 | *depth > 16.0);
  cv::filterSpeckles(q, 0, o.speckle_px,
                     std::max(1.0, o.speckle_range_m * kUnits));
  depth->setTo(0, q == 0);
}

// Variance of the window around its best plane fit: what is left is
// texture. Smooth shading is locally a ramp, and a ramp correlates with
// itself shifted along the epipolar line: no evidence of depth.
cv::Mat TextureVariance(const cv::Mat& img, const cv::Mat& mean,
                        const cv::Mat& var, int r) {
  cv::Mat xs(img.size(), CV_32F), ys(img.size(), CV_32F);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      xs.at<float>(y, x) = static_cast<float>(x);
      ys.at<float>(y, x) = static_cast<float>(y);
    }
  // cov(I, x) = E[I x] - E[I] E[x]; E[x] is the centre away from borders
  // (the replicated border makes the fit approximate there, which is fine).
  const cv::Mat cov_x = Box(img.mul(xs), r) - mean.mul(Box(xs, r));
  const cv::Mat cov_y = Box(img.mul(ys), r) - mean.mul(Box(ys, r));
  const float var_offset = static_cast<float>(r * (r + 1)) / 3.0f;
  cv::Mat out = var - (cov_x.mul(cov_x) + cov_y.mul(cov_y)) / var_offset;
  return cv::max(out, 0.0f);
}

// Cost volume, aggregation and winner of one view.
ViewMatch MatchOneView(const ViewSearch& s, const MvsOptions& o) {
  ViewMatch out;
  out.depth = cv::Mat(s.near.size(), CV_32F, cv::Scalar(0));
  out.status =
      cv::Mat(s.near.size(), CV_8U, cv::Scalar(Code(MatchStatus::kNoSearch)));
  const cv::Mat full_valid = (s.near > 0) & (s.far > s.near);
  if (cv::countNonZero(full_valid) == 0) return out;
  const int r = o.window_radius;
  cv::Rect roi = cv::boundingRect(full_valid);
  roi = cv::Rect(roi.x - r - 1, roi.y - r - 1, roi.width + 2 * r + 2,
                 roi.height + 2 * r + 2) &
        cv::Rect(0, 0, s.near.cols, s.near.rows);
  const cv::Mat valid = full_valid(roi).clone();
  const cv::Mat m_img = s.gray_m(roi).clone();
  const cv::Mat mean_m = Box(m_img, r);
  cv::Mat var_m = Box(m_img.mul(m_img), r) - mean_m.mul(mean_m);
  const cv::Mat texture = TextureVariance(m_img, mean_m, var_m, r);

  double step = LabelStep(s, full_valid, o);
  double longest = 0;
  cv::minMaxLoc(s.far - s.near, nullptr, &longest, nullptr, nullptr,
                full_valid);
  int K = static_cast<int>(std::ceil(longest / step)) + 1;
  if (K > o.max_labels) {
    K = o.max_labels;
    step = longest / (K - 1);
  }
  K = std::max(K, 3);
  CostVolume volume{roi.height, roi.width, K, {}};
  volume.cost.assign(static_cast<size_t>(roi.area()) * K,
                     std::numeric_limits<float>::infinity());
  const double fallback = cv::mean(s.near, full_valid)[0];
  auto t_cost = Clock::now();
  for (size_t j = 0; j < s.n.size(); ++j)
    AddNeighbourCost(s, j, roi, valid, m_img, mean_m, var_m, texture, step,
                     fallback, o, &volume);
  // No evidence (plain window, outside every neighbour) is label-neutral;
  // labels past the band's far side are as bad as a cost can be.
  const float tau2 = static_cast<float>(o.min_texture * o.min_texture);
  for (int y = 0; y < roi.height; ++y)
    for (int x = 0; x < roi.width; ++x) {
      if (!valid.at<uint8_t>(y, x)) continue;
      float* c = volume.At(y, x);
      const bool plain = texture.at<float>(y, x) < tau2;
      const float band = s.far.at<float>(y + roi.y, x + roi.x) -
                         s.near.at<float>(y + roi.y, x + roi.x);
      const int last = std::min(K - 1, static_cast<int>(band / step + 0.5));
      for (int k = 0; k < K; ++k) {
        if (plain || !std::isfinite(c[k])) c[k] = 1.0f;
        if (k > last) c[k] = 2.0f;
      }
    }
  const double cost_s = Since(t_cost);
  auto t_sgm = Clock::now();
  const CostVolume sum = AggregateSgm(volume, valid, m_img, o.sgm);
  if (getenv("DS_MVS_TIMING"))
    fprintf(stderr, "view: %dx%d K=%d valid=%d cost %.2f s sgm %.2f s\n",
            roi.width, roi.height, K, cv::countNonZero(valid), cost_s,
            Since(t_sgm));
  const cv::Mat label = WinnerTakeAll(sum, valid);
  for (int y = 0; y < roi.height; ++y)
    for (int x = 0; x < roi.width; ++x) {
      if (!valid.at<uint8_t>(y, x)) continue;
      ++out.pixels;
      const float f = label.at<float>(y, x);
      const int k = std::clamp(static_cast<int>(std::lround(f)), 0, K - 1);
      const float band = s.far.at<float>(y + roi.y, x + roi.x) -
                         s.near.at<float>(y + roi.y, x + roi.x);
      const int last = std::min(K - 1, static_cast<int>(band / step + 0.5));
      // A winner at the band's ends means the surface may lie outside it.
      uint8_t& status = out.status.at<uint8_t>(y + roi.y, x + roi.x);
      if (texture.at<float>(y, x) < tau2) {
        status = Code(MatchStatus::kPlain);
      } else if (k == 0 || k >= last) {
        status = Code(MatchStatus::kBandEnd);
      } else if (volume.At(y, x)[k] > o.max_match_cost) {
        status = Code(MatchStatus::kPoorMatch);
      } else {
        status = Code(
            MatchStatus::kSpeckle);  // until it survives the speckle filter
        out.depth.at<float>(y + roi.y, x + roi.x) =
            s.near.at<float>(y + roi.y, x + roi.x) +
            static_cast<float>(f * step);
      }
    }
  RemoveSpeckles(o, &out.depth);
  out.status.setTo(Code(MatchStatus::kInconsistent), out.depth > 0);
  out.matched = cv::countNonZero(out.depth > 0);
  return out;
}

// Ring neighbours of every view, `per_side` on each side, nearest first.
std::vector<std::vector<int>> RingNeighbours(const Rig& rig, int per_side) {
  const RingLayout layout = ComputeRingLayout(rig);
  const int n = static_cast<int>(layout.order.size());
  std::vector<int> position(n);
  for (int i = 0; i < n; ++i) position[layout.order[i]] = i;
  std::vector<std::vector<int>> out(n);
  for (int v = 0; v < n; ++v)
    for (int k = 1; k <= per_side; ++k)
      for (int sign : {-1, 1}) {
        const int u = layout.order[((position[v] + sign * k) % n + n) % n];
        if (u != v &&
            std::find(out[v].begin(), out[v].end(), u) == out[v].end())
          out[v].push_back(u);
      }
  return out;
}

// Keeps a depth where at least `consistency_views` neighbours' depths agree
// at its reprojection.
cv::Mat ConsistentDepth(int v, const std::vector<Camera>& cams,
                        const std::vector<cv::Mat>& raw,
                        const std::vector<int>& neighbours,
                        const MvsOptions& o) {
  cv::Mat out(raw[v].size(), CV_32F, cv::Scalar(0));
  for (int y = 0; y < raw[v].rows; ++y)
    for (int x = 0; x < raw[v].cols; ++x) {
      const float d = raw[v].at<float>(y, x);
      if (!(d > 0)) continue;
      const Eigen::Vector3d p = cams[v].Unproject({x, y}, d);
      int agree = 0;
      for (int n : neighbours) {
        Eigen::Vector2d uv;
        if (!cams[n].ProjectIfInFront(p, &uv)) continue;
        const int qx = static_cast<int>(std::lround(uv.x()));
        const int qy = static_cast<int>(std::lround(uv.y()));
        if (qx < 0 || qy < 0 || qx >= raw[n].cols || qy >= raw[n].rows)
          continue;
        const float dn = raw[n].at<float>(qy, qx);
        agree += dn > 0 &&
                 std::abs(cams[n].CamFromWorld(p).z() - dn) < o.consistency_m;
      }
      if (agree >= o.consistency_views) out.at<float>(y, x) = d;
    }
  return out;
}

}  // namespace

cv::Mat MatchView(const Camera& m, const cv::Mat& image_m,
                  const std::vector<Camera>& neighbours,
                  const std::vector<cv::Mat>& neighbour_images,
                  const cv::Mat& near_m, const cv::Mat& far_m,
                  const MvsOptions& options, cv::Mat* status) {
  options.Check();
  DS_CHECK(neighbours.size() == neighbour_images.size() && !neighbours.empty());
  DS_CHECK(near_m.size() == image_m.size() && far_m.size() == image_m.size());
  std::vector<cv::Mat> gray;
  for (const cv::Mat& img : neighbour_images) gray.push_back(Gray01(img));
  ViewSearch s;
  s.m = &m;
  for (size_t i = 0; i < neighbours.size(); ++i) {
    s.n.push_back(&neighbours[i]);
    s.gray_n.push_back(&gray[i]);
  }
  s.gray_m = Gray01(image_m);
  s.near = near_m;
  s.far = far_m;
  ViewMatch match = MatchOneView(s, options);
  if (status) *status = match.status;
  return match.depth;
}

cv::Mat UnmatchedMask(const cv::Mat& status, cv::Size size) {
  DS_CHECK(status.type() == CV_8U);
  const cv::Mat searched =
      status != static_cast<uint8_t>(MatchStatus::kNoSearch);
  const cv::Mat kept = status == static_cast<uint8_t>(MatchStatus::kConsistent);
  cv::Mat mask = searched & ~kept;
  if (mask.size() != size)
    cv::resize(mask, mask, size, 0, 0, cv::INTER_NEAREST);
  return mask;
}

double MatchingScale(const Camera& camera, const MvsOptions& options) {
  return options.relative_scale *
         (options.scale > 0 ? options.scale : ScaleToFit(camera, 1024));
}

MvsResult MatchViews(const Rig& rig, const std::vector<cv::Mat>& images,
                     const BandFunction& band, const MvsOptions& options,
                     const std::function<void(const std::string&)>& progress) {
  options.Check();
  const int nv = static_cast<int>(rig.cameras.size());
  DS_CHECK(static_cast<int>(images.size()) == nv);
  MvsResult res;
  auto t0 = Clock::now();
  std::vector<cv::Mat> gray(nv);
  for (int i = 0; i < nv; ++i) {
    const Camera& c = rig.cameras[i];
    res.cameras.push_back(ScaledCamera(c, MatchingScale(c, options)));
    cv::Mat small;
    cv::resize(images[i], small,
               cv::Size(res.cameras[i].width, res.cameras[i].height), 0, 0,
               cv::INTER_AREA);
    res.images.push_back(small);
    gray[i] = Gray01(small);
  }
  std::vector<cv::Mat> near, far;
  band(res.cameras, &near, &far);
  DS_CHECK(static_cast<int>(near.size()) == nv &&
           static_cast<int>(far.size()) == nv);
  res.stats.band_s = Since(t0);

  t0 = Clock::now();
  const auto match_nbrs = RingNeighbours(rig, options.neighbours);
  res.raw_depth_m.assign(nv, cv::Mat());
  std::vector<ViewMatch> matches(nv);
  std::atomic<int> done{0};
  ParallelFor(
      nv,
      [&](int64_t v) {
        ThrowIfInterrupted();
        ViewSearch s;
        s.m = &res.cameras[v];
        for (int n : match_nbrs[v]) {
          s.n.push_back(&res.cameras[n]);
          s.gray_n.push_back(&gray[n]);
        }
        s.gray_m = gray[v];
        s.near = near[v];
        s.far = far[v];
        matches[v] = MatchOneView(s, options);
        const int k = ++done;
        if (progress && ThreadIndex() == 0)
          progress(fmt::format("matching views {}/{}", k, nv));
      },
      options.num_threads);
  for (int v = 0; v < nv; ++v) {
    res.raw_depth_m[v] = matches[v].depth;
    res.status.push_back(matches[v].status);
    res.stats.pixels += matches[v].pixels;
    res.stats.matched += matches[v].matched;
  }
  res.stats.match_s = Since(t0);

  t0 = Clock::now();
  const auto check_nbrs = RingNeighbours(rig, options.consistency_neighbours);
  res.depth_m.assign(nv, cv::Mat());
  ParallelFor(
      nv,
      [&](int64_t v) {
        res.depth_m[v] =
            ConsistentDepth(static_cast<int>(v), res.cameras, res.raw_depth_m,
                            check_nbrs[v], options);
      },
      options.num_threads);
  for (int v = 0; v < nv; ++v) {
    res.stats.consistent += cv::countNonZero(res.depth_m[v] > 0);
    res.status[v].setTo(Code(MatchStatus::kConsistent), res.depth_m[v] > 0);
  }
  res.stats.check_s = Since(t0);
  return res;
}

}  // namespace diffustereo
