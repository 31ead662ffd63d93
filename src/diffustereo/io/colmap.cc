#include "diffustereo/io/colmap.h"

#include <Eigen/Geometry>
#include <charconv>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

// COLMAP pixel centres are at +0.5, ours at integers.
constexpr double kColmapPixelShift = 0.5;

struct Line {
  int number = 0;  // 1-based, for messages
  std::vector<std::string> fields;
  std::string text;  // without the line ending
};

// Lines of a COLMAP text file with '\r' stripped; comment lines ('#' first)
// are dropped, blank lines kept (an image's 2D point line may be empty).
std::vector<Line> ReadLines(const fs::path& path) {
  const std::string bytes = ReadFile(path);
  std::vector<Line> lines;
  std::istringstream in(bytes);
  std::string text;
  int number = 0;
  while (std::getline(in, text)) {
    ++number;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const size_t first = text.find_first_not_of(" \t");
    if (first != std::string::npos && text[first] == '#') continue;
    Line line;
    line.number = number;
    line.text = text;
    std::istringstream fields(text);
    std::string field;
    while (fields >> field) line.fields.push_back(field);
    lines.push_back(std::move(line));
  }
  return lines;
}

std::string Where(const fs::path& path, const Line& line) {
  return fmt::format("{}:{}", path.string(), line.number);
}

double ParseDouble(const std::string& token, const std::string& where,
                   const char* field) {
  const char* begin = token.data();
  const char* end = token.data() + token.size();
  if (begin != end && *begin == '+') ++begin;  // from_chars refuses '+'
  double value = 0;
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (ec != std::errc() || ptr != end)
    Fail("{}: cannot parse {} '{}' as a number", where, field, token);
  if (!std::isfinite(value))
    Fail("{}: {} is '{}', expected a finite number", where, field, token);
  return value;
}

long ParseInteger(const std::string& token, const std::string& where,
                  const char* field) {
  long value = 0;
  const auto [ptr, ec] =
      std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || ptr != token.data() + token.size())
    Fail("{}: cannot parse {} '{}' as an integer", where, field, token);
  return value;
}

struct ColmapCamera {
  int width = 0;
  int height = 0;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 5, 1> dist = Eigen::Matrix<double, 5, 1>::Zero();
};

