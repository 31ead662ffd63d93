#include "diffustereo/stereo/model_file.h"

#include <fmt/format.h>

#include <cstring>
#include <limits>

#include "diffustereo/util/error.h"

namespace diffustereo {

void StereoModelConfig::Check() const {
  if (method != "diffusion" && method != "nodiff" && method != "costnet")
    Fail("model: method must be 'diffusion', 'nodiff' or 'costnet', got '{}'",
         method);
  if (IsCostNet()) {
    if (zncc_window == 0 || feature_channels != 0)
      Fail("model: a costnet needs zncc_window > 0 and no feature_channels");
    if (cost_radius < 1 || cost_radius > 64)
      Fail("model: cost_radius {} out of range 1..64", cost_radius);
    if (!(cost_step_px > 0 && cost_step_px <= 4))
      Fail("model: cost_step_px {} out of range (0, 4]", cost_step_px);
    if (cost_views != 1 && cost_views != 2)
      Fail("model: cost_views must be 1 or 2, got {}", cost_views);
  }
  if (base_channels < 2 || base_channels > 256)
    Fail("model: base_channels {} out of range", base_channels);
  if (levels < 1 || levels > 6) Fail("model: levels {} out of range", levels);
  if (global_channels < 1 || global_channels > 64)
    Fail("model: global_channels {} out of range", global_channels);
  if (global_size < 16 || global_size > 1024 ||
      global_size % (1 << (levels - 1)) != 0)
    Fail("model: global_size {} must be in 16..1024 and a multiple of {}",
         global_size, 1 << (levels - 1));
  if (time_dim < 2 || time_dim > 1024 || time_dim % 2)
    Fail("model: time_dim {} must be even and in 2..1024", time_dim);
  if (T < 1 || T > 1000) Fail("model: T {} out of range", T);
  if (!(residual_scale_px > 0) || !(max_residual_px > 0))
    Fail("model: residual scale and range must be positive");
  if (feature_channels < 0 || feature_channels > 128)
    Fail("model: feature_channels {} out of range", feature_channels);
  if (zncc_window != 0 &&
      (zncc_window < 3 || zncc_window > 15 || zncc_window % 2 == 0))
    Fail("model: zncc_window {} must be 0 or odd in 3..15", zncc_window);
  if (!IsCostNet() && (feature_channels > 0 || zncc_window > 0)) {
    if (corr_radius < 0 || corr_radius > 16)
      Fail("model: corr_radius {} out of range", corr_radius);
    if (corr_spacings_px.empty() || corr_spacings_px.size() > 8)
      Fail("model: 1..8 correlation spacings expected");
    for (double s : corr_spacings_px)
      if (!(s > 0 && s < 100))
        Fail("model: correlation spacing {} px out of range", s);
  }
}

nlohmann::json StereoModelConfig::ToJson() const {
  return {{"method", method},
          {"base_channels", base_channels},
          {"levels", levels},
          {"global_channels", global_channels},
          {"global_size", global_size},
          {"time_dim", time_dim},
          {"T", T},
          {"schedule", "quadratic"},
          {"residual_scale_px", residual_scale_px},
          {"max_residual_px", max_residual_px},
          {"feature_channels", feature_channels},
          {"corr_radius", corr_radius},
          {"corr_spacings_px", corr_spacings_px},
          {"zncc_window", zncc_window},
          {"cost_radius", cost_radius},
          {"cost_step_px", cost_step_px},
          {"cost_views", cost_views},
          {"trained_on", trained_on},
          {"train_steps", train_steps}};
}

StereoModelConfig StereoModelConfig::FromJson(const nlohmann::json& j,
                                              const std::string& what) {
  StereoModelConfig c;
  try {
    c.method = j.at("method").get<std::string>();
    c.base_channels = j.at("base_channels").get<int>();
    c.levels = j.at("levels").get<int>();
    c.global_channels = j.at("global_channels").get<int>();
    c.global_size = j.at("global_size").get<int>();
    c.time_dim = j.at("time_dim").get<int>();
    c.T = j.at("T").get<int>();
    if (j.at("schedule").get<std::string>() != "quadratic")
      Fail("{}: unknown schedule '{}'", what, j.at("schedule").dump());
    c.residual_scale_px = j.at("residual_scale_px").get<double>();
    c.max_residual_px = j.at("max_residual_px").get<double>();
    // Absent in the first model files: no matching evidence.
    c.feature_channels = j.value("feature_channels", 0);
    c.corr_radius = j.value("corr_radius", 3);
    if (j.contains("corr_spacings_px"))
      c.corr_spacings_px = j.at("corr_spacings_px").get<std::vector<double>>();
    c.zncc_window = j.value("zncc_window", 0);
    c.cost_radius = j.value("cost_radius", 24);
    c.cost_step_px = j.value("cost_step_px", 0.5);
    c.cost_views = j.value("cost_views", 1);
    c.trained_on = j.value("trained_on", nlohmann::json::object());
    c.train_steps = j.value("train_steps", int64_t{0});
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: model header is missing a field or has a wrong type ({})", what,
         e.what());
  }
  try {
    c.Check();
  } catch (const Error& e) {
    Fail("{}: {}", what, e.what());
  }
  return c;
}

