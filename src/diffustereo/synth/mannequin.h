// A person that is not the body model: an artist's mannequin of rounded
// cones on its own skeleton and proportions, posed at random, in a
// patterned two-piece suit. It checks that what fits the MakeHuman body
// (the body prior) degrades gracefully on a shape it was not built from.
#pragma once

#include <cstdint>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct MannequinOptions {
  double height_m = 1.75;  // standing height before posing
  double voxel_m = 0.005;  // isosurface grid spacing
  bool skirt = false;      // a flared skirt from the waist to the knees
  void Check() const;
};

// World frame, metres, y up, feet on y = 0, facing +z before a random
// heading. Vertex colours (the suit's pattern) and normals filled; a closed
// 2-manifold.
TriangleMesh MakeMannequin(uint64_t seed, const MannequinOptions& options = {});

}  // namespace diffustereo
