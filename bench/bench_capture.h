// The captures the benchmarks share: person seed 1000, 8 views at 1024^2,
// generated once into the temp directory.
#pragma once

#include <filesystem>
#include <string>

#include "diffustereo/io/capture.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"

namespace diffustereo {

inline Capture MakeBenchCapture(const std::string& name, double noise_mm,
                                double noise_deg) {
  const auto dir = std::filesystem::temp_directory_path() / name;
  if (!std::filesystem::exists(dir / "cameras.json")) {
    const BodyModel body = BodyModel::Load(DataDir() / "makehuman");
    SynthOptions options;
    options.seed = 1000;
    options.calib_noise_mm = noise_mm;
    options.calib_noise_deg = noise_deg;
    SynthesizeCapture(&body, options, dir);
  }
  return ReadCapture(dir);
}

inline const Capture& BenchCapture() {
  static const Capture capture = MakeBenchCapture("ds_bench_coarse", 0, 0);
  return capture;
}

// The same capture with cameras.json off by 2 mm / 0.1 deg per camera
// (synth --calib-noise 2,0.1).
inline const Capture& NoisyBenchCapture() {
  static const Capture capture =
      MakeBenchCapture("ds_bench_coarse_noisy", 2, 0.1);
  return capture;
}

}  // namespace diffustereo
