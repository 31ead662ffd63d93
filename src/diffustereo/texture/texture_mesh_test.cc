#include "diffustereo/texture/texture_mesh.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/render/capture_writer.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/texture/decimate.h"
#include "diffustereo/texture/texture_eval.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

// A 0.3 m sphere (1280 faces, 4 cm edges) whose albedo is a pattern of the
// 3D point, photographed unlit (256^2) by 6 cameras around it, 30 degrees
// above and below the equator in turn, and by one held-out camera on the
// equator between two of them. `fine`: ~4 cm wavelengths (13 px), finer
// than the faces; else ~15 cm.
struct Scene {
  TriangleMesh mesh;
  std::vector<TextureView> views;  // cam00 .. cam05
  TextureView held_out;
  bool fine = true;
};

Eigen::Vector3d Albedo(const Eigen::Vector3d& p, bool fine = true) {
  if (!fine)
    return Eigen::Vector3d(0.5 + 0.3 * std::sin(40 * p.x() + 10 * p.y()),
                           0.5 + 0.3 * std::sin(35 * p.y() - 5 * p.z()),
                           0.5 + 0.3 * std::cos(30 * p.z() + 20 * p.x()));
  return Eigen::Vector3d(0.5 + 0.3 * std::sin(150 * p.x() + 40 * p.y()),
                         0.5 + 0.3 * std::sin(140 * p.y() - 30 * p.z()),
                         0.5 + 0.3 * std::cos(130 * p.z() + 60 * p.x()));
}

TextureView Photograph(const RayCaster& caster, const TriangleMesh& mesh,
                       const Camera& camera, bool fine) {
  ColorRenderOptions options;
  options.lighting.lights.clear();
  options.lighting.ambient = 1.0;
  const AlbedoFunction albedo = [&mesh, fine](int, int f, double u, double v) {
    const Eigen::Vector3d p =
        (1 - u - v) * mesh.vertices.row(mesh.faces(f, 0)).transpose() +
        u * mesh.vertices.row(mesh.faces(f, 1)).transpose() +
        v * mesh.vertices.row(mesh.faces(f, 2)).transpose();
    return Albedo(p, fine).array().pow(2.2).matrix().eval();  // linear
  };
  TextureView view;
  view.camera = camera;
  view.image = RenderColor(caster, camera, albedo, options);
  view.mask = caster.Render(camera).mask;
  return view;
}

Scene MakeScene(bool fine) {
  Scene s;
  s.fine = fine;
  s.mesh = MakeIcosphere(3, 0.3, Eigen::Vector3d::Zero());
  const RayCaster caster(s.mesh);
  const double focal = 128 / std::tan(15 * M_PI / 180);  // 30 degrees fov
  auto camera = [&](const std::string& name, double azimuth_deg,
                    double elevation_deg) {
    const double a = azimuth_deg * M_PI / 180, e = elevation_deg * M_PI / 180;
    const Eigen::Vector3d center =
        1.5 * Eigen::Vector3d(std::sin(a) * std::cos(e), std::sin(e),
                              std::cos(a) * std::cos(e));
    return LookAtCamera(name, 256, 256, focal, center, Eigen::Vector3d::Zero());
  };
  for (int i = 0; i < 6; ++i)
    s.views.push_back(Photograph(
        caster, s.mesh,
        camera(fmt::format("cam{:02d}", i), 60.0 * i, i % 2 ? -30 : 30), fine));
  s.held_out = Photograph(caster, s.mesh, camera("held_out", 30, 0), fine);
  return s;
}

const Scene& TestScene(bool fine = true) {
  static const Scene fine_scene = MakeScene(true);
  static const Scene smooth_scene = MakeScene(false);
  return fine ? fine_scene : smooth_scene;
}

TextureOptions FastOptions() {
  TextureOptions options;
  options.atlas_size = 1024;
  return options;
}

