// The stereo networks, their inputs, the model file and weight utilities.
#include "diffustereo/stereo/model.h"

#include <cstring>
#include <opencv2/imgproc.hpp>

#include "diffustereo/stereo/model_impl.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace F = torch::nn::functional;

// ---------------------------------------------------------------- modules

BlockImpl::BlockImpl(int in, int out, int time_dim) {
  c1 = register_module(
      "c1", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).padding(1)));
  c2 = register_module(
      "c2",
      torch::nn::Conv2d(torch::nn::Conv2dOptions(out, out, 3).padding(1)));
  if (in != out)
    skip = register_module(
        "skip", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 1)));
  if (time_dim > 0)
    time = register_module("time", torch::nn::Linear(time_dim, out));
}

torch::Tensor BlockImpl::forward(const torch::Tensor& x,
                                 const torch::Tensor& temb) {
  torch::Tensor h = torch::silu(c1(x));
  if (time && temb.defined()) h = h + time(temb).unsqueeze(-1).unsqueeze(-1);
  h = c2(h);
  return torch::silu(h + (skip ? skip(x) : x));
}

UNetImpl::UNetImpl(int in, int out, int base, int levels_, int time_dim)
    : levels(levels_) {
  std::vector<int> ch(levels);
  for (int l = 0; l < levels; ++l) ch[l] = base * (l + 1);
  stem = register_module(
      "stem",
      torch::nn::Conv2d(torch::nn::Conv2dOptions(in, ch[0], 3).padding(1)));
  for (int l = 0; l < levels; ++l)
    enc.push_back(
        register_module("enc" + std::to_string(l),
                        Block(l == 0 ? ch[0] : ch[l - 1], ch[l], time_dim)));
  for (int l = levels - 2; l >= 0; --l)
    dec.push_back(register_module("dec" + std::to_string(l),
                                  Block(ch[l + 1] + ch[l], ch[l], time_dim)));
  head = register_module(
      "head", torch::nn::Conv2d(torch::nn::Conv2dOptions(ch[0], out, 1)));
  // Start at "no correction": the coarse flow.
  torch::NoGradGuard no_grad;
  head->weight.zero_();
  head->bias.zero_();
}

std::pair<torch::Tensor, torch::Tensor> UNetImpl::forward(
    const torch::Tensor& x, const torch::Tensor& temb) {
  torch::Tensor h = torch::silu(stem(x));
  std::vector<torch::Tensor> skips;
  for (int l = 0; l < levels; ++l) {
    if (l > 0) h = torch::avg_pool2d(h, 2);
    h = enc[l](h, temb);
    skips.push_back(h);
  }
  for (int k = 0, l = levels - 2; l >= 0; --l, ++k) {
    h = F::interpolate(h, F::InterpolateFuncOptions()
                              .scale_factor(std::vector<double>{2.0, 2.0})
                              .mode(torch::kNearest));
    h = dec[k](torch::cat({h, skips[l]}, 1), temb);
  }
  return {head(h), h};
}

TimeEmbeddingImpl::TimeEmbeddingImpl(int d) : dim(d) {
  l1 = register_module("l1", torch::nn::Linear(dim, dim));
  l2 = register_module("l2", torch::nn::Linear(dim, dim));
}

torch::Tensor TimeEmbeddingImpl::forward(const torch::Tensor& t01) {
  const int half = dim / 2;
  const torch::Tensor freqs = torch::exp(torch::arange(half, torch::kFloat) *
                                         (-std::log(1000.0) / half));
  const torch::Tensor args = t01.unsqueeze(1) * 1000.0 * freqs.unsqueeze(0);
  const torch::Tensor emb = torch::cat({torch::sin(args), torch::cos(args)}, 1);
  return l2(torch::silu(l1(emb)));
}

FeatureNetImpl::FeatureNetImpl(int channels) {
  const int widths[5] = {3, 16, 16, 16, channels};
  for (int l = 0; l < 4; ++l)
    convs.push_back(register_module(
        "c" + std::to_string(l),
        torch::nn::Conv2d(
            torch::nn::Conv2dOptions(widths[l], widths[l + 1], 3).padding(1))));
}

torch::Tensor FeatureNetImpl::forward(const torch::Tensor& image) {
  torch::Tensor h = image;
  for (size_t l = 0; l < convs.size(); ++l) {
    h = convs[l](h);
    if (l + 1 < convs.size()) h = torch::silu(h);
  }
  return h / h.norm(2, 1, true).clamp_min(1e-4);
}

