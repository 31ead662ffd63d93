#include "diffustereo/util/data_dir.h"

#include <cstdlib>

#include "diffustereo/util/error.h"

namespace diffustereo {

std::filesystem::path DataDir() {
  const char* env = std::getenv("DIFFUSTEREO_DATA");
  const std::filesystem::path dir = env && *env ? env : DIFFUSTEREO_DATA_DIR;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    Fail("{}: data directory not found (set DIFFUSTEREO_DATA)", dir.string());
  return dir;
}

std::filesystem::path ModelsDir() {
  const char* env = std::getenv("DIFFUSTEREO_MODELS");
  return env && *env ? std::filesystem::path(env)
                     : std::filesystem::path(DIFFUSTEREO_MODELS_DIR);
}

}  // namespace diffustereo
