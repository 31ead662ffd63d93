#include "diffustereo/texture/texture_mesh.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/mesh_io.h"
#include "diffustereo/texture/atlas.h"
#include "diffustereo/texture/glb_writer.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void TextureOptions::Check() const {
  selection.Check();
  leveling.Check();
  if (atlas_size < 16 || atlas_size > 8192)
    Fail("texture: atlas size must be in 16..8192 texels, got {}", atlas_size);
  if (padding_texels < 1 || padding_texels > 64)
    Fail("texture: padding must be in 1..64 texels, got {}", padding_texels);
  if (!(min_texels_per_pixel > 0 && min_texels_per_pixel <= 1))
    Fail("texture: minimum texel density must be in (0, 1], got {}",
         min_texels_per_pixel);
}

int TexturedMesh::NumTextured() const {
  return static_cast<int>(std::count_if(face_view.begin(), face_view.end(),
                                        [](int v) { return v >= 0; }));
}

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

void CheckViews(const std::vector<TextureView>& views) {
  if (views.empty()) Fail("texture: no views to texture from");
  for (const TextureView& v : views) {
    v.camera.Check();
    if (v.camera.HasDistortion())
      Fail("texture: camera {} has distortion; pass undistorted views",
           v.camera.name);
    if (v.image.type() != CV_8UC3 || v.image.cols != v.camera.width ||
        v.image.rows != v.camera.height)
      Fail(
          "texture: the image of camera {} is {}x{} (type {}); expected "
          "{}x{} BGR8 as in cameras.json",
          v.camera.name, v.image.cols, v.image.rows, v.image.type(),
          v.camera.width, v.camera.height);
    if (!v.mask.empty() &&
        (v.mask.type() != CV_8U || v.mask.cols != v.camera.width ||
         v.mask.rows != v.camera.height))
      Fail("texture: the mask of camera {} is {}x{}; expected {}x{} 8-bit",
           v.camera.name, v.mask.cols, v.mask.rows, v.camera.width,
           v.camera.height);
  }
}

Eigen::Vector3d Corner(const TriangleMesh& mesh, int f, int k) {
  return mesh.vertices.row(mesh.faces(f, k)).transpose();
}

// Colour (BGR, levelled) at the centroid of a textured face.
Eigen::Vector3d FaceColor(const TriangleMesh& mesh,
                          const std::vector<TextureView>& views, int view,
                          int f, const ChartVertices& cv,
                          const Eigen::MatrixX3d& offsets) {
  const Eigen::Vector3d c =
      (Corner(mesh, f, 0) + Corner(mesh, f, 1) + Corner(mesh, f, 2)) / 3;
  Eigen::Vector3d color =
      SampleBgr(views[view].image, views[view].camera.Project(c));
  for (int k = 0; k < 3; ++k)
    color += offsets.row(cv.corner[3 * f + k]).transpose() / 3;
  return color;
}

// One flat colour per untextured patch: the mean of the textured faces next
// to it, mid grey when there are none.
std::vector<Eigen::Vector3d> PatchColors(const TriangleMesh& mesh,
                                         const FaceAdjacency& adjacency,
                                         const std::vector<Chart>& charts,
                                         const std::vector<int>& face_chart,
                                         const std::vector<TextureView>& views,
                                         const ChartVertices& cv,
                                         const Eigen::MatrixX3d& offsets) {
  std::vector<Eigen::Vector3d> colors(charts.size(),
                                      Eigen::Vector3d::Constant(128));
  for (size_t c = 0; c < charts.size(); ++c) {
    if (charts[c].view >= 0) continue;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int count = 0;
    for (int f : charts[c].faces)
      for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j) {
        const int g = adjacency.neighbors[j];
        const int view = charts[face_chart[g]].view;
        if (view < 0) continue;
        sum += FaceColor(mesh, views, view, g, cv, offsets);
        ++count;
      }
    if (count > 0) colors[c] = sum / count;
  }
  return colors;
}

cv::Vec3b ToBgr8(const Eigen::Vector3d& bgr) {
  return cv::Vec3b(cv::saturate_cast<uint8_t>(bgr[0]),
                   cv::saturate_cast<uint8_t>(bgr[1]),
                   cv::saturate_cast<uint8_t>(bgr[2]));
}

