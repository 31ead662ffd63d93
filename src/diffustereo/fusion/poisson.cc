// The fusion's only file that includes Open3D (its headers are heavy;
// open3d_mesh.h converts back).
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/utility/Logging.h>

#include "diffustereo/fusion/fusion.h"
#include "diffustereo/fusion/open3d_mesh.h"
#include "diffustereo/util/error.h"

namespace diffustereo {

TriangleMesh PoissonSurface(const OrientedPoints& in, int depth, double scale,
                            double voxel_m) {
  if (in.Size() < 100) Fail("fusion: only {} points to mesh", in.Size());
  auto cloud_ptr = std::make_shared<open3d::geometry::PointCloud>();
  open3d::geometry::PointCloud& cloud = *cloud_ptr;
  cloud.points_.resize(in.Size());
  cloud.normals_.resize(in.Size());
  const bool colors = in.colors.rows() == in.points.rows();
  if (colors) cloud.colors_.resize(in.Size());
  for (int i = 0; i < in.Size(); ++i) {
    cloud.points_[i] = in.points.row(i).transpose();
    cloud.normals_[i] = in.normals.row(i).transpose();
    if (colors) cloud.colors_[i] = in.colors.row(i).transpose();
  }
  if (voxel_m > 0) {
    // Averages points, normals and colours per voxel.
    cloud_ptr = cloud.VoxelDownSample(voxel_m);
    cloud_ptr->NormalizeNormals();
  }
  // PoissonRecon's own warnings ("bad average roots") are not actionable.
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);
  // One thread: Open3D 0.16's multi-threaded Poisson crashes now and then
  // in its point splatting (a data race; Open3D issue #6828, PoissonRecon
  // #142). Seen here once in about 60 coarse runs.
  auto [mesh, densities] =
      open3d::geometry::TriangleMesh::CreateFromPointCloudPoisson(
          *cloud_ptr, static_cast<size_t>(depth), 0.0f,
          static_cast<float>(scale), false, /*n_threads=*/1);
  if (!mesh || mesh->triangles_.empty())
    Fail("fusion: Poisson produced no surface");
  return FromOpen3d(*mesh);
}

}  // namespace diffustereo
