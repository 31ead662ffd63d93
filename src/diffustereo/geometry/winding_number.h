// Generalized winding number of a triangle mesh (Jacobson et al. 2013): the
// signed solid angle the surface subtends at a point, over 4 pi. 1 inside a
// closed mesh, 0 outside, 1/2 on it, k inside k nested shells; it degrades
// gracefully on open meshes, which is why a body model with holes (eyes,
// mouth) can use it to find where one part passes through another.
#pragma once

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// Winding numbers of `points` (#P x 3) with respect to `mesh` (#P).
// Exact, O(#P * #F): for a few thousand points on meshes of tens of
// thousands of faces. `num_threads` as NumThreads.
Eigen::VectorXd WindingNumbers(const TriangleMesh& mesh,
                               const MatrixX3dR& points, int num_threads = 0);

}  // namespace diffustereo