StereoNets::StereoNets(const StereoModelConfig& c)
    : config(c), schedule(DiffusionSchedule::Quadratic(c.T)) {
  root = std::make_shared<torch::nn::Module>("StereoModel");
  if (c.IsCostNet()) {
    const int labels = c.NumOffsets();
    const int inputs =
        kCostNetBase + labels * c.cost_views + (c.cost_views == 2 ? 1 : 0);
    diffusion = UNet(inputs, labels, c.base_channels, c.levels, 0);
    root->register_module("costnet", diffusion.ptr());
    // The logits start as the ZNCC curve itself (winner-take-all); o's
    // curve, where o sees the point, at half weight.
    cost_gain = root->register_parameter("cost_gain", torch::full({1}, 8.0f));
    if (c.cost_views == 2)
      cost_gain_o =
          root->register_parameter("cost_gain_o", torch::full({1}, 4.0f));
    return;
  }
  global = UNet(kGlobalInputs, 1, c.base_channels, c.levels, 0);
  global_features = torch::nn::Conv2d(torch::nn::Conv2dOptions(
      c.base_channels, std::max(1, c.global_channels), 1));
  diffusion = UNet(kDiffusionBase + c.global_channels + c.CorrelationChannels(),
                   1, c.base_channels, c.levels, c.time_dim);
  time = TimeEmbedding(c.time_dim);
  root->register_module("global", global.ptr());
  root->register_module("global_features", global_features.ptr());
  root->register_module("diffusion", diffusion.ptr());
  root->register_module("time", time.ptr());
  if (c.feature_channels > 0) {
    features = FeatureNet(c.feature_channels);
    root->register_module("features", features.ptr());
  }
}

std::vector<std::pair<std::string, torch::Tensor>> StereoNets::NamedParameters()
    const {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& item : root->named_parameters(true))
    out.push_back({item.key(), item.value()});
  return out;
}

// ---------------------------------------------------------------- model

const StereoNets& NetsOf(const StereoModel& model) { return *model.nets_; }
StereoNets& NetsOf(StereoModel* model) { return *model->nets_; }

StereoModel::StereoModel() = default;
StereoModel::StereoModel(StereoModel&&) noexcept = default;
StereoModel& StereoModel::operator=(StereoModel&&) noexcept = default;
StereoModel::~StereoModel() = default;

StereoModel StereoModel::Create(const StereoModelConfig& config,
                                uint64_t seed) {
  config.Check();
  torch::manual_seed(seed);
  StereoModel model;
  model.nets_ = std::make_unique<StereoNets>(config);
  return model;
}

const StereoModelConfig& StereoModel::config() const { return nets_->config; }
StereoModelConfig& StereoModel::mutable_config() { return nets_->config; }

int64_t StereoModel::NumParameters() const {
  int64_t n = 0;
  for (const auto& p : nets_->NamedParameters()) n += p.second.numel();
  return n;
}

int StereoModel::ReceptiveRadius() const {
  // stem 1; two 3x3 convs per block at scale 2^l, encoder and decoder;
  // pooling/upsampling misalignment up to 2^(L-1).
  const int L = nets_->config.levels;
  int r = 1;
  for (int l = 0; l < L; ++l) r += 2 << l;
  for (int l = 0; l + 1 < L; ++l) r += 2 << l;
  return r + (1 << (L - 1)) + nets_->config.zncc_window / 2;
}

void StereoModel::Save(const std::filesystem::path& path) const {
  std::string payload;
  std::vector<ModelFileTensor> tensors;
  for (const auto& [name, tensor] : nets_->NamedParameters()) {
    const torch::Tensor t = tensor.detach().contiguous().to(torch::kFloat);
    tensors.push_back({name, t.sizes().vec(), t.numel()});
    payload.append(reinterpret_cast<const char*>(t.data_ptr<float>()),
                   t.numel() * sizeof(float));
  }
  WriteFileAtomic(path, SerializeModelFile(nets_->config, NumParameters(),
                                           tensors, payload));
}

