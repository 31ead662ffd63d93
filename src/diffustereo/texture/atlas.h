// Charts (connected faces painted by one view) and their packing into one
// texture atlas. A chart's texture is its bounding box in the view's image,
// scaled by the atlas' texel density and padded by a few texels.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/texture/view_selection.h"

namespace diffustereo {

struct Chart {
  int view = -1;           // -1: a patch of untextured faces (one colour)
  std::vector<int> faces;  // face ids
  // Bounding box of the faces' projections in the view image (pixels, its
  // minimum floored); unused for untextured patches.
  Eigen::Vector2d min_px = Eigen::Vector2d::Zero();
  Eigen::Vector2d max_px = Eigen::Vector2d::Zero();
  // Packed rectangle in the atlas (texels, padding included).
  int x = 0, y = 0, width = 0, height = 0;
};

// Connected components of faces with the same label over `adjacency`; the
// faces labelled -1 form their own components (view -1). `face_chart`
// (optional) receives each face's chart index. Bounding boxes come from
// projecting the faces into cameras[view].
std::vector<Chart> MakeCharts(const TriangleMesh& mesh,
                              const FaceAdjacency& adjacency,
                              const std::vector<int>& face_view,
                              const std::vector<Camera>& cameras,
                              std::vector<int>* face_chart = nullptr);

struct AtlasLayout {
  int width = 0, height = 0;
  double texels_per_pixel = 1;  // texel density (1 = the photos' resolution)
};

// Sizes every chart's rectangle and packs them (stb_rect_pack) into the
// smallest power-of-two square up to `max_size` (max_size itself when it is
// not a power of two) at one texel per image pixel; if they do not fit at
// `max_size`, lowers the density (the documented fallback) down to
// `min_texels_per_pixel`, below which it throws Error naming the sizes.
AtlasLayout PackCharts(std::vector<Chart>& charts, int max_size,
                       int padding_texels, double min_texels_per_pixel);

// Atlas texel coordinates (centres at integers) of image pixel `px` of
// `chart` under `layout`.
inline Eigen::Vector2d AtlasFromImage(const Chart& chart,
                                      const AtlasLayout& layout, int padding,
                                      const Eigen::Vector2d& px) {
  return Eigen::Vector2d(chart.x + padding, chart.y + padding) +
         (px - chart.min_px) * layout.texels_per_pixel;
}

}  // namespace diffustereo