TEST(TextureMesh, HeldOutViewMatchesItsPhoto) {
  const Scene& scene = TestScene();
  const TexturedMesh textured =
      TextureMesh(scene.views, scene.mesh, FastOptions());
  const cv::Mat render = RenderMeshColors(textured.mesh, scene.held_out.camera);
  const double psnr =
      MaskedPsnr(render, scene.held_out.image, scene.held_out.mask);
  // Measured 46.4 dB (the error sits at the silhouette); the same mesh with
  // the albedo as vertex colours (what fusion gives) reaches 13.4 dB.
  EXPECT_GT(psnr, 43.0);
  TriangleMesh colored;
  colored.vertices = scene.mesh.vertices;
  colored.faces = scene.mesh.faces;
  colored.vertex_colors.resize(colored.NumVertices(), 3);
  for (int v = 0; v < colored.NumVertices(); ++v)
    colored.vertex_colors.row(v) =
        Albedo(colored.vertices.row(v).transpose()).transpose();
  const double psnr_colors =
      MaskedPsnr(RenderMeshColors(colored, scene.held_out.camera),
                 scene.held_out.image, scene.held_out.mask);
  EXPECT_GT(psnr, psnr_colors + 20.0);
  // The same baseline from the photos instead of the albedo function
  // (measured 13.5 dB).
  const double psnr_photo_colors = MaskedPsnr(
      RenderMeshColors(ColorVerticesFromViews(scene.views, scene.mesh),
                       scene.held_out.camera),
      scene.held_out.image, scene.held_out.mask);
  EXPECT_NEAR(psnr_photo_colors, psnr_colors, 1.0);
  RecordProperty("psnr_db", std::to_string(psnr));
  std::printf(
      "held-out PSNR: textured %.2f, vertex colours %.2f (from the photos "
      "%.2f) dB\n",
      psnr, psnr_colors, psnr_photo_colors);
}

// Two cameras 120 degrees apart, both 30 degrees up: the bottom and the
// back of the sphere are unseen.
std::vector<TextureView> TwoViews() {
  return {TestScene().views[0], TestScene().views[2]};
}

TEST(TextureMesh, UvsAtlasAndFlagsAreValid) {
  const Scene& scene = TestScene();
  TextureOptions options = FastOptions();
  options.atlas_size = 600;  // not a power of two: used as is when needed
  const TexturedMesh textured = TextureMesh(TwoViews(), scene.mesh, options);
  const TriangleMesh& m = textured.mesh;
  EXPECT_NO_THROW(m.Check("textured"));
  EXPECT_FALSE(m.HasColors());
  EXPECT_LE(m.texture.cols, 600);
  EXPECT_LE(m.texture.rows, 600);
  ASSERT_EQ(m.face_uvs.rows(), m.NumFaces());
  for (int t = 0; t < m.uvs.rows(); ++t) {
    EXPECT_GE(m.uvs.row(t).minCoeff(), 0.0);
    EXPECT_LE(m.uvs.row(t).maxCoeff(), 1.0);
  }
  ASSERT_EQ(static_cast<int>(textured.face_view.size()), m.NumFaces());
  for (int v : textured.face_view) {
    EXPECT_GE(v, -1);
    EXPECT_LT(v, static_cast<int>(scene.views.size()));
  }
  // Measured: 504 of the 1280 faces untextured, 2 charts.
  const int untextured = m.NumFaces() - textured.NumTextured();
  EXPECT_GT(untextured, m.NumFaces() / 4);
  EXPECT_LT(untextured, m.NumFaces() * 3 / 4);
  // All six cameras see every face.
  EXPECT_EQ(TextureMesh(scene.views, scene.mesh, options).NumTextured(),
            m.NumFaces());
  EXPECT_GT(textured.num_charts, 0);
  EXPECT_LT(textured.num_charts, 200);  // Potts keeps charts large
}