StereoModel StereoModel::Load(const std::filesystem::path& path) {
  const std::string what = path.string();
  const std::string bytes = ReadFile(path);
  const ModelFile file = ParseModelFile(bytes, what);
  StereoModel model = Create(file.config, 0);
  const auto params = model.nets_->NamedParameters();
  if (file.tensors.size() != params.size())
    Fail("{}: {} tensors in the file, the architecture has {}", what,
         file.tensors.size(), params.size());
  size_t at = file.payload_offset;
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < params.size(); ++i) {
    const auto& [name, tensor] = params[i];
    const ModelFileTensor& t = file.tensors[i];
    if (t.name != name || t.shape != tensor.sizes().vec())
      Fail("{}: tensor #{} is '{}' {}, the architecture expects '{}' {}", what,
           i, t.name, nlohmann::json(t.shape).dump(), name,
           nlohmann::json(tensor.sizes().vec()).dump());
    const size_t n = tensor.numel() * sizeof(float);
    std::memcpy(tensor.data_ptr<float>(), bytes.data() + at, n);
    at += n;
  }
  return model;
}

// ---------------------------------------------------------------- inputs

torch::Tensor ImageTensor(const cv::Mat& bgr) {
  DS_CHECK(bgr.type() == CV_8UC3);
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(rgb, CV_32FC3, 2.0 / 255.0, -1.0);
  return torch::from_blob(rgb.data, {rgb.rows, rgb.cols, 3}, torch::kFloat)
      .permute({2, 0, 1})
      .clone();
}

torch::Tensor MatTensor(const cv::Mat& m) {
  DS_CHECK(m.depth() == CV_32F);
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  return torch::from_blob(const_cast<uchar*>(c.data),
                          {c.rows, c.cols, c.channels()}, torch::kFloat)
      .permute({2, 0, 1})
      .clone();
}

namespace {

// Square crop around the valid pixels, mapped onto the G x G global grid:
// full-res x = scale * g + offset.
struct GlobalFrame {
  double scale = 1, offset_x = 0, offset_y = 0;
  int G = 0;
};

GlobalFrame MakeGlobalFrame(const PairData& pair, int G) {
  const cv::Rect box = cv::boundingRect(pair.valid);
  DS_CHECK(box.area() > 0);
  const double side = 1.1 * std::max(box.width, box.height) + 8;
  GlobalFrame f;
  f.G = G;
  f.scale = side / G;
  f.offset_x = box.x + 0.5 * box.width - 0.5 * side + 0.5 * f.scale - 0.5;
  f.offset_y = box.y + 0.5 * box.height - 0.5 * side + 0.5 * f.scale - 0.5;
  return f;
}

cv::Mat ToGlobal(const cv::Mat& full, const GlobalFrame& f, int interpolation) {
  // Anti-alias before downsampling (into a new image: `full` is the caller's).
  cv::Mat src;
  if (interpolation == cv::INTER_LINEAR && f.scale > 1.5) {
    cv::GaussianBlur(full, src, cv::Size(0, 0), 0.5 * f.scale);
  } else {
    src = full;
  }
  cv::Mat A = (cv::Mat_<double>(2, 3) << f.scale, 0, f.offset_x, 0, f.scale,
               f.offset_y);
  cv::Mat out;
  cv::warpAffine(src, out, A, cv::Size(f.G, f.G),
                 interpolation | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT);
  return out;
}

}  // namespace

