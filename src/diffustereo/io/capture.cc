#include "diffustereo/io/capture.h"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"

namespace diffustereo {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

double Number(const json& j, const std::string& where) {
  if (!j.is_number()) Fail("{}: expected a number, got {}", where, j.dump());
  return j.get<double>();
}

template <int Rows, int Cols>
Eigen::Matrix<double, Rows, Cols> Matrix(const json& obj,
                                         const std::string& key,
                                         const std::string& where) {
  if (!obj.contains(key)) Fail("{}: missing key '{}'", where, key);
  const json& j = obj[key];
  const std::string at = where + ": '" + key + "'";
  Eigen::Matrix<double, Rows, Cols> m;
  if (Cols == 1) {
    if (!j.is_array() || j.size() != Rows)
      Fail("{}: expected an array of {} numbers", at, Rows);
    for (int r = 0; r < Rows; ++r) m(r, 0) = Number(j[r], at);
    return m;
  }
  // Accept [[row], [row], ...] or a flat row-major array.
  if (j.is_array() && j.size() == Rows && j[0].is_array()) {
    for (int r = 0; r < Rows; ++r) {
      if (!j[r].is_array() || j[r].size() != Cols)
        Fail("{}: expected {} rows of {} numbers", at, Rows, Cols);
      for (int c = 0; c < Cols; ++c) m(r, c) = Number(j[r][c], at);
    }
  } else if (j.is_array() && j.size() == Rows * Cols) {
    for (int r = 0; r < Rows; ++r)
      for (int c = 0; c < Cols; ++c) m(r, c) = Number(j[r * Cols + c], at);
  } else {
    Fail("{}: expected a {}x{} matrix", at, Rows, Cols);
  }
  return m;
}

int Integer(const json& obj, const std::string& key, const std::string& where) {
  if (!obj.contains(key)) Fail("{}: missing key '{}'", where, key);
  const json& j = obj[key];
  if (!j.is_number_integer())
    Fail("{}: '{}' must be an integer, got {}", where, key, j.dump());
  const int64_t value = j.get<int64_t>();
  if (value < 0 || value > (int64_t{1} << 20))
    Fail("{}: '{}' = {} is out of range", where, key, value);
  return static_cast<int>(value);
}

fs::path FindWithExtension(const fs::path& stem_dir, const std::string& name,
                           std::initializer_list<const char*> extensions) {
  std::error_code ec;
  for (const char* ext : extensions) {
    const fs::path p = stem_dir / (name + ext);
    if (fs::is_regular_file(p, ec)) return p;
  }
  return {};
}

void CheckSize(const cv::Mat& image, const Camera& camera, const fs::path& path,
               const char* what) {
  if (image.cols != camera.width || image.rows != camera.height)
    Fail("{}: {} is {}x{} but cameras.json says camera '{}' is {}x{}",
         path.string(), what, image.cols, image.rows, camera.name, camera.width,
         camera.height);
}

cv::Mat UndistortIfNeeded(const cv::Mat& image, const Camera& camera,
                          int interpolation) {
  if (!camera.HasDistortion()) return image;
  cv::Mat K, dist, map_x, map_y, out;
  cv::eigen2cv(camera.K, K);
  cv::eigen2cv(Eigen::Matrix<double, 1, 5>(camera.dist.transpose()), dist);
  cv::initUndistortRectifyMap(K, dist, cv::Mat(), K, image.size(), CV_32FC1,
                              map_x, map_y);
  cv::remap(image, out, map_x, map_y, interpolation, cv::BORDER_CONSTANT);
  return out;
}

}  // namespace