TEST(TextureMesh, UntexturedFacesTakeTheirNeighboursColour) {
  const TexturedMesh textured =
      TextureMesh(TwoViews(), TestScene().mesh, FastOptions());
  const TriangleMesh& m = textured.mesh;
  // The pattern spans [0.2, 0.8] (51..204 in 8 bits); the mean of the faces
  // around a polar patch is well inside, and never the empty atlas' grey
  // exactly or black.
  int checked = 0;
  for (int f = 0; f < m.NumFaces(); ++f) {
    if (textured.face_view[f] >= 0) continue;
    const Eigen::Vector2d uv = m.uvs.row(m.face_uvs(f, 0)).transpose();
    const cv::Vec3b c =
        m.texture.at<cv::Vec3b>(static_cast<int>((1 - uv.y()) * m.texture.rows),
                                static_cast<int>(uv.x() * m.texture.cols));
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(c[k], 51);
      EXPECT_LE(c[k], 204);
    }
    EXPECT_NE(c, cv::Vec3b(128, 128, 128));
    ++checked;
  }
  EXPECT_GT(checked, 0);
}

TEST(TextureMesh, LevellingRemovesAnExposureStepAtSeams) {
  // The smooth pattern: the step across a seam is then the exposure's, not
  // the two photos' different sampling of fine detail.
  const Scene& scene = TestScene(/*fine=*/false);
  std::vector<TextureView> views = scene.views;
  // Cameras 1 and 4 exposed 30 % darker.
  for (int i : {1, 4}) views[i].image = views[i].image * 0.7;
  TextureOptions options = FastOptions();
  const TexturedMesh leveled = TextureMesh(views, scene.mesh, options);
  options.level_colors = false;
  const TexturedMesh raw = TextureMesh(views, scene.mesh, options);
  const double step_leveled = SeamColorStep(leveled);
  const double step_raw = SeamColorStep(raw);
  const double step_same =
      SeamColorStep(TextureMesh(scene.views, scene.mesh, FastOptions()));
  std::printf("seam step: %.2f levels levelled, %.2f raw, %.2f same exposure\n",
              step_leveled, step_raw, step_same);
  // Measured 2.07 levels levelled, the same as with one exposure for all
  // (2.07: bilinear sampling on either side), and 26.6 without levelling.
  EXPECT_LT(step_leveled, 3.0);
  EXPECT_LT(step_leveled, step_same + 1.5);
  EXPECT_GT(step_raw, 10.0);
}

TEST(TextureMesh, MeshOutsideEveryCameraIsAnError) {
  const Scene& scene = TestScene();
  const TriangleMesh far = MakeIcosphere(2, 0.3, Eigen::Vector3d(0, 50, 0));
  const std::string error =
      ErrorOf([&] { TextureMesh(scene.views, far, FastOptions()); });
  EXPECT_TRUE(Contains(error, "none of the mesh's 320 faces")) << error;
  EXPECT_TRUE(Contains(error, "cam00")) << error;
}

TEST(TextureMesh, AtlasTooSmallIsAnError) {
  const Scene& scene = TestScene();
  TextureOptions options = FastOptions();
  options.atlas_size = 32;
  const std::string error =
      ErrorOf([&] { TextureMesh(scene.views, scene.mesh, options); });
  EXPECT_TRUE(Contains(error, "do not fit a 32x32 atlas")) << error;
  EXPECT_TRUE(Contains(error, "--atlas")) << error;
  options.atlas_size = 9000;
  EXPECT_TRUE(Contains(ErrorOf([&] { options.Check(); }), "16..8192"));
}

TEST(TextureMesh, FallsBackToALowerTexelDensity) {
  const Scene& scene = TestScene();
  TextureOptions options = FastOptions();
  options.atlas_size = 400;  // the charts need ~0.2 Mtexel at full density
  const TexturedMesh textured = TextureMesh(scene.views, scene.mesh, options);
  EXPECT_EQ(textured.mesh.texture.cols, 400);
  EXPECT_LT(textured.texels_per_pixel, 1.0);  // measured 0.68
  EXPECT_GE(textured.texels_per_pixel, options.min_texels_per_pixel);
}

TEST(TextureMesh, ImageOfTheWrongSizeIsAnError) {
  std::vector<TextureView> views = TestScene().views;
  cv::resize(views[2].image, views[2].image, cv::Size(100, 100));
  const std::string error =
      ErrorOf([&] { TextureMesh(views, TestScene().mesh, FastOptions()); });
  EXPECT_TRUE(Contains(error, "camera cam02 is 100x100")) << error;
}

