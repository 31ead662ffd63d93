// Points sampled uniformly on a mesh's surface (evaluation, completion).
#pragma once

#include <cstdint>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// #samples x 3 points, uniform by area, the same for the same seed on every
// machine. The mesh must have a face of positive area.
MatrixX3dR SampleSurface(const TriangleMesh& mesh, int samples, uint64_t seed);

}  // namespace diffustereo