Rig ParseCamerasJson(const std::string& text, const std::string& what) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {  // also number overflow (406)
    Fail("{}: invalid JSON ({})", what, e.what());
  }
  if (!root.is_object() || !root.contains("cameras") ||
      !root["cameras"].is_array())
    Fail("{}: expected an object with an array 'cameras'", what);
  Rig rig;
  int index = 0;
  for (const json& cam : root["cameras"]) {
    std::string where = fmt::format("{}: camera #{}", what, index++);
    if (!cam.is_object()) Fail("{}: expected an object", where);
    Camera camera;
    if (!cam.contains("name") || !cam["name"].is_string())
      Fail("{}: missing string 'name'", where);
    camera.name = cam["name"].get<std::string>();
    where = fmt::format("{}: camera '{}'", what, camera.name);
    camera.width = Integer(cam, "width", where);
    camera.height = Integer(cam, "height", where);
    camera.K = Matrix<3, 3>(cam, "K", where);
    camera.R = Matrix<3, 3>(cam, "R", where);
    camera.t = Matrix<3, 1>(cam, "t", where);
    if (cam.contains("dist") && !cam["dist"].is_null()) {
      const json& d = cam["dist"];
      if (!d.is_array() || d.size() < 4 || d.size() > 5)
        Fail("{}: 'dist' must be [k1, k2, p1, p2] or [k1, k2, p1, p2, k3]",
             where);
      for (size_t i = 0; i < d.size(); ++i)
        camera.dist[i] = Number(d[i], where + ": 'dist'");
    }
    try {
      camera.Check();
    } catch (const Error& e) {
      Fail("{}: {}", what, e.what());
    }
    rig.cameras.push_back(camera);
  }
  try {
    rig.Check();
  } catch (const Error& e) {
    Fail("{}: {}", what, e.what());
  }
  return rig;
}

Rig ReadCamerasJson(const fs::path& path) {
  return ParseCamerasJson(ReadFile(path), path.string());
}

void WriteCamerasJson(const Rig& rig, const fs::path& path) {
  json cameras = json::array();
  for (const Camera& c : rig.cameras) {
    json cam;
    cam["name"] = c.name;
    cam["width"] = c.width;
    cam["height"] = c.height;
    for (const auto& [key, m] :
         {std::pair<const char*, const Eigen::Matrix3d*>{"K", &c.K},
          {"R", &c.R}}) {
      json rows = json::array();
      for (int r = 0; r < 3; ++r)
        rows.push_back({(*m)(r, 0), (*m)(r, 1), (*m)(r, 2)});
      cam[key] = rows;
    }
    cam["t"] = {c.t.x(), c.t.y(), c.t.z()};
    if (c.HasDistortion())
      cam["dist"] = {c.dist[0], c.dist[1], c.dist[2], c.dist[3], c.dist[4]};
    cameras.push_back(cam);
  }
  json root;
  root["version"] = 1;
  root["cameras"] = cameras;
  WriteFileAtomic(path, root.dump(2) + "\n");
}

fs::path FindImageFile(const fs::path& dir, const std::string& name) {
  return FindWithExtension(dir, name, {".png", ".jpg", ".jpeg"});
}

fs::path Capture::FindImage(const std::string& name) const {
  if (dir.empty()) return {};
  return FindImageFile(dir / "images", name);
}

fs::path Capture::FindMask(const std::string& name) const {
  if (dir.empty()) return {};
  return FindImageFile(dir / "masks", name);
}

fs::path Capture::FindGtDepth(const std::string& name) const {
  if (dir.empty()) return {};
  return FindWithExtension(dir / "gt" / "depth", name,
                           {".tiff", ".tif", ".npy"});
}

bool Capture::HasMask(int index) const {
  if (!masks.empty()) return true;
  return !FindMask(rig.cameras.at(index).name).empty();
}

namespace {

// An in-memory image or mask of camera `index`, checked like a file.
cv::Mat InMemory(const std::vector<cv::Mat>& mats, const Rig& rig, int index,
                 int type, const char* what) {
  const Camera& camera = rig.cameras.at(index);
  if (static_cast<int>(mats.size()) != static_cast<int>(rig.cameras.size()))
    Fail("capture in memory: {} {}s for {} cameras", mats.size(), what,
         rig.cameras.size());
  const cv::Mat& mat = mats[index];
  if (mat.type() != type)
    Fail("capture in memory: the {} of camera '{}' has OpenCV type {}, not {}",
         what, camera.name, mat.type(), type);
  CheckSize(mat, camera, fmt::format("capture in memory ({})", camera.name),
            what);
  return mat.clone();  // callers may write into what they load
}

}  // namespace