GlobalInputs MakeGlobalInputs(const StereoNets& model, const PairData& pair) {
  const int G = model.config.global_size;
  const GlobalFrame frame = MakeGlobalFrame(pair, G);
  GlobalInputs g;
  g.scale = frame.scale;
  g.offset_x = frame.offset_x;
  g.offset_y = frame.offset_y;
  // Image n seen through the coarse flow, at m's pixels.
  cv::Mat map(pair.flow.size(), CV_32FC2);
  for (int y = 0; y < map.rows; ++y)
    for (int x = 0; x < map.cols; ++x)
      map.at<cv::Vec2f>(y, x) = pair.flow.at<cv::Vec2f>(y, x) + cv::Vec2f(x, y);
  cv::Mat warped;
  cv::remap(pair.image_n, warped, map, cv::noArray(), cv::INTER_LINEAR,
            cv::BORDER_CONSTANT);
  cv::Mat valid_f;
  pair.valid.convertTo(valid_f, CV_32F, 1.0 / 255);
  const torch::Tensor im =
      ImageTensor(ToGlobal(pair.image_m, frame, cv::INTER_LINEAR));
  const torch::Tensor iw =
      ImageTensor(ToGlobal(warped, frame, cv::INTER_LINEAR));
  const torch::Tensor e =
      MatTensor(ToGlobal(pair.epipolar, frame, cv::INTER_NEAREST));
  const torch::Tensor v = MatTensor(ToGlobal(valid_f, frame, cv::INTER_LINEAR))
                              .gt(0.5)
                              .to(torch::kFloat);
  g.input = torch::cat({im * v, iw * v, (im - iw) * v, e, v}, 0).unsqueeze(0);
  if (!pair.gt_residual.empty()) {
    const double limit =
        model.config.max_residual_px / model.config.residual_scale_px;
    cv::Mat weight_f;
    pair.gt_weight.convertTo(weight_f, CV_32F, 1.0 / 255);
    cv::Mat target = pair.gt_residual / model.config.residual_scale_px;
    cv::min(cv::max(target, -limit), limit, target);
    const cv::Mat wl = ToGlobal(weight_f, frame, cv::INTER_LINEAR);
    const cv::Mat tl = ToGlobal(target.mul(weight_f), frame, cv::INTER_LINEAR);
    const cv::Mat mean = tl / cv::max(wl, 1e-6);
    g.target = MatTensor(mean).unsqueeze(0);
    g.weight = MatTensor(wl).gt(0.5).to(torch::kFloat).unsqueeze(0);
  }
  return g;
}

torch::Tensor RunGlobal(const StereoNets& model, const GlobalInputs& in) {
  auto [residual, features] = model.global->forward(in.input, torch::Tensor());
  return torch::cat({residual, model.global_features(features)}, 1);
}

torch::Tensor GlobalOverRegion(const GlobalInputs& in,
                               const torch::Tensor& low_res, int x0, int y0,
                               int w, int h) {
  const int64_t G = low_res.size(2);
  const torch::Tensor xs =
      (torch::arange(x0, x0 + w, torch::kFloat) - in.offset_x) / in.scale *
          (2.0 / (G - 1)) -
      1.0;
  const torch::Tensor ys =
      (torch::arange(y0, y0 + h, torch::kFloat) - in.offset_y) / in.scale *
          (2.0 / (G - 1)) -
      1.0;
  const torch::Tensor grid =
      torch::stack(
          {xs.unsqueeze(0).expand({h, w}), ys.unsqueeze(1).expand({h, w})}, 2)
          .unsqueeze(0);
  return F::grid_sample(low_res, grid,
                        F::GridSampleFuncOptions()
                            .mode(torch::kBilinear)
                            .padding_mode(torch::kBorder)
                            .align_corners(true))
      .squeeze(0);
}

torch::Tensor ImageFeatures(const StereoNets& model,
                            const torch::Tensor& image) {
  DS_CHECK(model.features);
  return model.features->forward(image.unsqueeze(0)).squeeze(0);
}

std::vector<double> CorrelationOffsets(const StereoModelConfig& config) {
  if (config.IsCostNet()) {
    std::vector<double> labels;
    for (int k = -config.cost_radius; k <= config.cost_radius; ++k)
      labels.push_back(k * config.cost_step_px);
    return labels;
  }
  std::vector<double> out = {0.0};
  for (double spacing : config.corr_spacings_px)
    for (int k = -config.corr_radius; k <= config.corr_radius; ++k)
      if (k != 0) out.push_back(spacing * k);
  return out;
}

namespace {

// `source` (1 x C x H x W, its pixel (0, 0) at (x0, y0) of n) sampled at
// (qx, qy) + o d for every offset o of the config (d: `direction`, 2 x H x
// W, e for n), one C x H x W at a time.
template <typename Body>
void ForEachOffsetSample(
    const StereoNets& model, const torch::Tensor& source, int x0, int y0,
    const torch::Tensor& direction, const torch::Tensor& qx,
    const torch::Tensor& qy,
    torch::nn::functional::GridSampleFuncOptions::padding_mode_t padding,
    Body body) {
  const int64_t w = source.size(3), h = source.size(2);
  const torch::Tensor gx = (qx - x0) * (2.0 / (w - 1)) - 1.0;
  const torch::Tensor gy = (qy - y0) * (2.0 / (h - 1)) - 1.0;
  const torch::Tensor ex = direction[0] * (2.0 / (w - 1));
  const torch::Tensor ey = direction[1] * (2.0 / (h - 1));
  for (double o : CorrelationOffsets(model.config)) {
    const torch::Tensor grid =
        torch::stack({gx + ex * o, gy + ey * o}, 2).unsqueeze(0);
    body(F::grid_sample(source, grid,
                        F::GridSampleFuncOptions()
                            .mode(torch::kBilinear)
                            .padding_mode(padding)
                            .align_corners(true))
             .squeeze(0));
  }
}

}  // namespace

