// The capture the benchmarks share: person seed 1000, 8 views at 1024^2,
// generated once into the temp directory.
#pragma once

#include <filesystem>

#include "diffustereo/io/capture.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"

namespace diffustereo {

inline const Capture& BenchCapture() {
  static const Capture capture = [] {
    const auto dir = std::filesystem::temp_directory_path() / "ds_bench_coarse";
    if (!std::filesystem::exists(dir / "cameras.json")) {
      const BodyModel body = BodyModel::Load(DataDir() / "makehuman");
      SynthOptions options;
      options.seed = 1000;
      SynthesizeCapture(&body, options, dir);
    }
    return ReadCapture(dir);
  }();
  return capture;
}

}  // namespace diffustereo
