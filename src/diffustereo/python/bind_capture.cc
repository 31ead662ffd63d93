// Capture (from a directory or from arrays) and synthetic captures.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>

#include "diffustereo/body/body_model.h"
#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/mesh_io.h"
#include "diffustereo/python/arrays.h"
#include "diffustereo/python/bindings.h"
#include "diffustereo/python/work.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/data_dir.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo::python {

namespace {

namespace fs = std::filesystem;

// Camera index from an int (negative from the end) or a name.
int ViewIndex(const Capture& capture, const py::object& view) {
  const int n = static_cast<int>(capture.rig.cameras.size());
  if (py::isinstance<py::str>(view)) {
    const std::string name = view.cast<std::string>();
    const int i = capture.rig.Find(name);
    if (i < 0) Fail("capture: no camera named '{}'", name);
    return i;
  }
  int i = view.cast<int>();
  if (i < 0) i += n;
  if (i < 0 || i >= n)
    throw py::index_error(fmt::format("view {} of {}", i, n));
  return i;
}

Capture FromArrays(const py::sequence& images, const py::sequence& masks,
                   const std::vector<Camera>& cameras) {
  Capture capture;
  capture.rig.cameras = cameras;
  capture.rig.Check();
  const size_t n = cameras.size();
  if (images.size() != n || masks.size() != n)
    Fail("Capture.from_arrays: {} images and {} masks for {} cameras",
         images.size(), masks.size(), n);
  for (size_t i = 0; i < n; ++i) {
    const std::string name = cameras[i].name;
    capture.images.push_back(BgrFromRgb(images[i], "image of " + name));
    capture.masks.push_back(MaskFromArray(masks[i], "mask of " + name));
  }
  // Sizes and types, as reading from files would check them.
  for (size_t i = 0; i < n; ++i) {
    capture.LoadImage(static_cast<int>(i));
    capture.LoadMask(static_cast<int>(i));
  }
  return capture;
}

// Writes the capture as a directory (cameras.json, images/, masks/).
void SaveCapture(const Capture& capture, const fs::path& dir) {
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "masks");
  for (int i = 0; i < static_cast<int>(capture.rig.cameras.size()); ++i) {
    const std::string& name = capture.rig.cameras[i].name;
    const cv::Mat image = capture.images.empty()
                              ? ReadColorImage(capture.FindImage(name))
                              : capture.images[i];
    WriteImageAtomic(ImageWritePath(dir, name), image);
    if (capture.HasMask(i))
      WriteImageAtomic(MaskWritePath(dir, name),
                       capture.masks.empty()
                           ? ReadMaskImage(capture.FindMask(name))
                           : capture.masks[i]);
  }
  WriteCamerasJson(capture.rig, dir / "cameras.json");
}

