#include "diffustereo/python/arrays.h"

#include <opencv2/imgproc.hpp>

#include "diffustereo/util/error.h"

namespace diffustereo::python {

namespace {

py::dtype DtypeOf(int depth) {
  switch (depth) {
    case CV_8U:
      return py::dtype::of<uint8_t>();
    case CV_16U:
      return py::dtype::of<uint16_t>();
    case CV_32S:
      return py::dtype::of<int32_t>();
    case CV_32F:
      return py::dtype::of<float>();
    case CV_64F:
      return py::dtype::of<double>();
    default:
      throw InternalError("ArrayFromMat: unsupported OpenCV depth");
  }
}

// A C-contiguous numpy array of `dtype` with `ndim` dimensions (the last of
// size `channels` when ndim is 3), or Error naming `what`.
py::array Require(const py::handle& handle, const py::dtype& dtype, int ndim,
                  int channels, const std::string& what) {
  if (handle.is_none()) Fail("{}: None instead of an array", what);
  py::array array = py::array::ensure(handle);
  if (!array) Fail("{}: not an array", what);
  if (array.ndim() != ndim || (ndim == 3 && array.shape(2) != channels)) {
    std::string shape;
    for (py::ssize_t i = 0; i < array.ndim(); ++i)
      shape += (i ? " x " : "") + std::to_string(array.shape(i));
    Fail("{}: shape ({}) is not {}", what, shape,
         ndim == 3 ? fmt::format("H x W x {}", channels) : "H x W");
  }
  if (!array.dtype().is(dtype))
    Fail("{}: dtype {} is not {}", what,
         array.dtype().attr("name").cast<std::string>(),
         dtype.attr("name").cast<std::string>());
  return py::array::ensure(array, py::array::c_style);
}

}  // namespace

py::array ArrayFromMat(const cv::Mat& mat) {
  DS_CHECK(!mat.empty());
  const cv::Mat m = mat.isContinuous() ? mat : mat.clone();
  auto* owner = new cv::Mat(m);
  py::capsule keep(owner, [](void* p) { delete static_cast<cv::Mat*>(p); });
  const py::ssize_t item = static_cast<py::ssize_t>(m.elemSize1());
  if (m.channels() == 1)
    return py::array(DtypeOf(m.depth()), {m.rows, m.cols},
                     {m.cols * item, item}, m.data, keep);
  const py::ssize_t c = m.channels();
  return py::array(DtypeOf(m.depth()),
                   {py::ssize_t{m.rows}, py::ssize_t{m.cols}, c},
                   {m.cols * c * item, c * item, item}, m.data, keep);
}

py::array RgbFromBgr(const cv::Mat& bgr) {
  DS_CHECK(bgr.type() == CV_8UC3);
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return ArrayFromMat(rgb);
}

namespace {

// A Mat header over the data of `array` (no copy; valid while it lives).
cv::Mat ViewOf(const py::array& array, int type) {
  return cv::Mat(static_cast<int>(array.shape(0)),
                 static_cast<int>(array.shape(1)), type,
                 const_cast<void*>(array.data()));
}

// An H x W array of `T`, converted first when its dtype is `From`.
template <typename T, typename From>
py::array Require2d(const py::handle& handle, const std::string& what) {
  py::array any = py::array::ensure(handle);
  if (any && any.dtype().is(py::dtype::of<From>()))
    any = any.attr("astype")(py::dtype::of<T>());
  return Require(any ? py::handle(any) : handle, py::dtype::of<T>(), 2, 1,
                 what);
}

}  // namespace

cv::Mat BgrFromRgb(const py::handle& handle, const std::string& what) {
  const py::array a = Require(handle, py::dtype::of<uint8_t>(), 3, 3, what);
  cv::Mat bgr;
  cv::cvtColor(ViewOf(a, CV_8UC3), bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

cv::Mat MaskFromArray(const py::handle& handle, const std::string& what) {
  const py::array a = Require2d<uint8_t, bool>(handle, what);
  return ViewOf(a, CV_8UC1) != 0;  // 0 / 255, a new buffer
}

cv::Mat FloatMapFromArray(const py::handle& handle, const std::string& what) {
  const py::array a = Require2d<float, double>(handle, what);
  cv::Mat map = ViewOf(a, CV_32F).clone();
  if (!cv::checkRange(map)) Fail("{}: NaN or infinite values", what);
  return map;
}

py::object PyFromJson(const nlohmann::json& value) {
  return py::module_::import("json").attr("loads")(value.dump());
}

nlohmann::json JsonFromPy(const py::handle& value) {
  const std::string text =
      py::module_::import("json").attr("dumps")(value).cast<std::string>();
  return nlohmann::json::parse(text);
}

}  // namespace diffustereo::python