// Fills a chart's rectangle: every texel, padding included, takes the photo
// at its pixel (one affine map per chart, so the padding continues the
// image past the chart's border instead of repeating it) plus the levelling
// offset, interpolated inside the faces and grown outwards from them.
void RenderChart(const TriangleMesh& mesh, const Chart& chart,
                 const std::vector<TextureView>& views, const ChartVertices& cv,
                 const Eigen::MatrixX3d& offsets, const MatrixX2dR& uv_texels,
                 const Eigen::Vector3d& patch_color, int padding,
                 double texels_per_pixel, cv::Mat& atlas) {
  const cv::Rect rect(chart.x, chart.y, chart.width, chart.height);
  cv::Mat tile = atlas(rect);
  if (chart.view < 0) {
    tile.setTo(ToBgr8(patch_color));
    return;
  }
  cv::Mat offset(rect.size(), CV_32FC3, cv::Scalar::all(0));
  cv::Mat covered(rect.size(), CV_8U, cv::Scalar(0));
  for (int f : chart.faces) {
    Eigen::Vector2d t[3];
    Eigen::Vector3d off[3];
    for (int k = 0; k < 3; ++k) {
      const int id = cv.corner[3 * f + k];
      t[k] = uv_texels.row(id).transpose() - Eigen::Vector2d(chart.x, chart.y);
      off[k] = offsets.row(id).transpose();
    }
    const double area = (t[1] - t[0]).x() * (t[2] - t[0]).y() -
                        (t[1] - t[0]).y() * (t[2] - t[0]).x();
    if (std::abs(area) < 1e-12) continue;
    const Eigen::Vector2d lo = t[0].cwiseMin(t[1]).cwiseMin(t[2]);
    const Eigen::Vector2d hi = t[0].cwiseMax(t[1]).cwiseMax(t[2]);
    const int x0 = std::max(0, static_cast<int>(std::floor(lo.x())));
    const int y0 = std::max(0, static_cast<int>(std::floor(lo.y())));
    const int x1 =
        std::min(rect.width - 1, static_cast<int>(std::ceil(hi.x())));
    const int y1 =
        std::min(rect.height - 1, static_cast<int>(std::ceil(hi.y())));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2d p(x, y);
        auto edge = [&](int a, int b) {
          return ((t[b] - t[a]).x() * (p - t[a]).y() -
                  (t[b] - t[a]).y() * (p - t[a]).x()) /
                 area;
        };
        const double w0 = edge(1, 2), w1 = edge(2, 0), w2 = edge(0, 1);
        if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9) continue;
        const Eigen::Vector3d o = w0 * off[0] + w1 * off[1] + w2 * off[2];
        offset.at<cv::Vec3f>(y, x) = cv::Vec3f(o[0], o[1], o[2]);
        covered.at<uint8_t>(y, x) = 255;
      }
  }
  // Offsets grow outwards: each pass gives the uncovered texels next to
  // covered ones the mean of those neighbours.
  std::vector<std::pair<cv::Point, cv::Vec3f>> grown;
  for (int pass = 0; pass < std::max(rect.width, rect.height); ++pass) {
    grown.clear();
    for (int y = 0; y < rect.height; ++y)
      for (int x = 0; x < rect.width; ++x) {
        if (covered.at<uint8_t>(y, x)) continue;
        cv::Vec3f sum(0, 0, 0);
        int n = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= rect.width || yy >= rect.height ||
                !covered.at<uint8_t>(yy, xx))
              continue;
            sum += offset.at<cv::Vec3f>(yy, xx);
            ++n;
          }
        if (n > 0) grown.emplace_back(cv::Point(x, y), sum / n);
      }
    if (grown.empty()) break;
    for (const auto& [p, o] : grown) {
      offset.at<cv::Vec3f>(p) = o;
      covered.at<uint8_t>(p) = 255;
    }
  }
  const cv::Mat& image = views[chart.view].image;
  for (int y = 0; y < rect.height; ++y)
    for (int x = 0; x < rect.width; ++x) {
      const Eigen::Vector2d px =
          chart.min_px +
          (Eigen::Vector2d(x, y) - Eigen::Vector2d::Constant(padding)) /
              texels_per_pixel;
      const cv::Vec3f& o = offset.at<cv::Vec3f>(y, x);
      tile.at<cv::Vec3b>(y, x) =
          ToBgr8(SampleBgr(image, px) + Eigen::Vector3d(o[0], o[1], o[2]));
    }
}

}  // namespace

