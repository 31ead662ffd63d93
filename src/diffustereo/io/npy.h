// NumPy .npy files: float32 / float64, C order, little-endian (format 1.0,
// 2.0, 3.0). Anything else is refused with a clear error.
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

namespace diffustereo {

struct NpyArray {
  std::vector<size_t> shape;
  std::vector<double> data;  // row-major (C order), converted to double
  bool was_float32 = false;
};

NpyArray ReadNpy(const std::filesystem::path& path);
// Parses bytes; `what` names the source in errors.
NpyArray ParseNpy(const std::string& bytes, const std::string& what);

// Atomic writers (format 1.0, C order, little-endian).
void WriteNpyFloat64(const std::filesystem::path& path, const double* data,
                     const std::vector<size_t>& shape);
void WriteNpyFloat32(const std::filesystem::path& path, const float* data,
                     const std::vector<size_t>& shape);

}  // namespace diffustereo