torch::Tensor Correlation(const StereoNets& model, const RegionTensors& r,
                          const torch::Tensor& qx, const torch::Tensor& qy) {
  DS_CHECK(r.feat_m.defined() && r.feat_n.defined());
  std::vector<torch::Tensor> out;
  // One offset at a time: memory stays at one F x H x W sample.
  ForEachOffsetSample(model, r.feat_n, r.feat_n_x0, r.feat_n_y0, r.epipolar, qx,
                      qy, torch::kZeros, [&](const torch::Tensor& sampled) {
                        out.push_back((sampled * r.feat_m).sum(0, true));
                      });
  return torch::cat(out, 0);
}

torch::Tensor GreyImage(const torch::Tensor& image) {
  return image.mean(-3, true);
}

namespace {

torch::Tensor BoxMean(const torch::Tensor& x, int window) {  // 1 x H x W
  return F::avg_pool2d(x.unsqueeze(0), F::AvgPool2dFuncOptions(window)
                                           .stride(1)
                                           .padding(window / 2)
                                           .count_include_pad(false))
      .squeeze(0);
}

// ZNCC of m's grey windows with `grey` (1 x 1 x H' x W', a whole view)
// sampled at (qx, qy) + o direction for every offset o: #O x H x W.
torch::Tensor ZnccAlong(const StereoNets& model, const torch::Tensor& image_m,
                        const torch::Tensor& grey,
                        const torch::Tensor& direction, const torch::Tensor& qx,
                        const torch::Tensor& qy) {
  const int w = model.config.zncc_window;
  DS_CHECK(w > 0);
  // Flat windows (variance below this; images in [-1, 1]) give ~0.
  constexpr double kFlat = 1e-4;
  const torch::Tensor gm = GreyImage(image_m);
  const torch::Tensor mean_m = BoxMean(gm, w);
  const torch::Tensor var_m =
      (BoxMean(gm * gm, w) - mean_m * mean_m).clamp_min(0);
  std::vector<torch::Tensor> out;
  ForEachOffsetSample(
      model, grey, 0, 0, direction, qx, qy, torch::kBorder,
      [&](const torch::Tensor& s) {
        const torch::Tensor mean_n = BoxMean(s, w);
        const torch::Tensor var_n =
            (BoxMean(s * s, w) - mean_n * mean_n).clamp_min(0);
        const torch::Tensor cov = BoxMean(gm * s, w) - mean_m * mean_n;
        out.push_back(cov / (var_m * var_n + kFlat * kFlat).sqrt());
      });
  return torch::cat(out, 0);
}

}  // namespace

torch::Tensor Zncc(const StereoNets& model, const RegionTensors& r,
                   const torch::Tensor& qx, const torch::Tensor& qy) {
  // n's grey image once per region, not once per step.
  const torch::Tensor gn = r.grey_n.defined() ? r.grey_n : GreyImage(r.image_n);
  return ZnccAlong(model, r.image_m, gn, r.epipolar, qx, qy);
}

std::pair<torch::Tensor, torch::Tensor> SamplePoints(const StereoNets& model,
                                                     const RegionTensors& r,
                                                     const torch::Tensor& y) {
  const int h = r.height, w = r.width;
  const torch::Tensor xs =
      torch::arange(r.x0, r.x0 + w, torch::kFloat).unsqueeze(0).expand({h, w});
  const torch::Tensor ys =
      torch::arange(r.y0, r.y0 + h, torch::kFloat).unsqueeze(1).expand({h, w});
  const torch::Tensor shift = y[0] * model.config.residual_scale_px;
  return {xs + r.flow[0] + r.epipolar[0] * shift,
          ys + r.flow[1] + r.epipolar[1] * shift};
}