void BindCaptureClass(py::module_& m) {
  py::class_<Capture>(m, "Capture", py::dynamic_attr(), R"doc(
A capture: calibrated cameras, one image and one mask per camera, and
optionally ground truth (a directory in the layout of the README).

Capture.load(path) reads cameras.json and finds the files on demand;
Capture.from_arrays(images, masks, cameras) holds RGB images (H x W x 3
uint8) and masks (H x W, non-zero = person) in memory, one copy each.)doc")
      .def_static("load", &ReadCapture, py::arg("path"),
                  "Reads PATH/cameras.json; ValueError naming the file when "
                  "it is missing or broken.")
      .def_static("from_arrays", &FromArrays, py::arg("images"),
                  py::arg("masks"), py::arg("cameras"))
      .def_property_readonly(
          "dir",
          [](const Capture& c) -> py::object {
            if (c.dir.empty()) return py::none();
            return py::module_::import("pathlib").attr("Path")(c.dir.string());
          },
          "The directory, or None for a capture in memory")
      .def_property_readonly("in_memory",
                             [](const Capture& c) { return !c.images.empty(); })
      .def_property_readonly(
          "cameras", [](const Capture& c) { return c.rig.cameras; },
          "The cameras as calibrated (a copy; distortion kept)")
      .def_property_readonly(
          "undistorted_cameras",
          [](const Capture& c) { return c.UndistortedRig().cameras; },
          "The cameras that image(), mask() and the depth maps obey")
      .def_property_readonly("names",
                             [](const Capture& c) {
                               std::vector<std::string> names;
                               for (const Camera& cam : c.rig.cameras)
                                 names.push_back(cam.name);
                               return names;
                             })
      .def("__len__", [](const Capture& c) { return c.rig.cameras.size(); })
      .def(
          "image",
          [](const Capture& c, const py::object& view) {
            return RgbFromBgr(c.LoadImage(ViewIndex(c, view)));
          },
          py::arg("view"),
          "H x W x 3 uint8 RGB of a view (index or name), undistorted")
      .def(
          "mask",
          [](const Capture& c, const py::object& view) {
            return ArrayFromMat(c.LoadMask(ViewIndex(c, view)));
          },
          py::arg("view"), "H x W uint8 mask (255 = person), undistorted")
      .def(
          "gt_depth",
          [](const Capture& c, const py::object& view) -> py::object {
            const int i = ViewIndex(c, view);
            if (c.FindGtDepth(c.rig.cameras[i].name).empty()) return py::none();
            return ArrayFromMat(c.LoadGtDepth(i));
          },
          py::arg("view"),
          "H x W float32 ground-truth depth (camera-z m, 0 = none), or None")
      .def(
          "gt_mesh",
          [](const Capture& c) -> py::object {
            if (c.GtMeshPath().empty() || !fs::exists(c.GtMeshPath()))
              return py::none();
            return py::cast(ReadMesh(c.GtMeshPath()));
          },
          "The ground-truth mesh (gt/mesh.ply), or None")
      .def("save", &SaveCapture, py::arg("path"),
           "Writes the capture as a directory: cameras.json, images/, masks/.")
      .def("__repr__", [](const Capture& c) {
        const Camera& first = c.rig.cameras.at(0);
        return fmt::format("Capture({}, {} views, {}x{})",
                           c.dir.empty() ? std::string("in memory")
                                         : "'" + c.dir.string() + "'",
                           c.rig.cameras.size(), first.width, first.height);
      });
}

}  // namespace

void BindCapture(py::module_& m) {
  BindCaptureClass(m);
  m.def(
      "read_cameras",
      [](const fs::path& path) { return ReadCamerasJson(path).cameras; },
      py::arg("path"),
      "The cameras of a cameras.json (any file name); ValueError naming the "
      "file and the camera on a bad one.");
  m.def(
      "write_cameras",
      [](const std::vector<Camera>& cameras, const fs::path& path) {
        Rig rig;
        rig.cameras = cameras;
        rig.Check();
        WriteCamerasJson(rig, path);
      },
      py::arg("cameras"), py::arg("path"),
      "Writes a cameras.json, atomically.");
  m.def(
      "_synth",
      [](const fs::path& out, SynthOptions options,
         const py::object& progress) {
        options.Check();
        LongWork work;
        const ProgressFn report = work.Progress(progress);
        if (report)
          options.progress = [report](int done, int total) {
            report(fmt::format("rendered view {}/{}", done, total),
                   static_cast<double>(done) / total);
          };
        const SynthResult result = work.Run([&] {
          std::unique_ptr<BodyModel> body;
          if (options.mesh_path.empty() && !options.mannequin)
            body = std::make_unique<BodyModel>(
                BodyModel::Load(DataDir() / "makehuman"));
          return SynthesizeCapture(body.get(), options, out);
        });
        return py::make_tuple(result.description, result.num_triangles,
                              result.rig.cameras);
      },
      py::arg("out"), py::arg("options"), py::arg("progress"));
}

}  // namespace diffustereo::python
