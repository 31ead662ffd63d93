// Fuzz targets: one per parser of user files. Each takes arbitrary bytes,
// returns true if the parser accepted them and false if it refused them with
// an Error; anything else (a crash, another exception, a result that breaks
// its own invariants) is a bug. libFuzzer drives them (fuzz_main.cc, built
// with -DDIFFUSTEREO_FUZZ=ON); fuzz_targets_test replays the seed corpus and
// every input a fuzzer once crashed on.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace diffustereo {

// Multi-file formats take their files from one input, split at this line.
inline constexpr char kFuzzFileSeparator[] = "\n=====\n";

bool FuzzCamerasJson(const uint8_t* data, size_t size);
bool FuzzColmapText(const uint8_t* data, size_t size);  // cameras | images
bool FuzzNpy(const uint8_t* data, size_t size);
bool FuzzPly(const uint8_t* data, size_t size);
bool FuzzObj(const uint8_t* data, size_t size);  // .obj | .mtl
bool FuzzModelFile(const uint8_t* data, size_t size);

struct FuzzTarget {
  const char* name;  // also the corpus directory name
  bool (*run)(const uint8_t* data, size_t size);
};
const std::vector<FuzzTarget>& FuzzTargets();

}  // namespace diffustereo
