#include "diffustereo/texture/atlas.h"

#include <algorithm>
#include <cmath>

#include "diffustereo/util/error.h"
#include "diffustereo/util/log.h"

#define STB_RECT_PACK_IMPLEMENTATION
#include <stb/stb_rect_pack.h>

namespace diffustereo {

std::vector<Chart> MakeCharts(const TriangleMesh& mesh,
                              const FaceAdjacency& adjacency,
                              const std::vector<int>& face_view,
                              const std::vector<Camera>& cameras,
                              std::vector<int>* face_chart) {
  const int nf = mesh.NumFaces();
  DS_CHECK(static_cast<int>(face_view.size()) == nf);
  std::vector<int> chart_of(nf, -1), stack;
  std::vector<Chart> charts;
  for (int seed = 0; seed < nf; ++seed) {
    if (chart_of[seed] >= 0) continue;
    Chart chart;
    chart.view = face_view[seed];
    const int id = static_cast<int>(charts.size());
    chart_of[seed] = id;
    stack.assign(1, seed);
    while (!stack.empty()) {
      const int f = stack.back();
      stack.pop_back();
      chart.faces.push_back(f);
      for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j) {
        const int g = adjacency.neighbors[j];
        if (chart_of[g] < 0 && face_view[g] == chart.view) {
          chart_of[g] = id;
          stack.push_back(g);
        }
      }
    }
    if (chart.view >= 0) {
      const Camera& cam = cameras[chart.view];
      Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e30), hi = -lo;
      for (int f : chart.faces)
        for (int k = 0; k < 3; ++k) {
          const Eigen::Vector2d px =
              cam.Project(mesh.vertices.row(mesh.faces(f, k)).transpose());
          lo = lo.cwiseMin(px);
          hi = hi.cwiseMax(px);
        }
      chart.min_px = lo.array().floor().matrix();
      chart.max_px = hi;
    }
    charts.push_back(std::move(chart));
  }
  if (face_chart) *face_chart = std::move(chart_of);
  return charts;
}

namespace {

// Rectangle sizes at `density`; untextured patches are one flat texel block.
// A chart as large as the atlas or larger (or of a non-finite extent: a
// corner near the camera plane) gets max_size + 1, which does not fit, before
// any cast can overflow.
void SizeCharts(std::vector<Chart>& charts, int padding, double density,
                int max_size) {
  for (Chart& c : charts) {
    if (c.view < 0) {
      c.width = c.height = 2 + 2 * padding;
      continue;
    }
    const Eigen::Vector2d extent = (c.max_px - c.min_px) * density;
    if (!(extent.x() < max_size && extent.y() < max_size)) {
      c.width = c.height = max_size + 1;
      continue;
    }
    c.width = static_cast<int>(std::ceil(extent.x())) + 1 + 2 * padding;
    c.height = static_cast<int>(std::ceil(extent.y())) + 1 + 2 * padding;
  }
}

bool TryPack(std::vector<Chart>& charts, int size) {
  for (const Chart& c : charts)
    if (c.width > size || c.height > size) return false;
  stbrp_context context;
  std::vector<stbrp_node> nodes(size);
  stbrp_init_target(&context, size, size, nodes.data(),
                    static_cast<int>(nodes.size()));
  std::vector<stbrp_rect> rects(charts.size());
  for (size_t i = 0; i < charts.size(); ++i) {
    rects[i].id = static_cast<int>(i);
    rects[i].w = charts[i].width;
    rects[i].h = charts[i].height;
  }
  if (!stbrp_pack_rects(&context, rects.data(), static_cast<int>(rects.size())))
    return false;
  for (const stbrp_rect& r : rects) {
    charts[r.id].x = r.x;
    charts[r.id].y = r.y;
  }
  return true;
}

}  // namespace

AtlasLayout PackCharts(std::vector<Chart>& charts, int max_size,
                       int padding_texels, double min_texels_per_pixel) {
  DS_CHECK(max_size > 0 && padding_texels >= 0 && min_texels_per_pixel > 0);
  AtlasLayout layout;
  SizeCharts(charts, padding_texels, 1.0, max_size);
  for (int size = std::min(256, max_size);; size *= 2) {
    if (size > max_size) size = max_size;
    if (TryPack(charts, size)) {
      layout.width = layout.height = size;
      return layout;
    }
    if (size == max_size) break;
  }
  // Fallback: a lower texel density, first from the area ratio, then in 10 %
  // steps (packing wastes some space).
  double area = 0;
  for (const Chart& c : charts) area += double(c.width) * c.height;
  double density = std::min(
      0.95, std::sqrt(0.9 * double(max_size) * max_size / std::max(area, 1.0)));
  for (; density >= min_texels_per_pixel; density *= 0.9) {
    SizeCharts(charts, padding_texels, density, max_size);
    if (TryPack(charts, max_size)) {
      LogWarning(
          "texture: the charts do not fit a {0}x{0} atlas at the photos' "
          "resolution; using {1:.2f} texels per pixel",
          max_size, density);
      layout.width = layout.height = max_size;
      layout.texels_per_pixel = density;
      return layout;
    }
  }
  Fail(
      "texture: {} charts ({:.1f} Mtexel at the photos' resolution) do not fit "
      "a {}x{} atlas even at {:.2f} texels per pixel; use a larger --atlas "
      "(up to 8192) or fewer faces (--texture-faces)",
      charts.size(), area / 1e6, max_size, max_size, min_texels_per_pixel);
}

}  // namespace diffustereo