TexturedMesh TextureMesh(const std::vector<TextureView>& views,
                         const TriangleMesh& mesh,
                         const TextureOptions& options) {
  options.Check();
  if (mesh.NumFaces() == 0) Fail("texture: the mesh has no faces");
  mesh.Check("texture: mesh");
  CheckViews(views);
  auto progress = [&](const std::string& line) {
    if (options.progress) options.progress(line);
  };
  TexturedMesh out;
  for (const TextureView& v : views) out.view_names.push_back(v.camera.name);
  const int nv = static_cast<int>(views.size()), nf = mesh.NumFaces();

  auto start = Clock::now();
  ViewSelectionOptions selection = options.selection;
  selection.num_threads = options.num_threads;
  progress(fmt::format("visibility of {} faces in {} views", nf, nv));
  const std::vector<float> quality =
      ComputeFaceViewQuality(views, mesh, selection);
  int seen = 0;
  for (int f = 0; f < nf; ++f)
    seen += *std::max_element(&quality[size_t(f) * nv],
                              &quality[size_t(f) * nv] + nv) > 0;
  if (seen == 0) {
    std::string names;
    for (const auto& n : out.view_names)
      names += (names.empty() ? "" : ", ") + n;
    Fail(
        "texture: none of the mesh's {} faces is seen unoccluded inside the "
        "mask of any of the {} views ({}); is the mesh in the capture's "
        "world frame, in metres?",
        nf, nv, names);
  }
  out.seconds.emplace_back("visibility", SecondsSince(start));

  start = Clock::now();
  const FaceAdjacency adjacency = ComputeFaceAdjacency(mesh);
  out.face_view = SelectViews(quality, nv, adjacency, selection);
  std::vector<Camera> cameras;
  for (const TextureView& v : views) cameras.push_back(v.camera);
  std::vector<int> face_chart;
  std::vector<Chart> charts =
      MakeCharts(mesh, adjacency, out.face_view, cameras, &face_chart);
  for (const Chart& c : charts)
    (c.view >= 0 ? out.num_charts : out.num_untextured_patches)++;
  progress(fmt::format("{} of {} faces seen; {} charts, {} untextured patches",
                       seen, nf, out.num_charts, out.num_untextured_patches));
  out.seconds.emplace_back("selection", SecondsSince(start));

  start = Clock::now();
  const ChartVertices cv = MakeChartVertices(mesh, charts);
  Eigen::MatrixX3d offsets = Eigen::MatrixX3d::Zero(cv.Size(), 3);
  if (options.level_colors)
    offsets = LevelSeams(mesh, adjacency, face_chart, charts, cv, views,
                         options.leveling);
  const std::vector<Eigen::Vector3d> patch_colors =
      PatchColors(mesh, adjacency, charts, face_chart, views, cv, offsets);
  out.seconds.emplace_back("leveling", SecondsSince(start));

  start = Clock::now();
  const AtlasLayout layout =
      PackCharts(charts, options.atlas_size, options.padding_texels,
                 options.min_texels_per_pixel);
  out.texels_per_pixel = layout.texels_per_pixel;
  progress(fmt::format("atlas {}x{} at {:.2f} texels per pixel", layout.width,
                       layout.height, layout.texels_per_pixel));
  // Texel coordinates of every chart vertex; untextured patches use their
  // rectangle's centre.
  MatrixX2dR uv_texels(cv.Size(), 2);
  for (int id = 0; id < cv.Size(); ++id) {
    const Chart& chart = charts[cv.chart[id]];
    if (chart.view < 0) {
      uv_texels.row(id) << chart.x + 0.5 * (chart.width - 1),
          chart.y + 0.5 * (chart.height - 1);
    } else {
      const Eigen::Vector2d px = cameras[chart.view].Project(
          mesh.vertices.row(cv.vertex[id]).transpose());
      uv_texels.row(id) =
          AtlasFromImage(chart, layout, options.padding_texels, px).transpose();
    }
  }
  cv::Mat atlas(layout.height, layout.width, CV_8UC3,
                cv::Scalar(128, 128, 128));
  ParallelFor(
      static_cast<int64_t>(charts.size()),
      [&](int64_t c) {
        RenderChart(mesh, charts[c], views, cv, offsets, uv_texels,
                    patch_colors[c], options.padding_texels,
                    layout.texels_per_pixel, atlas);
      },
      options.num_threads);

  out.mesh.vertices = mesh.vertices;
  out.mesh.faces = mesh.faces;
  out.mesh.uvs.resize(cv.Size(), 2);
  for (int id = 0; id < cv.Size(); ++id)
    out.mesh.uvs.row(id) << (uv_texels(id, 0) + 0.5) / layout.width,
        1.0 - (uv_texels(id, 1) + 0.5) / layout.height;
  out.mesh.face_uvs.resize(nf, 3);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) out.mesh.face_uvs(f, k) = cv.corner[3 * f + k];
  out.mesh.texture = atlas;
  out.seconds.emplace_back("atlas", SecondsSince(start));
  return out;
}

