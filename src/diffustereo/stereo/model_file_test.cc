#include "diffustereo/stereo/model_file.h"

#include <gtest/gtest.h>

#include <cstring>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

std::string Small(const std::vector<ModelFileTensor>& tensors,
                  size_t payload_floats) {
  std::string payload(payload_floats * sizeof(float), '\0');
  for (size_t i = 0; i < payload_floats; ++i) {
    const float v = 0.5f * static_cast<float>(i);
    std::memcpy(&payload[i * sizeof(float)], &v, sizeof(float));
  }
  return SerializeModelFile(StereoModelConfig(), 6, tensors, payload);
}

std::string Refusal(const std::string& bytes) {
  try {
    ParseModelFile(bytes, "m.dsm");
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("m.dsm: ", 0), 0u) << e.what();
    return e.what();
  }
  return "";
}

TEST(ModelFile, RoundTripsTheTensorList) {
  const std::string bytes = Small({{"a", {2, 2}, 4}, {"b", {2}, 2}}, 6);
  const ModelFile file = ParseModelFile(bytes, "m.dsm");
  ASSERT_EQ(file.tensors.size(), 2u);
  EXPECT_EQ(file.tensors[0].name, "a");
  EXPECT_EQ(file.tensors[0].numel, 4);
  EXPECT_EQ(file.tensors[1].shape, std::vector<int64_t>({2}));
  EXPECT_EQ(file.payload_offset + 6 * sizeof(float), bytes.size());
  EXPECT_EQ(file.config.base_channels, StereoModelConfig().base_channels);
}

TEST(ModelFile, RefusesTruncationCorruptionAndLyingShapes) {
  const std::string bytes = Small({{"a", {2, 2}, 4}, {"b", {2}, 2}}, 6);
  EXPECT_NE(Refusal(bytes.substr(0, 10)).find("bad magic"), std::string::npos);
  EXPECT_NE(Refusal(bytes.substr(0, 40)).find("truncated"), std::string::npos);
  EXPECT_NE(Refusal(bytes.substr(0, bytes.size() - 4)).find("truncated"),
            std::string::npos);
  std::string corrupt = bytes;
  corrupt.back() ^= 0x40;
  EXPECT_NE(Refusal(corrupt).find("checksum"), std::string::npos);
  // Shapes that need more floats than the file holds, or overflow.
  EXPECT_NE(Refusal(Small({{"a", {5}, 5}}, 4)).find("bad dimension 5"),
            std::string::npos);
  EXPECT_NE(Refusal(Small({{"a", {3, 2}, 6}}, 4)).find("more than"),
            std::string::npos);
  EXPECT_NE(Refusal(Small({{"a", {2, 2}, 4}, {"b", {1}, 1}}, 4)).find("more"),
            std::string::npos);
  EXPECT_NE(Refusal(Small({{"a", {2}, 2}}, 4)).find("need 8 bytes"),
            std::string::npos);
  // A config a later Create would choke on (huge time embedding).
  StereoModelConfig config;
  config.time_dim = 1 << 30;
  EXPECT_THROW(config.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
