// The parts of the Python module `diffustereo._core`, one per concern.
#pragma once

#include <pybind11/pybind11.h>

namespace diffustereo::python {

namespace py = pybind11;

void BindGeometry(py::module_& m);  // Camera, Mesh, mesh files, eval_mesh
void BindOptions(py::module_& m);   // the stages' option structs
void BindCapture(py::module_& m);   // Capture, synth
void BindStages(py::module_& m);    // coarse, stereo, fuse, reconstruct, ...

}  // namespace diffustereo::python
