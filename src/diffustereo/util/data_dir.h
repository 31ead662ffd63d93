// Where the bundled data (body model, trained models) lives.
#pragma once

#include <filesystem>

namespace diffustereo {

// $DIFFUSTEREO_DATA if set, else the source tree's data/ (compiled in).
// Throws Error if the directory does not exist.
std::filesystem::path DataDir();

// The bundled trained models: $DIFFUSTEREO_MODELS if set, else the source
// tree's models/. May not exist (no model trained yet).
std::filesystem::path ModelsDir();

}  // namespace diffustereo
