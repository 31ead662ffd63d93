#include "diffustereo/geometry/point_grid.h"

#include <cmath>
#include <limits>

#include "diffustereo/util/error.h"

namespace diffustereo {

int64_t PointGrid::Key(int64_t i, int64_t j, int64_t k) const {
  const int64_t o = 1 << 20;
  return ((i + o) << 42) | ((j + o) << 21) | (k + o);
}

PointGrid::PointGrid(const MatrixX3dR& points, double cell_m)
    : points_(points), cell_(cell_m) {
  DS_CHECK(cell_m > 0);
  for (int p = 0; p < points_.rows(); ++p) {
    const Eigen::Vector3d q = points_.row(p).transpose() / cell_;
    cells_[Key(static_cast<int64_t>(std::floor(q.x())),
               static_cast<int64_t>(std::floor(q.y())),
               static_cast<int64_t>(std::floor(q.z())))]
        .push_back(p);
  }
}

int PointGrid::Nearest(const Eigen::Vector3d& query, double radius_m,
                       const std::function<bool(int)>& accept) const {
  const Eigen::Vector3d lo = (query.array() - radius_m) / cell_;
  const Eigen::Vector3d hi = (query.array() + radius_m) / cell_;
  double best = radius_m * radius_m;
  int best_index = -1;
  for (int64_t i = std::floor(lo.x()); i <= std::floor(hi.x()); ++i)
    for (int64_t j = std::floor(lo.y()); j <= std::floor(hi.y()); ++j)
      for (int64_t k = std::floor(lo.z()); k <= std::floor(hi.z()); ++k) {
        const auto it = cells_.find(Key(i, j, k));
        if (it == cells_.end()) continue;
        for (int p : it->second) {
          const double d2 = (points_.row(p).transpose() - query).squaredNorm();
          if (d2 <= best && (!accept || accept(p))) {
            best = d2;
            best_index = p;
          }
        }
      }
  return best_index;
}

bool PointGrid::AnyWithin(const Eigen::Vector3d& query, double radius_m) const {
  return Nearest(query, radius_m) >= 0;
}

}  // namespace diffustereo
