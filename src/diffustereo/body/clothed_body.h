// The clothed body: a fitted body pushed out along its normals to the
// surface the cameras saw, and smoothly (Laplacian) into what they did not
// see (IP-Net's SMPL+D idea): the prior for the unseen parts of a person.
#pragma once

#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

struct ClothedBodyOptions {
  int subdivisions = 1;         // Loop levels of the body before offsetting
  double search_m = 0.05;       // a point offsets its nearest body vertex
  double min_offset_m = -0.01;  // clamp of the offsets (into the body)
  double max_offset_m = 0.06;   // (out: loose cloth, hair)
  double smoothness = 2.0;      // Laplacian weight against the observed offsets
  void Check() const;
};

struct ClothedBody {
  TriangleMesh mesh;           // world frame, metres; vertex_normals filled
  std::vector<char> observed;  // #V: the offset came from points there
};

// `body`: the fitted body's faces (unreferenced vertices allowed). `points`
// and `normals` (#P x 3, normals towards the camera that saw them): the
// observed surface.
ClothedBody MakeClothedBody(const TriangleMesh& body, const MatrixX3dR& points,
                            const MatrixX3dR& normals,
                            const ClothedBodyOptions& options = {});

}  // namespace diffustereo
