// Global colour levelling across chart seams (Waechter et al. 2014, Sec. 5):
// one colour offset per chart vertex, from a sparse least-squares problem
// that equalises both sides of every seam and keeps offsets smooth inside a
// chart, so exposure differences between cameras do not show.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/geometry/mesh.h"
#include "diffustereo/texture/atlas.h"
#include "diffustereo/texture/view_selection.h"

namespace diffustereo {

// A mesh vertex as it appears in one chart (seam vertices appear in several).
struct ChartVertices {
  std::vector<int> corner;  // #F * 3: id of face f's corner k at 3 f + k
  std::vector<int> vertex;  // #ids: its mesh vertex
  std::vector<int> chart;   // #ids: its chart
  int Size() const { return static_cast<int>(vertex.size()); }
};
ChartVertices MakeChartVertices(const TriangleMesh& mesh,
                                const std::vector<Chart>& charts);

struct LevelingOptions {
  // Weight of equal offsets along a chart's edges, against 1 per seam sample.
  double smoothness = 0.1;
  // Pull of every offset towards 0 (fixes the free constant of each group
  // of charts joined by seams).
  double damping = 1e-3;
  int max_samples_per_edge = 16;  // colour samples along a seam edge
  void Check() const;
};

// #ids x 3 offsets (BGR, 8-bit levels) to add to each chart's colours;
// zero for untextured patches.
Eigen::MatrixX3d LevelSeams(const TriangleMesh& mesh,
                            const FaceAdjacency& adjacency,
                            const std::vector<int>& face_chart,
                            const std::vector<Chart>& charts,
                            const ChartVertices& chart_vertices,
                            const std::vector<TextureView>& views,
                            const LevelingOptions& options);

// Bilinear BGR of an 8-bit image at pixel `px` (centres at integers),
// clamped at the border.
Eigen::Vector3d SampleBgr(const cv::Mat& image, const Eigen::Vector2d& px);

}  // namespace diffustereo