std::vector<TextureView> LoadTextureViews(
    const Capture& capture, const std::vector<std::string>& use,
    const std::vector<std::string>& exclude) {
  const Rig rig = capture.UndistortedRig();
  const std::string where =
      capture.dir.empty() ? "capture" : "capture " + capture.dir.string();
  auto index_of = [&](const std::string& name) {
    for (size_t i = 0; i < rig.cameras.size(); ++i)
      if (rig.cameras[i].name == name) return static_cast<int>(i);
    std::string names;
    for (const Camera& c : rig.cameras)
      names += (names.empty() ? "" : ", ") + c.name;
    Fail("{}: no camera named '{}' (cameras: {})", where, name, names);
  };
  std::vector<bool> chosen(rig.cameras.size(), use.empty());
  for (const std::string& name : use) chosen[index_of(name)] = true;
  for (const std::string& name : exclude) chosen[index_of(name)] = false;
  std::vector<TextureView> views;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    if (!chosen[i]) continue;
    const std::string& name = rig.cameras[i].name;
    if (capture.images.empty() && capture.FindImage(name).empty())
      Fail(
          "{}: camera {} has no image (expected images/{}.png or .jpg); "
          "leave it out with --exclude-views {}",
          where, name, name, name);
    TextureView view;
    view.camera = rig.cameras[i];
    view.image = capture.LoadImage(static_cast<int>(i));
    if (capture.HasMask(static_cast<int>(i)))
      view.mask = capture.LoadMask(static_cast<int>(i));
    else
      LogWarning("{}: camera {} has no mask; it may paint wherever it sees",
                 where, name);
    views.push_back(std::move(view));
  }
  if (views.empty()) Fail("{}: no camera left to texture from", where);
  return views;
}

double SeamColorStep(const TexturedMesh& textured) {
  const TriangleMesh& mesh = textured.mesh;
  if (!mesh.HasUvs() || mesh.texture.empty()) return 0;
  const FaceAdjacency adjacency = ComputeFaceAdjacency(mesh);
  const cv::Mat& atlas = mesh.texture;
  auto sample = [&](int f, int va, int vb, double t) {
    Eigen::Vector2d uv[2];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d u = mesh.uvs.row(mesh.face_uvs(f, k)).transpose();
      if (mesh.faces(f, k) == va) uv[0] = u;
      if (mesh.faces(f, k) == vb) uv[1] = u;
    }
    const Eigen::Vector2d p = (1 - t) * uv[0] + t * uv[1];
    return SampleBgr(atlas, Eigen::Vector2d(p.x() * atlas.cols - 0.5,
                                            (1 - p.y()) * atlas.rows - 0.5));
  };
  double sum = 0;
  int64_t count = 0;
  for (int f = 0; f < mesh.NumFaces(); ++f) {
    const int vf = textured.face_view[f];
    if (vf < 0) continue;
    for (int j = adjacency.start[f]; j < adjacency.start[f + 1]; ++j) {
      const int g = adjacency.neighbors[j];
      const int vg = textured.face_view[g];
      if (g < f || vg < 0 || vg == vf) continue;
      int shared[2], n = 0;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          if (n < 2 && mesh.faces(f, a) == mesh.faces(g, b))
            shared[n++] = mesh.faces(f, a);
      if (n < 2) continue;
      for (double t : {0.25, 0.5, 0.75}) {
        const Eigen::Vector3d d = sample(f, shared[0], shared[1], t) -
                                  sample(g, shared[0], shared[1], t);
        sum += d.cwiseAbs().mean();
        ++count;
      }
    }
  }
  return count ? sum / count : 0;
}

TexturedMeshPaths TexturedMeshFiles(const std::filesystem::path& dir) {
  return {dir / "mesh_textured.obj", dir / "mesh_textured.mtl",
          dir / "mesh_textured_texture.png", dir / "mesh.glb"};
}

TexturedMeshPaths WriteTexturedMesh(const TexturedMesh& textured,
                                    const std::filesystem::path& dir) {
  const TriangleMesh& mesh = textured.mesh;
  mesh.Check("textured mesh");
  DS_CHECK(mesh.HasUvs() && !mesh.texture.empty() && !mesh.HasColors());
  // Everything that can fail before the first file: the GLB in memory.
  const std::string glb = EncodeGlb(mesh);
  RequireWritableDirectory(dir);
  const TexturedMeshPaths paths = TexturedMeshFiles(dir);
  WriteMesh(paths.obj, mesh);  // the texture, the MTL, then the OBJ
  WriteFileAtomic(paths.glb, glb);
  return paths;
}

}  // namespace diffustereo