cv::Mat Capture::LoadImage(int index) const {
  const Camera& camera = rig.cameras.at(index);
  if (!images.empty())
    return UndistortIfNeeded(InMemory(images, rig, index, CV_8UC3, "image"),
                             camera, cv::INTER_LINEAR);
  const fs::path path = FindImage(camera.name);
  if (path.empty())
    Fail("{}: no image for camera '{}' (looked for {}.png|jpg)",
         (dir / "images").string(), camera.name, camera.name);
  const cv::Mat image = ReadColorImage(path);
  CheckSize(image, camera, path, "image");
  return UndistortIfNeeded(image, camera, cv::INTER_LINEAR);
}

cv::Mat Capture::LoadMask(int index) const {
  const Camera& camera = rig.cameras.at(index);
  if (!masks.empty())
    return UndistortIfNeeded(InMemory(masks, rig, index, CV_8UC1, "mask"),
                             camera, cv::INTER_NEAREST);
  const fs::path path = FindMask(camera.name);
  if (path.empty())
    Fail("{}: no mask for camera '{}' (looked for {}.png|jpg)",
         (dir / "masks").string(), camera.name, camera.name);
  const cv::Mat mask = ReadMaskImage(path);
  CheckSize(mask, camera, path, "mask");
  return UndistortIfNeeded(mask, camera, cv::INTER_NEAREST);
}

cv::Mat Capture::LoadGtDepth(int index) const {
  const Camera& camera = rig.cameras.at(index);
  const fs::path path = FindGtDepth(camera.name);
  if (path.empty())
    Fail("{}: no ground-truth depth for camera '{}'",
         (dir / "gt" / "depth").string(), camera.name);
  const cv::Mat depth = ReadFloatMap(path);
  CheckSize(depth, camera, path, "depth map");
  return UndistortIfNeeded(depth, camera, cv::INTER_NEAREST);
}

Rig Capture::UndistortedRig() const {
  return refined_rig.cameras.empty() ? GivenUndistortedRig() : refined_rig;
}

Rig Capture::GivenUndistortedRig() const {
  Rig out = rig;
  for (Camera& c : out.cameras) c = c.Undistorted();
  return out;
}

fs::path RefinedCamerasPath(const fs::path& workdir) {
  return workdir / "cameras_refined.json";
}

void SetRefinedRig(Rig refined, const std::string& what, Capture* capture) {
  try {
    refined.Check();
  } catch (const Error& e) {
    Fail("{}: {}", what, e.what());
  }
  const std::vector<Camera>& given = capture->rig.cameras;
  if (refined.cameras.size() != given.size())
    Fail("{}: {} cameras, but the capture has {}", what, refined.cameras.size(),
         given.size());
  for (size_t i = 0; i < given.size(); ++i) {
    const Camera& r = refined.cameras[i];
    const Camera& g = given[i];
    if (r.name != g.name)
      Fail("{}: camera {} is '{}', but the capture's is '{}'", what, i, r.name,
           g.name);
    if (r.width != g.width || r.height != g.height)
      Fail("{}: camera '{}' is {}x{}, but the capture's is {}x{}", what, r.name,
           r.width, r.height, g.width, g.height);
    if (r.HasDistortion())
      Fail("{}: camera '{}' has distortion; a refined rig is undistorted", what,
           r.name);
  }
  capture->refined_rig = std::move(refined);
}

bool UseRefinedRig(const fs::path& path, Capture* capture) {
  capture->refined_rig = Rig();
  if (!fs::exists(path)) return false;
  SetRefinedRig(ReadCamerasJson(path), path.string(), capture);
  return true;
}

Capture ReadCapture(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    Fail("{}: capture directory not found", dir.string());
  Capture capture;
  capture.dir = dir;
  capture.rig = ReadCamerasJson(dir / "cameras.json");
  return capture;
}

fs::path ImageWritePath(const fs::path& dir, const std::string& name) {
  return dir / "images" / (name + ".png");
}

fs::path MaskWritePath(const fs::path& dir, const std::string& name) {
  return dir / "masks" / (name + ".png");
}

fs::path GtDepthWritePath(const fs::path& dir, const std::string& name) {
  return dir / "gt" / "depth" / (name + ".tiff");
}

}  // namespace diffustereo
