// Camera, Mesh, mesh files and mesh metrics.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <limits>

#include "diffustereo/eval/mesh_metrics.h"
#include "diffustereo/eval/rig_metrics.h"
#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/python/arrays.h"
#include "diffustereo/python/bindings.h"
#include "diffustereo/render/ray_caster.h"
#include "diffustereo/util/error.h"

namespace diffustereo::python {

namespace {

namespace fs = std::filesystem;
using Vector5d = Eigen::Matrix<double, 5, 1>;

void BindCamera(py::module_& m) {
  py::class_<Camera>(m, "Camera", R"doc(
A pinhole camera with optional OpenCV distortion (k1 k2 p1 p2 k3).

OpenCV convention, metres: x_cam = R @ x_world + t, the camera looks along
+z, x right, y down; pixel (0, 0) is centred on the first pixel. Depth is
camera-z in metres. K, R, t and dist are writable numpy views.)doc")
      .def(py::init([](const std::string& name, int width, int height,
                       const Eigen::Matrix3d& K, const Eigen::Matrix3d& R,
                       const Eigen::Vector3d& t,
                       const std::optional<Vector5d>& dist) {
             Camera c;
             c.name = name;
             c.width = width;
             c.height = height;
             c.K = K;
             c.R = R;
             c.t = t;
             if (dist) c.dist = *dist;
             c.Check();
             return c;
           }),
           py::arg("name"), py::arg("width"), py::arg("height"), py::arg("K"),
           py::arg("R") = Eigen::Matrix3d::Identity(),
           py::arg("t") = Eigen::Vector3d::Zero(), py::arg("dist") = py::none())
      .def_readwrite("name", &Camera::name)
      .def_readwrite("width", &Camera::width)
      .def_readwrite("height", &Camera::height)
      .def_property(
          "K", [](Camera& c) -> Eigen::Matrix3d& { return c.K; },
          [](Camera& c, const Eigen::Matrix3d& v) { c.K = v; },
          py::return_value_policy::reference_internal)
      .def_property(
          "R", [](Camera& c) -> Eigen::Matrix3d& { return c.R; },
          [](Camera& c, const Eigen::Matrix3d& v) { c.R = v; },
          py::return_value_policy::reference_internal)
      .def_property(
          "t", [](Camera& c) -> Eigen::Vector3d& { return c.t; },
          [](Camera& c, const Eigen::Vector3d& v) { c.t = v; },
          py::return_value_policy::reference_internal)
      .def_property(
          "dist", [](Camera& c) -> Vector5d& { return c.dist; },
          [](Camera& c, const Vector5d& v) { c.dist = v; },
          py::return_value_policy::reference_internal)
      .def_property_readonly("center", &Camera::Center,
                             "Optical centre in the world (3,)")
      .def_property_readonly("view_direction", &Camera::ViewDirection)
      .def(
          "project",
          [](const Camera& c, const MatrixX3dR& points) {
            MatrixX2dR pixels(points.rows(), 2);
            for (Eigen::Index i = 0; i < points.rows(); ++i) {
              Eigen::Vector2d px;
              if (!c.ProjectIfInFront(points.row(i).transpose(), &px))
                px.setConstant(std::numeric_limits<double>::quiet_NaN());
              pixels.row(i) = px.transpose();
            }
            return pixels;
          },
          py::arg("points"),
          "N x 3 world points -> N x 2 pixels (distortion applied); NaN for "
          "points behind the camera.")
      .def(
          "unproject",
          [](const Camera& c, const MatrixX2dR& pixels,
             const Eigen::VectorXd& depth_m) {
            if (depth_m.size() != pixels.rows())
              Fail("unproject: {} pixels but {} depths", pixels.rows(),
                   depth_m.size());
            MatrixX3dR points(pixels.rows(), 3);
            for (Eigen::Index i = 0; i < pixels.rows(); ++i)
              points.row(i) = c.Unproject(pixels.row(i).transpose(), depth_m(i))
                                  .transpose();
            return points;
          },
          py::arg("pixels"), py::arg("depth_m"),
          "N x 2 pixels and N camera-z depths (m) -> N x 3 world points.")
      .def("check", &Camera::Check,
           "Raises ValueError if the size, focal or rotation is invalid.")
      .def("__repr__", [](const Camera& c) {
        return fmt::format("Camera('{}', {}x{}, f={:.1f})", c.name, c.width,
                           c.height, c.FocalX());
      });
}

// vertex_colors in [0, 1] <-> uint8.
py::object ColorsToPy(const TriangleMesh& mesh) {
  if (!mesh.HasColors()) return py::none();
  py::array_t<uint8_t> out({mesh.vertex_colors.rows(), Eigen::Index{3}});
  auto o = out.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < mesh.vertex_colors.rows(); ++i)
    for (int k = 0; k < 3; ++k)
      o(i, k) = static_cast<uint8_t>(
          std::lround(255.0 * std::clamp(mesh.vertex_colors(i, k), 0.0, 1.0)));
  return out;
}

void SetColors(TriangleMesh& mesh, const py::object& colors) {
  if (colors.is_none()) {
    mesh.vertex_colors.resize(0, 3);
    return;
  }
  const py::array a = py::array::ensure(colors);
  if (!a || a.ndim() != 2 || a.shape(1) != 3 ||
      a.shape(0) != mesh.NumVertices())
    Fail("Mesh.colors: expected #V x 3 ({} x 3)", mesh.NumVertices());
  const bool bytes = a.dtype().is(py::dtype::of<uint8_t>());
  const auto v = py::array_t<double, py::array::forcecast>::ensure(a);
  auto r = v.unchecked<2>();
  mesh.vertex_colors.resize(a.shape(0), 3);
  for (py::ssize_t i = 0; i < a.shape(0); ++i)
    for (int k = 0; k < 3; ++k)
      mesh.vertex_colors(i, k) = bytes ? r(i, k) / 255.0 : r(i, k);
}

void BindMesh(py::module_& m) {
  py::class_<TriangleMesh>(m, "Mesh", R"doc(
A triangle mesh: vertices #V x 3 float64 (metres, world), faces #F x 3 int32
(counter-clockwise = front), optional colors #V x 3 uint8 and normals #V x 3.
vertices, faces and normals are writable numpy views of the mesh.)doc")
      .def(py::init([](const MatrixX3dR& vertices, const MatrixX3iR& faces,
                       const py::object& colors, const py::object& normals) {
             TriangleMesh mesh;
             mesh.vertices = vertices;
             mesh.faces = faces;
             SetColors(mesh, colors);
             if (!normals.is_none())
               mesh.vertex_normals = normals.cast<MatrixX3dR>();
             mesh.Check("Mesh");
             return mesh;
           }),
           py::arg("vertices"), py::arg("faces"),
           py::arg("colors") = py::none(), py::arg("normals") = py::none())
      .def_static(
          "load",
          [](const fs::path& path, bool load_texture) {
            MeshReadOptions options;
            options.load_texture = load_texture;
            return ReadMesh(path, options);
          },
          py::arg("path"), py::arg("load_texture") = true,
          "Reads PLY, OBJ (+MTL) or anything assimp reads (GLB, FBX, STL, "
          "OFF...); ValueError naming the file on a bad one.")
      .def(
          "save",
          [](const TriangleMesh& mesh, const fs::path& path, bool ascii) {
            MeshWriteOptions options;
            options.ply_format = ascii ? PlyFormat::kAscii : PlyFormat::kBinary;
            WriteMesh(path, mesh, options);
          },
          py::arg("path"), py::arg("ascii") = false,
          "Writes .ply (binary unless ascii) or .obj, atomically.")
      .def_property(
          "vertices",
          [](TriangleMesh& mesh) -> MatrixX3dR& { return mesh.vertices; },
          [](TriangleMesh& mesh, const MatrixX3dR& v) { mesh.vertices = v; },
          py::return_value_policy::reference_internal)
      .def_property(
          "faces", [](TriangleMesh& mesh) -> MatrixX3iR& { return mesh.faces; },
          [](TriangleMesh& mesh, const MatrixX3iR& f) { mesh.faces = f; },
          py::return_value_policy::reference_internal)
      .def_property(
          "normals",
          [](TriangleMesh& mesh) -> py::object {
            if (mesh.vertex_normals.rows() == 0) return py::none();
            return py::cast(mesh.vertex_normals, py::return_value_policy::copy);
          },
          [](TriangleMesh& mesh, const py::object& n) {
            if (n.is_none())
              mesh.vertex_normals.resize(0, 3);
            else
              mesh.vertex_normals = n.cast<MatrixX3dR>();
          })
      .def_property("colors", &ColorsToPy, &SetColors,
                    "#V x 3 uint8 RGB, or None (a copy; assign to change)")
      .def_property_readonly(
          "texture",
          [](const TriangleMesh& mesh) -> py::object {
            if (mesh.texture.empty()) return py::none();
            return RgbFromBgr(mesh.texture);
          },
          "The texture image, H x W x 3 uint8 RGB, or None")
      .def_property_readonly(
          "uvs", [](const TriangleMesh& mesh) { return mesh.uvs; },
          "#T x 2 texture coordinates (v up)")
      .def_property_readonly(
          "face_uvs", [](const TriangleMesh& mesh) { return mesh.face_uvs; },
          "#F x 3 indices into uvs")
      .def_property_readonly("num_vertices", &TriangleMesh::NumVertices)
      .def_property_readonly("num_faces", &TriangleMesh::NumFaces)
      .def_property_readonly("surface_area", &TriangleMesh::SurfaceArea, "m^2")
      .def_property_readonly(
          "bounds",
          [](const TriangleMesh& mesh) {
            return std::make_pair(mesh.MinCorner(), mesh.MaxCorner());
          },
          "(min corner, max corner), metres")
      .def("compute_normals", &TriangleMesh::ComputeVertexNormals,
           "Area-weighted vertex normals into normals.")
      .def(
          "check", [](const TriangleMesh& mesh) { mesh.Check("Mesh"); },
          "Raises ValueError on an index out of range, a NaN, or attribute "
          "sizes that disagree.")
      .def("copy", [](const TriangleMesh& mesh) { return mesh; })
      .def("__repr__", [](const TriangleMesh& mesh) {
        return fmt::format("Mesh({} vertices, {} faces{})", mesh.NumVertices(),
                           mesh.NumFaces(),
                           mesh.HasColors() ? ", colours" : "");
      });
}

}  // namespace

