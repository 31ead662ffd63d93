#include "diffustereo/io/npy.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// A .npy file built by hand: magic, version, header length (2 bytes for
// version 1, 4 for 2 and 3), header, data.
std::string NpyBytes(int major, const std::string& dict,
                     const std::string& data) {
  std::string header = dict;
  const size_t prefix = major == 1 ? 10 : 12;
  const size_t total = prefix + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::string out("\x93NUMPY", 6);
  out += static_cast<char>(major);
  out += '\0';
  const uint32_t len = static_cast<uint32_t>(header.size());
  for (size_t i = 0; i < prefix - 8; ++i)
    out += static_cast<char>((len >> (8 * i)) & 0xff);
  return out + header + data;
}

std::string Doubles(const std::vector<double>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()),
                     values.size() * sizeof(double));
}

class NpyShapeTest : public ::testing::TestWithParam<std::vector<size_t>> {};

TEST_P(NpyShapeTest, Float64RoundTrip) {
  const std::vector<size_t> shape = GetParam();
  size_t count = 1;
  for (size_t d : shape) count *= d;
  std::vector<double> values(count);
  for (size_t i = 0; i < count; ++i)
    values[i] = std::sin(0.37 * i) * 1e3 + 1.0 / (i + 3);
  const fs::path path = TestDir() / "a.npy";
  WriteNpyFloat64(path, values.data(), shape);
  const NpyArray array = ReadNpy(path);
  EXPECT_EQ(array.shape, shape);
  EXPECT_FALSE(array.was_float32);
  EXPECT_EQ(array.data, values);  // bit-exact
}

TEST_P(NpyShapeTest, Float32RoundTrip) {
  const std::vector<size_t> shape = GetParam();
  size_t count = 1;
  for (size_t d : shape) count *= d;
  std::vector<float> values(count);
  for (size_t i = 0; i < count; ++i)
    values[i] = static_cast<float>(std::cos(0.11 * i) * 7.5);
  const fs::path path = TestDir() / "a.npy";
  WriteNpyFloat32(path, values.data(), shape);
  const std::string bytes = ReadFile(path);
  // Header padded so that the data starts 64-byte aligned (NumPy's rule).
  EXPECT_EQ((bytes.size() - count * 4) % 64, 0u);
  const NpyArray array = ReadNpy(path);
  EXPECT_EQ(array.shape, shape);
  EXPECT_TRUE(array.was_float32);
  ASSERT_EQ(array.data.size(), count);
  for (size_t i = 0; i < count; ++i)
    EXPECT_EQ(array.data[i], static_cast<double>(values[i]));
}

INSTANTIATE_TEST_SUITE_P(Npy, NpyShapeTest,
                         ::testing::Values(std::vector<size_t>{3, 3},
                                           std::vector<size_t>{3, 4},
                                           std::vector<size_t>{2, 5, 7}));

TEST(Npy, Version2HeaderParsed) {
  const std::vector<double> values = {1, 2, 3, 4, 5, 6};
  const std::string bytes =
      NpyBytes(2, "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }",
               Doubles(values));
  const NpyArray array = ParseNpy(bytes, "v2.npy");
  EXPECT_EQ(array.shape, (std::vector<size_t>{2, 3}));
  EXPECT_EQ(array.data, values);
}

TEST(Npy, Version1HandBuiltAndOneDimensional) {
  const std::vector<double> values = {-1.5, 2.25, 1e-300};
  const NpyArray array = ParseNpy(
      NpyBytes(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }",
               Doubles(values)),
      "v1.npy");
  EXPECT_EQ(array.shape, (std::vector<size_t>{3}));
  EXPECT_EQ(array.data, values);
}

TEST(Npy, FortranOrderRefused) {
  const std::string message = ErrorOf([] {
    ParseNpy(NpyBytes(1,
                      "{'descr': '<f8', 'fortran_order': True, 'shape': (2, "
                      "2), }",
                      Doubles({1, 2, 3, 4})),
             "fortran.npy");
  });
  EXPECT_NE(message.find("fortran.npy"), std::string::npos) << message;
  EXPECT_NE(message.find("Fortran"), std::string::npos) << message;
}

TEST(Npy, IntegerDtypeRefused) {
  const std::string message = ErrorOf([] {
    ParseNpy(NpyBytes(1,
                      "{'descr': '<i4', 'fortran_order': False, 'shape': (2,), "
                      "}",
                      std::string(8, '\0')),
             "int.npy");
  });
  EXPECT_NE(message.find("int.npy"), std::string::npos) << message;
  EXPECT_NE(message.find("<i4"), std::string::npos) << message;
}

TEST(Npy, BigEndianRefused) {
  const std::string message = ErrorOf([] {
    ParseNpy(NpyBytes(1,
                      "{'descr': '>f8', 'fortran_order': False, 'shape': (1,), "
                      "}",
                      std::string(8, '\0')),
             "big.npy");
  });
  EXPECT_NE(message.find("big.npy"), std::string::npos) << message;
  EXPECT_NE(message.find("big-endian"), std::string::npos) << message;
}

TEST(Npy, TruncatedDataNamesFile) {
  const fs::path path = TestDir() / "truncated.npy";
  const std::vector<double> values(12, 1.0);
  WriteNpyFloat64(path, values.data(), {3, 4});
  std::string bytes = ReadFile(path);
  bytes.resize(bytes.size() - 5);
  WriteFileAtomic(path, bytes);
  const std::string message = ErrorOf([&] { ReadNpy(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("truncated"), std::string::npos) << message;
}

TEST(Npy, TruncatedHeaderRefused) {
  std::string bytes =
      NpyBytes(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (1,), }",
               Doubles({1}));
  bytes.resize(30);
  EXPECT_THROW(ParseNpy(bytes, "short.npy"), Error);
  EXPECT_THROW(ParseNpy(std::string("\x93NUMPY\x02", 7), "tiny.npy"), Error);
}

TEST(Npy, BadMagicRefused) {
  const fs::path path = TestDir() / "bad.npy";
  std::string bytes =
      NpyBytes(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (1,), }",
               Doubles({1}));
  bytes[1] = 'X';
  WriteFileAtomic(path, bytes);
  const std::string message = ErrorOf([&] { ReadNpy(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("magic"), std::string::npos) << message;
}

TEST(Npy, MissingFileNamesPath) {
  const fs::path path = TestDir() / "absent.npy";
  const std::string message = ErrorOf([&] { ReadNpy(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
}

}  // namespace
}  // namespace diffustereo
