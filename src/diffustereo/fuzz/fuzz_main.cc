// libFuzzer entry point; DS_FUZZ_TARGET names the function (CMake sets it).
#include "diffustereo/fuzz/fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  diffustereo::DS_FUZZ_TARGET(data, size);
  return 0;
}