torch::Tensor DiffusionInput(const StereoNets& model, const RegionTensors& r,
                             const torch::Tensor& y) {
  const auto [qx, qy] = SamplePoints(model, r, y);
  const int64_t wn = r.image_n.size(3), hn = r.image_n.size(2);
  const torch::Tensor grid =
      torch::stack({qx * (2.0 / (wn - 1)) - 1.0, qy * (2.0 / (hn - 1)) - 1.0},
                   2)
          .unsqueeze(0);
  const torch::Tensor iw = F::grid_sample(r.image_n, grid,
                                          F::GridSampleFuncOptions()
                                              .mode(torch::kBilinear)
                                              .padding_mode(torch::kZeros)
                                              .align_corners(true))
                               .squeeze(0);
  const torch::Tensor& v = r.valid;
  std::vector<torch::Tensor> parts = {
      r.image_m * v, iw * v, (r.image_m - iw) * v, y * v, r.epipolar, v,
      r.global};
  if (model.config.feature_channels > 0)
    parts.push_back(Correlation(model, r, qx, qy) * v);
  if (model.config.zncc_window > 0) parts.push_back(Zncc(model, r, qx, qy) * v);
  return torch::cat(parts, 0);
}

torch::Tensor CostNetInput(const StereoNets& model, const RegionTensors& r) {
  DS_CHECK(model.config.IsCostNet());
  const auto [qx, qy] =
      SamplePoints(model, r, torch::zeros({1, r.height, r.width}));
  const torch::Tensor& v = r.valid;
  const torch::Tensor unmatched =
      r.unmatched.defined() ? r.unmatched : torch::zeros_like(v);
  std::vector<torch::Tensor> parts = {
      r.image_m * v, r.epipolar, v, unmatched * v, Zncc(model, r, qx, qy) * v};
  if (model.config.cost_views == 2) {
    const int labels = model.config.NumOffsets();
    if (r.flow_o.defined()) {
      const torch::Tensor seen = r.seen_o * v;
      const torch::Tensor qx_o = qx - r.flow[0] + r.flow_o[0];
      const torch::Tensor qy_o = qy - r.flow[1] + r.flow_o[1];
      parts.push_back(
          ZnccAlong(model, r.image_m, r.grey_o, r.step_o, qx_o, qy_o) * seen);
      parts.push_back(seen);
    } else {  // no third view: no evidence from it
      parts.push_back(torch::zeros({labels + 1, r.height, r.width}));
    }
  }
  return torch::cat(parts, 0);
}

torch::Tensor CostNetLogits(const StereoNets& model,
                            const torch::Tensor& input) {
  const int labels = model.config.NumOffsets();
  const torch::Tensor cost = input.narrow(1, kCostNetBase, labels);
  torch::Tensor logits =
      model.diffusion->forward(input, torch::Tensor()).first +
      model.cost_gain * cost;
  // o's curve is already 0 where o does not see the point.
  if (model.config.cost_views == 2)
    logits = logits +
             model.cost_gain_o * input.narrow(1, kCostNetBase + labels, labels);
  return logits;
}

std::pair<torch::Tensor, torch::Tensor> DecodeCostNet(
    const StereoModelConfig& config, const torch::Tensor& logits) {
  const int labels = config.NumOffsets();
  const torch::Tensor p = torch::softmax(logits, 0);
  const torch::Tensor best = p.argmax(0, true);
  std::vector<torch::Tensor> idx;
  for (int k = -kCostNetPeak; k <= kCostNetPeak; ++k)
    idx.push_back((best + k).clamp(0, labels - 1));
  const torch::Tensor index = torch::cat(idx, 0);
  // Labels clamped at the ends count once.
  const torch::Tensor offset = torch::arange(-kCostNetPeak, kCostNetPeak + 1)
                                   .view({-1, 1, 1})
                                   .expand_as(index);
  const torch::Tensor unique = ((best + offset) == index).to(torch::kFloat);
  const torch::Tensor pw = p.gather(0, index) * unique;
  const torch::Tensor mass = pw.sum(0, true);
  const torch::Tensor label_px =
      (index.to(torch::kFloat) - config.cost_radius) * config.cost_step_px;
  return {(pw * label_px).sum(0, true) / mass.clamp_min(1e-6), mass};
}

// ---------------------------------------------------------------- regions

torch::Tensor CropPad(const torch::Tensor& full, int x0, int y0, int w, int h) {
  const int64_t H = full.size(1), W = full.size(2);
  torch::Tensor out = torch::zeros({full.size(0), h, w}, full.options());
  const int sx0 = std::max(0, x0), sy0 = std::max(0, y0);
  const int sx1 = std::min<int>(W, x0 + w), sy1 = std::min<int>(H, y0 + h);
  if (sx1 > sx0 && sy1 > sy0)
    out.index_put_(
        {torch::indexing::Slice(), torch::indexing::Slice(sy0 - y0, sy1 - y0),
         torch::indexing::Slice(sx0 - x0, sx1 - x0)},
        full.index({torch::indexing::Slice(), torch::indexing::Slice(sy0, sy1),
                    torch::indexing::Slice(sx0, sx1)}));
  return out;
}

