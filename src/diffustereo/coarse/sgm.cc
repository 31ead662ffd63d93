#include "diffustereo/coarse/sgm.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "diffustereo/util/error.h"

namespace diffustereo {

void SgmOptions::Check() const {
  if (paths != 4 && paths != 8)
    Fail("sgm: paths must be 4 or 8, not {}", paths);
  if (!(p1 >= 0 && p2 >= p1))
    Fail("sgm: penalties must satisfy 0 <= P1 <= P2 (P1 {}, P2 {})", p1, p2);
  if (!(edge_intensity > 0)) Fail("sgm: edge intensity must be positive");
}

namespace {

// One path direction: L_r(p, k) = C(p, k) + min(L_r(q, k), L_r(q, k +- 1) +
// P1, min L_r(q) + P2) - min L_r(q), q = p - (dx, dy), added to `out`.
// Rows run in the order of dy and pixels in the order of dx, so q is done
// before p; two row buffers hold L_r.
void AggregateDirection(const CostVolume& v, const cv::Mat& valid,
                        const cv::Mat& guide, int dx, int dy,
                        const SgmOptions& o, CostVolume* out) {
  const int H = v.height, W = v.width, K = v.labels;
  std::vector<float> prev(static_cast<size_t>(W) * K), cur(prev.size());
  std::vector<float> prev_min(W, 0), cur_min(W, 0);
  std::vector<uint8_t> prev_ok(W, 0), cur_ok(W, 0);
  for (int iy = 0; iy < H; ++iy) {
    const int y = dy >= 0 ? iy : H - 1 - iy;
    const int py = y - dy;
    const uint8_t* valid_row = valid.ptr<uint8_t>(y);
    const float* g = guide.ptr<float>(y);
    const float* gq = (dy != 0 && py >= 0 && py < H) ? guide.ptr<float>(py) : g;
    const bool prev_row_exists = dy == 0 || (py >= 0 && py < H);
    for (int ix = 0; ix < W; ++ix) {
      const int x = dx >= 0 ? ix : W - 1 - ix;
      cur_ok[x] = valid_row[x] != 0;
      if (!cur_ok[x]) continue;
      const int qx = x - dx;
      const float* Lq = nullptr;
      float mq = 0, gqv = 0;
      if (qx >= 0 && qx < W && prev_row_exists) {
        if (dy == 0 && cur_ok[qx]) {
          Lq = cur.data() + static_cast<size_t>(qx) * K;
          mq = cur_min[qx];
          gqv = g[qx];
        } else if (dy != 0 && prev_ok[qx]) {
          Lq = prev.data() + static_cast<size_t>(qx) * K;
          mq = prev_min[qx];
          gqv = gq[qx];
        }
      }
      const float* C = v.At(y, x);
      float* L = cur.data() + static_cast<size_t>(x) * K;
      float* O = out->At(y, x);
      float mn = std::numeric_limits<float>::max();
      if (Lq == nullptr) {
        for (int k = 0; k < K; ++k) {
          L[k] = C[k];
          mn = std::min(mn, L[k]);
          O[k] += L[k];
        }
      } else {
        const float p2 = std::max(
            1.5f * o.p1, o.p2 / (1 + std::fabs(g[x] - gqv) / o.edge_intensity));
        const float jump = mq + p2;
        for (int k = 0; k < K; ++k) {
          float best = std::min(Lq[k], jump);
          if (k > 0) best = std::min(best, Lq[k - 1] + o.p1);
          if (k + 1 < K) best = std::min(best, Lq[k + 1] + o.p1);
          L[k] = C[k] + best - mq;
          mn = std::min(mn, L[k]);
          O[k] += L[k];
        }
      }
      cur_min[x] = mn;
    }
    if (dy != 0) {
      std::swap(prev, cur);
      std::swap(prev_min, cur_min);
      std::swap(prev_ok, cur_ok);
    }
  }
}

}  // namespace

CostVolume AggregateSgm(const CostVolume& volume, const cv::Mat& valid,
                        const cv::Mat& guide, const SgmOptions& options) {
  options.Check();
  DS_CHECK(valid.type() == CV_8U && guide.type() == CV_32F);
  DS_CHECK(valid.rows == volume.height && valid.cols == volume.width);
  DS_CHECK(guide.size() == valid.size());
  DS_CHECK(volume.cost.size() ==
           static_cast<size_t>(volume.height) * volume.width * volume.labels);
  CostVolume out{volume.height, volume.width, volume.labels,
                 std::vector<float>(volume.cost.size(), 0.0f)};
  static const int kDirs[8][2] = {{1, 0}, {-1, 0},  {0, 1},  {0, -1},
                                  {1, 1}, {-1, -1}, {1, -1}, {-1, 1}};
  for (int d = 0; d < options.paths; ++d)
    AggregateDirection(volume, valid, guide, kDirs[d][0], kDirs[d][1], options,
                       &out);
  return out;
}

cv::Mat WinnerTakeAll(const CostVolume& s, const cv::Mat& valid) {
  DS_CHECK(valid.rows == s.height && valid.cols == s.width);
  cv::Mat label(s.height, s.width, CV_32F, cv::Scalar(-1));
  const int K = s.labels;
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      if (!valid.at<uint8_t>(y, x)) continue;
      const float* S = s.At(y, x);
      const int k = static_cast<int>(std::min_element(S, S + K) - S);
      double offset = 0;
      if (k > 0 && k + 1 < K) {
        const double denom = S[k - 1] - 2.0 * S[k] + S[k + 1];
        if (denom > 1e-12)
          offset = std::clamp(0.5 * (S[k - 1] - S[k + 1]) / denom, -0.5, 0.5);
      }
      label.at<float>(y, x) = static_cast<float>(k + offset);
    }
  return label;
}

}  // namespace diffustereo
