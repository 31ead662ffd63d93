// numpy <-> OpenCV / JSON for the Python module. Arrays handed to Python
// share the Mat's buffer (no copy); arrays taken from Python are copied once
// into a Mat that the library owns.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>

namespace diffustereo::python {

namespace py = pybind11;

// H x W (one channel) or H x W x C numpy view of `mat`, keeping it alive.
py::array ArrayFromMat(const cv::Mat& mat);
// The same for a BGR8 image, as an RGB H x W x 3 uint8 array (one copy).
py::array RgbFromBgr(const cv::Mat& bgr);

// H x W x 3 uint8 RGB -> BGR8 Mat. Throws Error naming `what` on another
// shape or type.
cv::Mat BgrFromRgb(const py::handle& array, const std::string& what);
// H x W bool or uint8 (non-zero = person) -> CV_8U 0 / 255.
cv::Mat MaskFromArray(const py::handle& array, const std::string& what);
// H x W float32 (or float64, converted) -> CV_32F.
cv::Mat FloatMapFromArray(const py::handle& array, const std::string& what);

// JSON <-> Python dicts / lists / numbers (through the json module).
py::object PyFromJson(const nlohmann::json& value);
nlohmann::json JsonFromPy(const py::handle& value);

}  // namespace diffustereo::python