// Parameter names per supported model, in COLMAP's order.
const std::map<std::string, std::vector<const char*>>& ModelParams() {
  static const auto* models =
      new std::map<std::string, std::vector<const char*>>{
          {"SIMPLE_PINHOLE", {"f", "cx", "cy"}},
          {"PINHOLE", {"fx", "fy", "cx", "cy"}},
          {"SIMPLE_RADIAL", {"f", "cx", "cy", "k"}},
          {"RADIAL", {"f", "cx", "cy", "k1", "k2"}},
          {"OPENCV", {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"}},
          {"FULL_OPENCV",
           {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5",
            "k6"}},
      };
  return *models;
}

ColmapCamera ParseCamera(const Line& line, const std::string& where) {
  const std::vector<std::string>& f = line.fields;
  if (f.size() < 4)
    Fail(
        "{}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS..., found {} "
        "fields",
        where, f.size());
  const std::string& model = f[1];
  const auto it = ModelParams().find(model);
  if (it == ModelParams().end())
    Fail(
        "{}: camera model '{}' is not supported (supported: SIMPLE_PINHOLE, "
        "PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV without k4-k6); "
        "undistort the images with `colmap image_undistorter` first",
        where, model);
  const std::vector<const char*>& names = it->second;
  if (f.size() != 4 + names.size()) {
    std::string expected;
    for (const char* n : names) expected += std::string(" ") + n;
    Fail("{}: camera model {} expects {} parameters ({}), found {}", where,
         model, names.size(), expected.substr(1), f.size() - 4);
  }
  ColmapCamera camera;
  const long width = ParseInteger(f[2], where, "WIDTH");
  const long height = ParseInteger(f[3], where, "HEIGHT");
  if (width <= 0 || height <= 0 || width > (1 << 20) || height > (1 << 20))
    Fail("{}: image size {}x{} must be positive", where, width, height);
  camera.width = static_cast<int>(width);
  camera.height = static_cast<int>(height);
  std::map<std::string, double> p;
  for (size_t i = 0; i < names.size(); ++i)
    p[names[i]] = ParseDouble(f[4 + i], where, names[i]);
  const bool single_focal = p.count("f") > 0;
  const double fx = single_focal ? p["f"] : p["fx"];
  const double fy = single_focal ? p["f"] : p["fy"];
  if (fx <= 0 || fy <= 0)
    Fail("{}: focal length must be positive (fx={}, fy={})", where, fx, fy);
  camera.K << fx, 0, p["cx"] - kColmapPixelShift,  //
      0, fy, p["cy"] - kColmapPixelShift,          //
      0, 0, 1;
  if (model == "SIMPLE_RADIAL") {
    camera.dist[0] = p["k"];
  } else if (model == "RADIAL") {
    camera.dist[0] = p["k1"];
    camera.dist[1] = p["k2"];
  } else if (model == "OPENCV" || model == "FULL_OPENCV") {
    camera.dist << p["k1"], p["k2"], p["p1"], p["p2"], 0;
    if (model == "FULL_OPENCV") {
      // Our model is OpenCV's 5-coefficient one: the rational k4-k6 terms
      // (denominator of the radial factor) must vanish.
      if (p["k4"] != 0 || p["k5"] != 0 || p["k6"] != 0)
        Fail(
            "{}: FULL_OPENCV with k4, k5, k6 = {}, {}, {}: only k1 k2 p1 p2 "
            "k3 are supported; undistort the images with `colmap "
            "image_undistorter` first",
            where, p["k4"], p["k5"], p["k6"]);
      camera.dist[4] = p["k3"];
    }
  }
  return camera;
}

// Stem-based names, falling back to the path when two stems collide.
std::vector<std::string> CameraNames(const std::vector<std::string>& names) {
  std::map<std::string, int> stem_count;
  for (const std::string& n : names) ++stem_count[fs::path(n).stem().string()];
  std::vector<std::string> out;
  for (const std::string& n : names) {
    const fs::path path(n);
    const std::string stem = path.stem().string();
    if (stem_count[stem] == 1) {
      out.push_back(stem);
      continue;
    }
    std::string flat = (path.parent_path() / path.stem()).generic_string();
    for (char& c : flat)
      if (c == '/') c = '_';
    out.push_back(flat);
  }
  return out;
}

std::string Num(double v) { return fmt::format("{:.17g}", v); }

}  // namespace

ColmapModel ReadColmapText(const fs::path& model_dir) {
  const fs::path cameras_path = model_dir / "cameras.txt";
  const fs::path images_path = model_dir / "images.txt";
  std::error_code ec;
  for (const fs::path& p : {cameras_path, images_path})
    if (!fs::is_regular_file(p, ec)) {
      const fs::path bin = fs::path(p).replace_extension(".bin");
      if (fs::is_regular_file(bin, ec))
        Fail(
            "{}: file not found, but {} exists: convert the binary model "
            "with `colmap model_converter --input_path {} --output_path {} "
            "--output_type TXT`",
            p.string(), bin.string(), model_dir.string(), model_dir.string());
      Fail("{}: file not found (expected a COLMAP text model)", p.string());
    }

  std::map<long, ColmapCamera> cameras;
  for (const Line& line : ReadLines(cameras_path)) {
    if (line.fields.empty()) continue;
    const std::string where = Where(cameras_path, line);
    const long id = ParseInteger(line.fields[0], where, "CAMERA_ID");
    if (cameras.count(id)) Fail("{}: CAMERA_ID {} appears twice", where, id);
    cameras[id] = ParseCamera(line, where);
  }

  ColmapModel model;
  std::set<long> image_ids;
  std::vector<Camera> parsed;
  const std::vector<Line> lines = ReadLines(images_path);
  for (size_t i = 0; i < lines.size(); ++i) {
    const Line& line = lines[i];
    if (line.fields.empty()) continue;  // blank lines between images
    const std::string where = Where(images_path, line);
    const std::vector<std::string>& f = line.fields;
    if (f.size() < 10)
      Fail(
          "{}: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, found "
          "{} fields",
          where, f.size());
    const long image_id = ParseInteger(f[0], where, "IMAGE_ID");
    if (!image_ids.insert(image_id).second)
      Fail("{}: IMAGE_ID {} appears twice", where, image_id);
    const double qw = ParseDouble(f[1], where, "QW");
    const double qx = ParseDouble(f[2], where, "QX");
    const double qy = ParseDouble(f[3], where, "QY");
    const double qz = ParseDouble(f[4], where, "QZ");
    Eigen::Quaterniond q(qw, qx, qy, qz);
    if (!(q.norm() > 1e-12))
      Fail("{}: quaternion (QW QX QY QZ) is zero", where);
    q.normalize();
    const Eigen::Vector3d t(ParseDouble(f[5], where, "TX"),
                            ParseDouble(f[6], where, "TY"),
                            ParseDouble(f[7], where, "TZ"));
    const long camera_id = ParseInteger(f[8], where, "CAMERA_ID");
    const auto cam = cameras.find(camera_id);
    if (cam == cameras.end())
      Fail("{}: CAMERA_ID {} is not in {}", where, camera_id,
           cameras_path.string());
    // NAME is the rest of the line (names may hold spaces).
    // Fields were split at any isspace() character; so is the NAME here.
    std::string name = line.text;
    {
      constexpr const char* kSpace = " \t\v\f\r";
      size_t pos = 0;
      for (int k = 0; k < 9 && pos != std::string::npos; ++k) {
        pos = name.find_first_not_of(kSpace, pos);
        pos = name.find_first_of(kSpace, pos);
      }
      if (pos != std::string::npos) pos = name.find_first_not_of(kSpace, pos);
      if (pos == std::string::npos) Fail("{}: missing NAME", where);
      name = name.substr(pos);
      name = name.substr(0, name.find_last_not_of(kSpace) + 1);
    }

    // The 2D point line follows (X Y POINT3D_ID triples, possibly empty).
    // Ten fields there mean it is missing and the next image came instead.
    if (i + 1 < lines.size()) {
      const Line& points = lines[++i];
      if (points.fields.size() % 3 != 0)
        Fail(
            "{}: expected the 2D point line of image '{}' (X Y POINT3D_ID "
            "triples, may be empty), found {} fields; every image line "
            "must be followed by one such line",
            Where(images_path, points), name, points.fields.size());
    }

    Camera camera;
    camera.width = cam->second.width;
    camera.height = cam->second.height;
    camera.K = cam->second.K;
    camera.dist = cam->second.dist;
    camera.R = q.toRotationMatrix();
    camera.t = t;
    parsed.push_back(camera);
    model.image_names.push_back(name);
  }
  if (parsed.empty()) Fail("{}: no images", images_path.string());

  const std::vector<std::string> names = CameraNames(model.image_names);
  for (size_t i = 0; i < parsed.size(); ++i) {
    parsed[i].name = names[i];
    if (names[i].empty())
      Fail("{}: image '{}' has an empty name", images_path.string(),
           model.image_names[i]);
  }
  model.rig.cameras = std::move(parsed);
  try {
    model.rig.Check();
  } catch (const Error& e) {
    Fail("{}: {}", model_dir.string(), e.what());
  }
  return model;
}

void WriteColmapText(const Rig& rig, const fs::path& model_dir) {
  rig.Check();
  std::string cameras =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n" +
      fmt::format("# Number of cameras: {}\n", rig.cameras.size());
  std::string images =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n" +
      fmt::format("# Number of images: {}, mean observations per image: 0\n",
                  rig.cameras.size());
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& c = rig.cameras[i];
    if (c.name.find_first_of(" \t\r\n") != std::string::npos)
      Fail("camera '{}': COLMAP image names cannot hold whitespace", c.name);
    if (std::abs(c.K(0, 1)) > 1e-9 * c.K(0, 0))
      LogWarning(
          "camera '{}': K has skew {}, which COLMAP cannot store; dropped",
          c.name, c.K(0, 1));
    const int id = static_cast<int>(i) + 1;
    const std::string pinhole = Num(c.K(0, 0)) + " " + Num(c.K(1, 1)) + " " +
                                Num(c.K(0, 2) + kColmapPixelShift) + " " +
                                Num(c.K(1, 2) + kColmapPixelShift);
    std::string line = fmt::format("{} ", id);
    if (!c.HasDistortion()) {
      line += fmt::format("PINHOLE {} {} {}", c.width, c.height, pinhole);
    } else if (c.dist[4] == 0) {
      line += fmt::format("OPENCV {} {} {} {} {} {} {}", c.width, c.height,
                          pinhole, Num(c.dist[0]), Num(c.dist[1]),
                          Num(c.dist[2]), Num(c.dist[3]));
    } else {
      // OPENCV has no k3; FULL_OPENCV with k4 = k5 = k6 = 0 is our model.
      line += fmt::format("FULL_OPENCV {} {} {} {} {} {} {} {} 0 0 0", c.width,
                          c.height, pinhole, Num(c.dist[0]), Num(c.dist[1]),
                          Num(c.dist[2]), Num(c.dist[3]), Num(c.dist[4]));
    }
    cameras += line + "\n";

    Eigen::Quaterniond q(c.R);
    q.normalize();
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // COLMAP's canonical sign
    images += fmt::format("{} {} {} {} {} {} {} {} {} {}.png\n\n", id,
                          Num(q.w()), Num(q.x()), Num(q.y()), Num(q.z()),
                          Num(c.t.x()), Num(c.t.y()), Num(c.t.z()), id, c.name);
  }
  WriteFileAtomic(model_dir / "cameras.txt", cameras);
  WriteFileAtomic(model_dir / "points3D.txt",
                  "# 3D point list with one line of data per point:\n"
                  "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as "
                  "(IMAGE_ID, POINT2D_IDX)\n"
                  "# Number of points: 0, mean track length: 0\n");
  WriteFileAtomic(model_dir / "images.txt", images);
}

}  // namespace diffustereo
