// Nearest-neighbour queries over a fixed point set on a uniform hash grid:
// radius-bounded searches, fast when the radius is about the cell size.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <unordered_map>
#include <vector>

#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

class PointGrid {
 public:
  // `points` (#P x 3) are copied; `cell_m` > 0.
  PointGrid(const MatrixX3dR& points, double cell_m);

  // Index of the nearest point within `radius_m` of `query` for which
  // `accept(index)` holds (all when empty), or -1. Thread-safe.
  int Nearest(const Eigen::Vector3d& query, double radius_m,
              const std::function<bool(int)>& accept = {}) const;
  // Whether any point lies within `radius_m` of `query`.
  bool AnyWithin(const Eigen::Vector3d& query, double radius_m) const;

  const MatrixX3dR& points() const { return points_; }

 private:
  int64_t Key(int64_t i, int64_t j, int64_t k) const;
  MatrixX3dR points_;
  double cell_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace diffustereo