namespace {

constexpr char kMagic[8] = {'D', 'S', 'T', 'E', 'R', 'E', 'O', '\0'};
constexpr uint32_t kFormatVersion = 1;
constexpr size_t kPrefixBytes = 20;  // magic, version, header length

uint64_t Fnv1a(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

std::string SerializeModelFile(const StereoModelConfig& config,
                               int64_t num_parameters,
                               const std::vector<ModelFileTensor>& tensors,
                               const std::string& payload) {
  nlohmann::json list = nlohmann::json::array();
  for (const ModelFileTensor& t : tensors)
    list.push_back({{"name", t.name}, {"shape", t.shape}});
  nlohmann::json header;
  header["format_version"] = kFormatVersion;
  header["config"] = config.ToJson();
  header["parameters"] = num_parameters;
  header["tensors"] = list;
  header["payload_bytes"] = payload.size();
  header["checksum_fnv1a64"] =
      fmt::format("{:016x}", Fnv1a(payload.data(), payload.size()));
  const std::string text = header.dump();
  std::string bytes(kMagic, 8);
  const uint32_t version = kFormatVersion;
  const uint64_t length = text.size();
  bytes.append(reinterpret_cast<const char*>(&version), 4);
  bytes.append(reinterpret_cast<const char*>(&length), 8);
  bytes += text;
  bytes += payload;
  return bytes;
}

ModelFile ParseModelFile(const std::string& bytes, const std::string& what) {
  if (bytes.size() < kPrefixBytes || std::memcmp(bytes.data(), kMagic, 8) != 0)
    Fail("{}: not a diffustereo model file (bad magic)", what);
  uint32_t version;
  uint64_t length;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&length, bytes.data() + 12, 8);
  if (version != kFormatVersion)
    Fail("{}: model format version {} is not supported (this build reads {})",
         what, version, kFormatVersion);
  if (length > bytes.size() - kPrefixBytes)
    Fail("{}: truncated model header", what);
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(bytes.substr(kPrefixBytes, length));
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: model header is not valid JSON ({})", what, e.what());
  }
  if (!header.is_object() || !header.contains("config") ||
      !header.contains("tensors") || !header["tensors"].is_array())
    Fail("{}: model header lacks 'config' or 'tensors'", what);
  ModelFile file;
  file.config = StereoModelConfig::FromJson(header["config"], what);
  file.payload_offset = kPrefixBytes + length;
  const size_t payload_bytes = bytes.size() - file.payload_offset;
  // Sizes are checked against the bytes present before anything is
  // allocated from them.
  const auto& stated = header.contains("payload_bytes")
                           ? header["payload_bytes"]
                           : nlohmann::json();
  if (!stated.is_number_unsigned() || stated.get<uint64_t>() != payload_bytes)
    Fail("{}: model weights are {} bytes, the header says {} (truncated file?)",
         what, payload_bytes, stated.dump());
  const std::string checksum = fmt::format(
      "{:016x}", Fnv1a(bytes.data() + file.payload_offset, payload_bytes));
  const auto& stated_sum = header.contains("checksum_fnv1a64")
                               ? header["checksum_fnv1a64"]
                               : nlohmann::json();
  if (!stated_sum.is_string() || stated_sum.get<std::string>() != checksum)
    Fail("{}: model weights fail their checksum (corrupt file)", what);
  uint64_t floats = 0;
  const uint64_t max_floats = payload_bytes / sizeof(float);
  for (size_t i = 0; i < header["tensors"].size(); ++i) {
    const auto& entry = header["tensors"][i];
    ModelFileTensor t;
    if (!entry.is_object() || !entry.contains("name") ||
        !entry["name"].is_string() || !entry.contains("shape") ||
        !entry["shape"].is_array() || entry["shape"].size() > 8)
      Fail("{}: tensor #{} has no valid name and shape", what, i);
    t.name = entry["name"].get<std::string>();
    uint64_t numel = 1;
    for (const auto& d : entry["shape"]) {
      if (!d.is_number_unsigned() || d.get<uint64_t>() > max_floats)
        Fail("{}: tensor #{} '{}' has a bad dimension {}", what, i, t.name,
             d.dump());
      const uint64_t n = d.get<uint64_t>();
      numel =
          n == 0 ? 0 : (numel > max_floats / n ? max_floats + 1 : numel * n);
      t.shape.push_back(static_cast<int64_t>(n));
    }
    if (numel > max_floats - floats)
      Fail("{}: the tensors need more than the {} bytes of weights", what,
           payload_bytes);
    floats += numel;
    t.numel = static_cast<int64_t>(numel);
    file.tensors.push_back(std::move(t));
  }
  if (floats * sizeof(float) != payload_bytes)
    Fail("{}: the tensors need {} bytes, the file has {}", what,
         floats * sizeof(float), payload_bytes);
  return file;
}

}  // namespace diffustereo
