#pragma once

#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// Connected components of `mesh` (vertices joined by faces): one label per
// vertex (#V), in 0..*count-1.
std::vector<int> ComponentLabels(const TriangleMesh& mesh, int* count);

// The faces of the components l with keep_component[l] (labels as above),
// without the vertices no kept face uses.
TriangleMesh KeepComponents(const TriangleMesh& mesh,
                            const std::vector<int>& label,
                            const std::vector<char>& keep_component);

struct HiddenComponentStats {
  int voids = 0;     // inside-out shells (negative signed volume)
  int enclosed = 0;  // outward shells inside the largest component
  int strays = 0;    // small shells away from the largest component
  double removed_area_m2 = 0;
};

// Keeps the surface a camera could see: removes the components of a closed,
// outward-oriented `mesh` that are voids (negative signed volume) or lie
// inside its largest component (no view can ever see them), and those with
// less than `stray_share` of the largest one's area that lie further than
// `stray_distance_m` from it (outlier matches or phantom hull volume meshed
// on their own). Components are removed whole.
TriangleMesh RemoveHiddenAndStrayComponents(
    const TriangleMesh& mesh, double stray_share, double stray_distance_m,
    HiddenComponentStats* stats = nullptr);

}  // namespace diffustereo
