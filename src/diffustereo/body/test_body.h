// The bundled MakeHuman body for the tests (linked into tests only, as
// ds_body_testing).
#pragma once

#include "diffustereo/body/body_model.h"

namespace diffustereo {

// data/makehuman of the source tree, loaded once per process.
const BodyModel& BundledBody();

}  // namespace diffustereo