void BindGeometry(py::module_& m) {
  BindCamera(m);
  BindMesh(m);
  m.def(
      "eval_mesh",
      [](const TriangleMesh& predicted, const TriangleMesh& ground_truth,
         int samples, uint64_t seed) {
        MeshEvalOptions options;
        options.samples = samples;
        options.seed = seed;
        options.Check();
        MeshMetrics metrics;
        {
          py::gil_scoped_release release;
          metrics = EvaluateMesh(predicted, ground_truth, options);
        }
        return PyFromJson(metrics.ToJson());
      },
      py::arg("predicted"), py::arg("ground_truth"),
      py::arg("samples") = 200000, py::arg("seed") = 0,
      "Chamfer, P2S, S2P (mm), % of predicted samples within 1/2/5 mm and "
      "beyond 20 mm, as a dict (the CLI's eval-mesh).");
  m.def(
      "_eval_rig",
      [](const std::vector<Camera>& estimated,
         const std::vector<Camera>& truth) {
        Rig e, t;
        e.cameras = estimated;
        t.cameras = truth;
        return PyFromJson(EvaluateRig(e, t).ToJson());
      },
      py::arg("estimated"), py::arg("truth"));
  m.def(
      "render_depth",
      [](const TriangleMesh& mesh, const Camera& camera) {
        cv::Mat depth;
        {
          py::gil_scoped_release release;
          RenderOptions options;
          options.normals = false;
          options.ids = false;
          depth = RayCaster(mesh).Render(camera, options).depth_m;
        }
        return ArrayFromMat(depth);
      },
      py::arg("mesh"), py::arg("camera"),
      "The mesh's depth seen by the camera (ray cast): H x W float32, "
      "camera-z metres, 0 where no surface is hit.");
  // The conversions alone, for tests and the transfer benchmark.
  m.def(
      "_float_map_round_trip",
      [](const py::array& map) {
        return ArrayFromMat(FloatMapFromArray(map, "map"));
      },
      py::arg("map"));
  m.def("color_by_error", &ColorByError, py::arg("predicted"),
        py::arg("ground_truth"),
        "The predicted mesh coloured by its distance to the ground truth: "
        "green 0, yellow 5 mm, red 20 mm, magenta from 40 mm.");
}

}  // namespace diffustereo::python
