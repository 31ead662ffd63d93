#include "diffustereo/fusion/components.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <numeric>

#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

std::vector<int> ComponentLabels(const TriangleMesh& mesh, int* count) {
  std::vector<int> parent(mesh.NumVertices());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 1; k < 3; ++k) {
      const int a = find(mesh.faces(f, 0)), b = find(mesh.faces(f, k));
      if (a != b) parent[a] = b;
    }
  std::vector<int> label(mesh.NumVertices(), -1), root_label(parent.size(), -1);
  int n = 0;
  for (int v = 0; v < mesh.NumVertices(); ++v) {
    int& l = root_label[find(v)];
    if (l < 0) l = n++;
    label[v] = l;
  }
  if (count) *count = n;
  return label;
}

TriangleMesh KeepComponents(const TriangleMesh& mesh,
                            const std::vector<int>& label,
                            const std::vector<char>& keep_component) {
  TriangleMesh out = mesh;
  int kept = 0;
  for (int f = 0; f < mesh.NumFaces(); ++f)
    if (keep_component[label[mesh.faces(f, 0)]])
      out.faces.row(kept++) = mesh.faces.row(f);
  out.faces.conservativeResize(kept, 3);
  return RemoveUnreferencedVertices(out);
}

TriangleMesh RemoveHiddenAndStrayComponents(const TriangleMesh& mesh,
                                            double stray_share,
                                            double stray_distance_m,
                                            HiddenComponentStats* stats) {
  HiddenComponentStats st;
  int n = 0;
  const std::vector<int> label = ComponentLabels(mesh, &n);
  if (n <= 1) {
    if (stats) *stats = st;
    return mesh;
  }
  // Area and signed volume (divergence theorem) of each component.
  std::vector<double> area(n, 0), volume(n, 0);
  std::vector<std::vector<int>> faces_of(n);
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).transpose();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).transpose();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).transpose();
    const int l = label[mesh.faces(f, 0)];
    area[l] += 0.5 * (b - a).cross(c - a).norm();
    volume[l] += a.dot(b.cross(c)) / 6.0;
    faces_of[l].push_back(f);
  }
  const int largest = static_cast<int>(
      std::max_element(area.begin(), area.end()) - area.begin());
  TriangleMesh main_part;
  main_part.vertices = mesh.vertices;
  main_part.faces.resize(static_cast<int>(faces_of[largest].size()), 3);
  for (size_t i = 0; i < faces_of[largest].size(); ++i)
    main_part.faces.row(static_cast<int>(i)) =
        mesh.faces.row(faces_of[largest][i]);
  main_part = RemoveUnreferencedVertices(main_part);
  const RayCaster caster(main_part);
  const MatrixX3dR normals = main_part.FaceNormals();
  std::vector<char> keep(n, 1);
  for (int l = 0; l < n; ++l) {
    if (l == largest || faces_of[l].empty()) continue;
    if (volume[l] <= 0) {
      keep[l] = 0;
      ++st.voids;
    } else {
      // Inside or outside the largest, by the side of the closest point
      // that most of its vertices are on; and how near it comes.
      const std::vector<int>& fl = faces_of[l];
      int inside = 0, tested = 0;
      double nearest_m = 1e30;
      for (size_t i = 0; i < fl.size(); ++i) {
        const Eigen::Vector3d p =
            mesh.vertices.row(mesh.faces(fl[i], 0)).transpose();
        const RayCaster::ClosestPoint c = caster.Closest(p);
        if (c.primitive_id < 0) continue;
        nearest_m = std::min(nearest_m, c.distance_m);
        ++tested;
        if ((p - c.point_in_world).dot(normals.row(c.primitive_id)) < 0)
          ++inside;
      }
      if (tested > 0 && 2 * inside > tested) {
        keep[l] = 0;
        ++st.enclosed;
      } else if (area[l] < stray_share * area[largest] &&
                 nearest_m > stray_distance_m) {
        keep[l] = 0;
        ++st.strays;
      }
    }
    if (!keep[l]) st.removed_area_m2 += area[l];
  }
  if (stats) *stats = st;
  return KeepComponents(mesh, label, keep);
}

}  // namespace diffustereo
