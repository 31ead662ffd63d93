// Quadric edge-collapse decimation (Garland & Heckbert, through Open3D's
// SimplifyQuadricDecimation) before texturing: an artist wants 50-200 k
// faces, not the 400 k of a fused mesh.
#pragma once

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// The mesh reduced to about `target_faces` faces (vertex colours kept,
// interpolated; UVs, normals and texture dropped); unchanged when it has no
// more faces than that. Throws Error if target_faces < 4.
TriangleMesh DecimateMesh(const TriangleMesh& mesh, int target_faces);

}  // namespace diffustereo