// A capture on disk for the loading tests: the scene's views as files.
std::filesystem::path WriteScene(const std::string& name, bool skip_image) {
  const std::filesystem::path dir = TestDir(name);
  Rig rig;
  for (const TextureView& v : TestScene().views) {
    rig.cameras.push_back(v.camera);
    if (!(skip_image && v.camera.name == "cam03"))
      WriteImageAtomic(ImageWritePath(dir, v.camera.name), v.image);
    WriteImageAtomic(MaskWritePath(dir, v.camera.name), v.mask);
  }
  WriteCamerasJson(rig, dir / "cameras.json");
  return dir;
}

TEST(LoadTextureViews, SelectsAndExcludesViews) {
  const Capture capture = ReadCapture(WriteScene("ok", false));
  EXPECT_EQ(LoadTextureViews(capture).size(), 6u);
  const auto some = LoadTextureViews(capture, {"cam01", "cam02"});
  ASSERT_EQ(some.size(), 2u);
  EXPECT_EQ(some[1].camera.name, "cam02");
  EXPECT_FALSE(some[1].mask.empty());
  EXPECT_EQ(LoadTextureViews(capture, {}, {"cam00"}).size(), 5u);
  EXPECT_TRUE(Contains(ErrorOf([&] { LoadTextureViews(capture, {"nope"}); }),
                       "no camera named 'nope'"));
}

TEST(LoadTextureViews, CameraWithoutImageIsAnError) {
  const std::filesystem::path dir = WriteScene("missing", true);
  const Capture capture = ReadCapture(dir);
  const std::string error = ErrorOf([&] { LoadTextureViews(capture); });
  EXPECT_TRUE(Contains(error, "camera cam03 has no image")) << error;
  EXPECT_TRUE(Contains(error, dir.string())) << error;
  EXPECT_EQ(LoadTextureViews(capture, {}, {"cam03"}).size(), 5u);
}

TEST(WriteTexturedMesh, WritesObjAndGlbThatLoadWithTheirTexture) {
  const Scene& scene = TestScene();
  const TexturedMesh textured =
      TextureMesh(scene.views, scene.mesh, FastOptions());
  const std::filesystem::path dir = TestDir() / "out";
  const TexturedMeshPaths paths = WriteTexturedMesh(textured, dir);
  for (const auto& p : {paths.obj, paths.mtl, paths.png, paths.glb})
    EXPECT_TRUE(std::filesystem::is_regular_file(p)) << p;
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                          std::filesystem::directory_iterator()),
            4);  // no temp file left
  for (const auto& p : {paths.obj, paths.glb}) {
    const TriangleMesh back = ReadMesh(p);
    EXPECT_EQ(back.NumFaces(), textured.mesh.NumFaces()) << p;
    EXPECT_TRUE(back.HasUvs()) << p;
    ASSERT_FALSE(back.texture.empty()) << p;
    EXPECT_EQ(back.texture.size(), textured.mesh.texture.size()) << p;
    // The loaded mesh renders as the textured one does.
    const cv::Mat a = RenderMeshColors(textured.mesh, scene.held_out.camera);
    const cv::Mat b = RenderMeshColors(back, scene.held_out.camera);
    EXPECT_GT(MaskedPsnr(a, b, scene.held_out.mask), 40.0) << p;
  }
}

TEST(DecimateMesh, ReachesTheTargetAndKeepsTheShape) {
  const TriangleMesh sphere = MakeIcosphere(5, 0.3, Eigen::Vector3d::Zero());
  const TriangleMesh reduced = DecimateMesh(sphere, 2000);
  EXPECT_LE(reduced.NumFaces(), 2000);
  EXPECT_GT(reduced.NumFaces(), 1800);
  for (int v = 0; v < reduced.NumVertices(); ++v)
    EXPECT_NEAR(reduced.vertices.row(v).norm(), 0.3, 0.003);
  EXPECT_EQ(DecimateMesh(sphere, 1 << 20).NumFaces(), sphere.NumFaces());
  EXPECT_TRUE(Contains(ErrorOf([&] { DecimateMesh(sphere, 2); }), ">= 4"));
}

}  // namespace
}  // namespace diffustereo