FullTensors MakeFull(const PairData& pair) {
  FullTensors f;
  f.image_m = ImageTensor(pair.image_m);
  f.flow = MatTensor(pair.flow);
  f.epipolar = MatTensor(pair.epipolar);
  cv::Mat v;
  pair.valid.convertTo(v, CV_32F, 1.0 / 255);
  f.valid = MatTensor(v);
  f.image_n = ImageTensor(pair.image_n).unsqueeze(0);
  if (!pair.unmatched.empty()) {
    cv::Mat u;
    pair.unmatched.convertTo(u, CV_32F, 1.0 / 255);
    f.unmatched = MatTensor(u);
  }
  if (!pair.flow_o.empty()) {
    f.flow_o = MatTensor(pair.flow_o);
    f.step_o = MatTensor(pair.step_o);
    cv::Mat seen;
    pair.seen_o.convertTo(seen, CV_32F, 1.0 / 255);
    f.seen_o = MatTensor(seen);
    f.grey_o = GreyImage(ImageTensor(pair.image_o).unsqueeze(0));
  }
  return f;
}

FullTensors MakeFullWithFeatures(const StereoNets& model,
                                 const PairData& pair) {
  FullTensors f = MakeFull(pair);
  if (model.features) {
    f.feat_m = ImageFeatures(model, f.image_m);
    f.feat_n = ImageFeatures(model, f.image_n[0]).unsqueeze(0);
  }
  if (model.config.zncc_window > 0) f.grey_n = GreyImage(f.image_n);
  return f;
}

void PatchFeatures(const StereoNets& model, const FullTensors& full,
                   const torch::Tensor& y, RegionTensors* r) {
  const int R = FeatureNetImpl::kRadius;
  const int P = r->width, Q = r->height;
  r->feat_m = ImageFeatures(model, CropPad(full.image_m, r->x0 - R, r->y0 - R,
                                           P + 2 * R, Q + 2 * R))
                  .narrow(1, R, Q)
                  .narrow(2, R, P);
  const auto [qx, qy] = SamplePoints(model, *r, y);
  double reach = 0;
  for (double o : CorrelationOffsets(model.config))
    reach = std::max(reach, std::abs(o));
  const int64_t wn = full.image_n.size(3), hn = full.image_n.size(2);
  // Samples outside n read zeros: the window need not extend past n's
  // border by more than the feature net's radius.
  auto span = [&](const torch::Tensor& q, int64_t size, int* lo, int* hi) {
    const double a = q.min().item<double>() - reach,
                 b = q.max().item<double>() + reach;
    const double lo_limit = -R - 1.0, hi_limit = size + R + 1.0;
    *lo = static_cast<int>(
        std::clamp(std::floor(a) - R - 1, lo_limit, hi_limit - 4));
    *hi =
        static_cast<int>(std::clamp(std::ceil(b) + R + 2, *lo + 4.0, hi_limit));
  };
  int x0, x1, y0, y1;
  span(qx, wn, &x0, &x1);
  span(qy, hn, &y0, &y1);
  r->feat_n =
      ImageFeatures(model, CropPad(full.image_n[0], x0, y0, x1 - x0, y1 - y0))
          .unsqueeze(0);
  r->feat_n_x0 = x0;
  r->feat_n_y0 = y0;
}

RegionTensors MakeRegion(const FullTensors& full, const GlobalInputs& global,
                         const torch::Tensor& global_low_res, int x0, int y0,
                         int w, int h) {
  RegionTensors r;
  r.x0 = x0;
  r.y0 = y0;
  r.width = w;
  r.height = h;
  r.image_m = CropPad(full.image_m, x0, y0, w, h);
  r.flow = CropPad(full.flow, x0, y0, w, h);
  r.epipolar = CropPad(full.epipolar, x0, y0, w, h);
  r.valid = CropPad(full.valid, x0, y0, w, h);
  r.image_n = full.image_n;
  r.grey_n = full.grey_n;
  if (full.unmatched.defined())
    r.unmatched = CropPad(full.unmatched, x0, y0, w, h);
  if (full.flow_o.defined()) {
    r.flow_o = CropPad(full.flow_o, x0, y0, w, h);
    r.step_o = CropPad(full.step_o, x0, y0, w, h);
    r.seen_o = CropPad(full.seen_o, x0, y0, w, h);
    r.grey_o = full.grey_o;
  }
  if (global_low_res.defined())
    r.global = GlobalOverRegion(global, global_low_res, x0, y0, w, h);
  if (full.feat_m.defined()) {
    r.feat_m = CropPad(full.feat_m, x0, y0, w, h);
    r.feat_n = full.feat_n;
  }
  return r;
}

RegionTensors SliceRegion(const RegionTensors& r, int dx, int dy, int w,
                          int h) {
  using torch::indexing::Slice;
  auto s = [&](const torch::Tensor& t) {
    return t.index({Slice(), Slice(dy, dy + h), Slice(dx, dx + w)});
  };
  RegionTensors out = r;
  out.x0 = r.x0 + dx;
  out.y0 = r.y0 + dy;
  out.width = w;
  out.height = h;
  out.image_m = s(r.image_m);
  out.flow = s(r.flow);
  out.epipolar = s(r.epipolar);
  out.valid = s(r.valid);
  if (r.global.defined()) out.global = s(r.global);
  if (r.unmatched.defined()) out.unmatched = s(r.unmatched);
  if (r.flow_o.defined()) {
    out.flow_o = s(r.flow_o);
    out.step_o = s(r.step_o);
    out.seen_o = s(r.seen_o);
  }
  if (r.feat_m.defined()) out.feat_m = s(r.feat_m);
  return out;
}

// ---------------------------------------------------------------- weights

void CopyWeights(const StereoModel& from, StereoModel* to) {
  torch::NoGradGuard no_grad;
  const auto a = NetsOf(from).NamedParameters();
  const auto b = NetsOf(to).NamedParameters();
  DS_CHECK(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) b[i].second.copy_(a[i].second);
}

double WeightDistance(const StereoModel& a, const StereoModel& b,
                      bool largest) {
  torch::NoGradGuard no_grad;
  const auto pa = NetsOf(a).NamedParameters();
  const auto pb = NetsOf(b).NamedParameters();
  DS_CHECK(pa.size() == pb.size());
  double sum = 0, max = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    const torch::Tensor d = (pa[i].second - pb[i].second).abs();
    sum += d.sum().item<double>();
    max = std::max(max, d.max().item<double>());
  }
  return largest ? max : sum;
}

std::vector<double> CorrelationOffsetsPx(const StereoModelConfig& config) {
  return CorrelationOffsets(config);
}

std::vector<cv::Mat> CorrelationMaps(const StereoModel& model,
                                     const PairData& pair,
                                     const cv::Mat& residual_px) {
  const StereoNets& m = NetsOf(model);
  if (!m.features && m.config.zncc_window == 0) return {};
  DS_CHECK(residual_px.type() == CV_32F &&
           residual_px.size() == pair.valid.size());
  torch::NoGradGuard no_grad;
  const FullTensors full = MakeFullWithFeatures(m, pair);
  RegionTensors r;
  r.width = pair.valid.cols;
  r.height = pair.valid.rows;
  r.flow = full.flow;
  r.epipolar = full.epipolar;
  r.image_m = full.image_m;
  r.image_n = full.image_n;
  r.grey_n = full.grey_n;
  r.feat_m = full.feat_m;
  r.feat_n = full.feat_n;
  const torch::Tensor y = MatTensor(residual_px) / m.config.residual_scale_px;
  const auto [qx, qy] = SamplePoints(m, r, y);
  std::vector<torch::Tensor> parts;
  if (m.features) parts.push_back(Correlation(m, r, qx, qy));
  if (m.config.zncc_window > 0) parts.push_back(Zncc(m, r, qx, qy));
  const torch::Tensor c = (torch::cat(parts, 0) * full.valid).contiguous();
  std::vector<cv::Mat> out;
  for (int64_t k = 0; k < c.size(0); ++k) {
    cv::Mat map(r.height, r.width, CV_32F);
    std::memcpy(map.data, c[k].data_ptr<float>(),
                sizeof(float) * r.width * r.height);
    out.push_back(map);
  }
  return out;
}

}  // namespace diffustereo
