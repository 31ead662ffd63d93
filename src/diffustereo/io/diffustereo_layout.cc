#include "diffustereo/io/diffustereo_layout.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "diffustereo/io/capture.h"
#include "diffustereo/io/image.h"
#include "diffustereo/io/npy.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"

namespace diffustereo {

namespace {

// Extensions Capture::FindImage / FindMask look for.
const std::vector<std::string> kCaptureExtensions = {".png", ".jpg", ".jpeg"};

bool IsDirectory(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

void RemoveIfExists(const fs::path& p) {
  std::error_code ec;
  fs::remove(p, ec);
  if (ec) Fail("{}: cannot remove stale file ({})", p.string(), ec.message());
}

// An old cameras.json would make a half-finished import look complete.
void PrepareOutput(const fs::path& out_dir) {
  std::error_code ec;
  if (fs::exists(out_dir, ec) && !IsDirectory(out_dir))
    Fail("{}: output exists and is not a directory", out_dir.string());
  fs::create_directories(out_dir, ec);
  if (ec)
    Fail("{}: cannot create output directory ({})", out_dir.string(),
         ec.message());
  RemoveIfExists(out_dir / "cameras.json");
}

// `dir`/<stem><ext> for the first existing extension, or "".
fs::path FindByStem(const fs::path& dir, const std::string& stem) {
  for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG"}) {
    const fs::path p = dir / (stem + ext);
    if (IsFile(p)) return p;
  }
  return {};
}

// Decodes `source` (Error if it cannot), checks its size against `camera`
// when `size_from` names where the expected size comes from, and puts it at
// OUT/images/<name>.<ext>. Returns the decoded image.
cv::Mat ImportImage(const fs::path& source, const Camera& camera,
                    const char* size_from, const fs::path& out_dir) {
  const cv::Mat image = ReadColorImage(source);
  if (size_from != nullptr &&
      (image.cols != camera.width || image.rows != camera.height))
    Fail("{}: image is {}x{} but {} says camera '{}' is {}x{}", source.string(),
         image.cols, image.rows, size_from, camera.name, camera.width,
         camera.height);
  const std::string ext = LowerExtension(source);
  const bool keep_bytes =
      std::find(kCaptureExtensions.begin(), kCaptureExtensions.end(), ext) !=
      kCaptureExtensions.end();
  // Capture only looks for lower-case .png/.jpg/.jpeg: other formats are
  // re-encoded losslessly as PNG.
  const fs::path target = fs::path(ImageWritePath(out_dir, camera.name))
                              .replace_extension(keep_bytes ? ext : ".png");
  if (keep_bytes) {
    WriteFileAtomic(target, ReadFile(source));
  } else {
    WriteImageAtomic(target, image);
  }
  // A stale image of another extension could be found before this one.
  for (const std::string& other : kCaptureExtensions) {
    const fs::path p = fs::path(target).replace_extension(other);
    if (p != target) RemoveIfExists(p);
  }
  return image;
}

// Thresholds `source` (empty: none) to 0/255 and writes OUT/masks/<name>.png.
// Returns whether a mask was written.
bool ImportMask(const fs::path& source, const Camera& camera,
                const fs::path& out_dir, const std::string& looked_for) {
  const fs::path target = MaskWritePath(out_dir, camera.name);
  if (source.empty()) {
    LogWarning("camera '{}': no mask (looked for {}); continuing without",
               camera.name, looked_for);
    // Do not leave a previous import's mask behind for this camera.
    for (const std::string& ext : kCaptureExtensions)
      RemoveIfExists(fs::path(target).replace_extension(ext));
    return false;
  }
  const cv::Mat mask = ReadMaskImage(source);
  if (mask.cols != camera.width || mask.rows != camera.height)
    Fail("{}: mask is {}x{} but camera '{}' is {}x{}", source.string(),
         mask.cols, mask.rows, camera.name, camera.width, camera.height);
  WriteImageAtomic(target, mask);
  for (const std::string& ext : kCaptureExtensions)
    if (ext != ".png") RemoveIfExists(fs::path(target).replace_extension(ext));
  return true;
}

// The camera a rows-bottom-up K describes, with the world mirrored in x:
// flipping the rows flips the camera's y axis, and mirroring the world
// keeps R a rotation.
Camera FromRowsUp(const Camera& c) {
  Camera out = c;
  out.K(1, 2) = c.height - c.K(1, 2);
  const Eigen::Matrix3d flip_y = Eigen::Vector3d(1, -1, 1).asDiagonal();
  const Eigen::Matrix3d mirror_x = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  out.R = flip_y * c.R * mirror_x;
  out.t = flip_y * c.t;
  return out;
}

// Picks the row convention: asked for, or the one whose cameras the masks
// agree with (clearly better, else OpenCV's).
Rig ResolveRows(const Rig& as_stored, const std::vector<cv::Mat>& masks,
                RowConvention rows, RowConvention* used) {
  Rig rows_up = as_stored;
  for (Camera& c : rows_up.cameras) c = FromRowsUp(c);
  *used = rows == RowConvention::kRowsUp ? RowConvention::kRowsUp
                                         : RowConvention::kOpenCv;
  if (rows == RowConvention::kOpenCv) return as_stored;
  if (rows == RowConvention::kRowsUp) return rows_up;
  const bool all_masks = std::all_of(
      masks.begin(), masks.end(), [](const cv::Mat& m) { return !m.empty(); });
  if (!all_masks) {
    LogWarning(
        "no masks for every view: reading K as OpenCV intrinsics (if the "
        "data were rendered with rows bottom-up, pass --rows rows-up)");
    return as_stored;
  }
  const double opencv = SilhouetteAgreement(as_stored, masks);
  const double up = SilhouetteAgreement(rows_up, masks);
  LogInfo(
      "masks covered by the visual hull: {:.0f} % reading K as OpenCV "
      "intrinsics, {:.0f} % with image rows bottom-up",
      100 * opencv, 100 * up);
  const bool choose_up = up > 0.6 && up > opencv + 0.1;
  if (choose_up)
    LogInfo(
        "K is for image rows bottom-up (DiffuStereo's taichi_intrinsic, "
        "DeepMultiCap's infer_reverse): imported so, in a world mirrored in "
        "x");
  if (std::max(opencv, up) < 0.6)
    LogWarning(
        "the masks agree with neither reading of the cameras (best {:.0f} % "
        "covered): check the calibration and the masks",
        100 * std::max(opencv, up));
  if (choose_up) *used = RowConvention::kRowsUp;
  return choose_up ? rows_up : as_stored;
}

std::string ShapeString(const std::vector<size_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i)
    s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

bool IsInteger(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) {
    return std::isdigit(c);
  });
}

// "2" < "10" for integer names.
bool NumericLess(const std::string& a, const std::string& b) {
  const std::string sa = a.substr(std::min(a.find_first_not_of('0'), a.size()));
  const std::string sb = b.substr(std::min(b.find_first_not_of('0'), b.size()));
  if (sa.size() != sb.size()) return sa.size() < sb.size();
  if (sa != sb) return sa < sb;
  return a < b;
}

std::string JoinQuoted(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "'" : ", '") + n + "'";
  return s;
}

fs::path FindColmapModel(const fs::path& src) {
  const std::vector<fs::path> candidates = {src, src / "sparse" / "0",
                                            src / "sparse"};
  for (const fs::path& dir : candidates)
    if (IsFile(dir / "cameras.txt") && IsFile(dir / "images.txt")) return dir;
  // Let ReadColmapText explain a half or binary model.
  for (const fs::path& dir : candidates)
    if (IsFile(dir / "cameras.txt") || IsFile(dir / "images.txt") ||
        IsFile(dir / "cameras.bin"))
      return dir;
  Fail("{}: no COLMAP text model (cameras.txt + images.txt) in {}, {} or {}",
       src.string(), candidates[0].string(), candidates[1].string(),
       candidates[2].string());
}

}  // namespace

RowConvention ParseRowConvention(const std::string& name) {
  if (name == "auto") return RowConvention::kAuto;
  if (name == "opencv") return RowConvention::kOpenCv;
  if (name == "rows-up") return RowConvention::kRowsUp;
  Fail("--rows must be 'auto', 'opencv' or 'rows-up', got '{}'", name);
}

double SilhouetteAgreement(const Rig& rig, const std::vector<cv::Mat>& masks) {
  DS_CHECK(masks.size() == rig.cameras.size());
  // The point nearest all optical axes.
  const Eigen::Vector3d center = ComputeRingLayout(rig).subject_center;
  double nearest = 1e30;
  for (const Camera& c : rig.cameras)
    nearest = std::min(nearest, (c.Center() - center).norm());
  if (!std::isfinite(center.norm()) || !(nearest > 0)) return 0;
  constexpr int kN = 96;
  const double half = 0.8 * nearest, voxel = 2 * half / kN;
  std::vector<cv::Mat> splats;
  for (const cv::Mat& m : masks)
    splats.push_back(cv::Mat::zeros(m.size(), CV_8U));
  int carved = 0;
  for (int i = 0; i < kN; ++i)
    for (int j = 0; j < kN; ++j)
      for (int k = 0; k < kN; ++k) {
        const Eigen::Vector3d p = center +
                                  voxel * (Eigen::Vector3d(i, j, k) +
                                           Eigen::Vector3d::Constant(0.5)) -
                                  Eigen::Vector3d::Constant(half);
        bool inside = true;
        for (size_t v = 0; v < masks.size() && inside; ++v) {
          const Camera& c = rig.cameras[v];
          if (c.CamFromWorld(p).z() <= 1e-6) {
            inside = false;
            break;
          }
          const Eigen::Vector2d uv = c.Project(p);
          const int x = static_cast<int>(std::lround(uv.x()));
          const int y = static_cast<int>(std::lround(uv.y()));
          inside = x >= 0 && y >= 0 && x < masks[v].cols && y < masks[v].rows &&
                   masks[v].at<uint8_t>(y, x) != 0;
        }
        if (!inside) continue;
        ++carved;
        for (size_t v = 0; v < masks.size(); ++v) {
          const Camera& c = rig.cameras[v];
          const Eigen::Vector2d uv = c.Project(p);
          const int r = static_cast<int>(
              std::ceil(0.5 * c.FocalX() * voxel / c.CamFromWorld(p).z()));
          const cv::Rect box =
              cv::Rect(static_cast<int>(uv.x()) - r,
                       static_cast<int>(uv.y()) - r, 2 * r + 1, 2 * r + 1) &
              cv::Rect(0, 0, masks[v].cols, masks[v].rows);
          if (box.area() > 0) splats[v](box).setTo(255);
        }
      }
  if (carved == 0) return 0;
  double worst = 1;
  for (size_t v = 0; v < masks.size(); ++v) {
    const int area = cv::countNonZero(masks[v]);
    if (area == 0) return 0;
    worst = std::min(
        worst,
        static_cast<double>(cv::countNonZero(splats[v] & masks[v])) / area);
  }
  return worst;
}

namespace {

// The images (and masks) of one frame of a COLMAP model into `out_dir`.
void ImportColmapFrame(const ColmapModel& model, const fs::path& model_dir,
                       const fs::path& image_dir, const fs::path& mask_dir,
                       const fs::path& out_dir) {
  const std::string size_from = (model_dir / "cameras.txt").string();
  PrepareOutput(out_dir);
  int masks = 0;
  for (size_t i = 0; i < model.rig.cameras.size(); ++i) {
    const Camera& camera = model.rig.cameras[i];
    const std::string& name = model.image_names[i];
    const fs::path image_path = image_dir / name;
    if (!IsFile(image_path))
      Fail("{}: image '{}' of {} not found (camera '{}')", image_path.string(),
           name, (model_dir / "images.txt").string(), camera.name);
    ImportImage(image_path, camera, size_from.c_str(), out_dir);

    const fs::path name_path(name);
    const std::string without_ext =
        (name_path.parent_path() / name_path.stem()).string();
    std::vector<fs::path> candidates;
    for (const std::string& ext : kCaptureExtensions)
      candidates.push_back(mask_dir / (without_ext + ext));
    candidates.push_back(mask_dir / (name + ".png"));
    candidates.push_back(mask_dir / name);
    for (const std::string& ext : kCaptureExtensions)
      candidates.push_back(mask_dir / (camera.name + ext));
    fs::path mask_path;
    for (const fs::path& c : candidates)
      if (IsFile(c)) {
        mask_path = c;
        break;
      }
    masks += ImportMask(mask_path, camera, out_dir,
                        (mask_dir / without_ext).string() + ".png|jpg")
                 ? 1
                 : 0;
  }
  WriteCamerasJson(model.rig, out_dir / "cameras.json");
  LogInfo("imported {} cameras ({} with masks) from {} into {}",
          model.rig.cameras.size(), masks, image_dir.string(),
          out_dir.string());
}

// SEQ/sequence.json, as synth-sequence writes it (frames, fps, source).
void WriteSequenceJson(const fs::path& out,
                       const std::vector<std::string>& frames, double fps,
                       const fs::path& source) {
  nlohmann::json info;
  info["frames"] = frames;
  info["fps"] = fps;
  info["source"] = source.string();
  WriteFileAtomic(out / "sequence.json", info.dump(2) + "\n");
}

// Subfolders of `dir` that `usable` accepts, in natural order.
std::vector<std::string> FrameFolders(
    const fs::path& dir, const std::function<bool(const fs::path&)>& usable) {
  std::vector<std::string> frames;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.is_directory() && usable(entry.path()))
      frames.push_back(entry.path().filename().string());
  std::sort(frames.begin(), frames.end(), NaturalLess);
  return frames;
}

// Imports every frame not imported by an earlier run (no
// OUT/<frame>/cameras.json yet), then writes OUT/sequence.json.
void ImportFrames(const std::vector<std::string>& frames, const fs::path& src,
                  const fs::path& out, double fps,
                  const std::function<void(const std::string&)>& import) {
  fs::create_directories(out);
  int skipped = 0;
  for (const std::string& frame : frames) {
    if (IsFile(out / frame / "cameras.json")) {
      ++skipped;
      continue;
    }
    import(frame);
  }
  WriteSequenceJson(out, frames, fps, src);
  LogInfo("imported a sequence of {} frames ({} done earlier) into {}",
          frames.size(), skipped, out.string());
}

}  // namespace

void ImportColmap(const fs::path& src, const fs::path& out_dir) {
  const fs::path model_dir = FindColmapModel(src);
  ImportColmapFrame(ReadColmapText(model_dir), model_dir, src / "images",
                    src / "masks", out_dir);
}

void ImportColmapSequence(const fs::path& src, const fs::path& out,
                          double fps) {
  const fs::path model_dir = FindColmapModel(src);
  const ColmapModel model = ReadColmapText(model_dir);
  const fs::path frames_dir = src / "frames";
  if (!IsDirectory(frames_dir))
    Fail(
        "{}: not found; a COLMAP sequence has one model and the images of "
        "every frame in frames/<frame>/images/ (masks in "
        "frames/<frame>/masks/)",
        frames_dir.string());
  const std::vector<std::string> frames = FrameFolders(
      frames_dir, [](const fs::path& p) { return IsDirectory(p / "images"); });
  if (frames.empty())
    Fail("{}: no frame folder with an images/ folder", frames_dir.string());
  ImportFrames(frames, src, out, fps, [&](const std::string& frame) {
    ImportColmapFrame(model, model_dir, frames_dir / frame / "images",
                      frames_dir / frame / "masks", out / frame);
  });
}

void ImportOptions::Check() const {
  if (subject.find('/') != std::string::npos ||
      subject.find('\\') != std::string::npos || subject == ".." ||
      subject == ".")
    Fail("import: subject '{}' must be a folder name of SRC/img", subject);
}

namespace {

constexpr char kIntrinsic[] = "_intrinsic.npy";

// One subject's folders of the DiffuStereo layout.
struct SubjectLayout {
  std::string subject;
  fs::path img_dir;    // SRC/img/<subject>
  fs::path mask_dir;   // SRC/mask/<subject> (may be missing)
  fs::path param_dir;  // SRC/parameter/<subject>
};

// The subject `wanted` (empty: the only one) of SRC/img; Error if there is
// none, it is not there, or several are and none is chosen.
std::string FindSubject(const fs::path& src, const std::string& wanted) {
  const fs::path img_root = src / "img";
  if (!IsDirectory(img_root))
    Fail(
        "{}: not found; expected the DiffuStereo layout img/<subject>/"
        "<view>.jpg|png, mask/<subject>/..., parameter/<subject>/"
        "<view>_intrinsic.npy|_extrinsic.npy",
        img_root.string());
  std::vector<std::string> subjects;
  for (const auto& entry : fs::directory_iterator(img_root))
    if (entry.is_directory())
      subjects.push_back(entry.path().filename().string());
  std::sort(subjects.begin(), subjects.end());
  if (subjects.empty())
    Fail("{}: no subject folders (expected img/<subject>/<view>.jpg|png)",
         img_root.string());
  std::string subject = wanted;
  if (subject.empty()) {
    if (subjects.size() > 1)
      Fail("{}: {} subjects ({}); choose one with --subject", src.string(),
           subjects.size(), JoinQuoted(subjects));
    subject = subjects[0];
  } else if (std::find(subjects.begin(), subjects.end(), subject) ==
             subjects.end()) {
    Fail("{}: no subject '{}' (found {})", img_root.string(), subject,
         JoinQuoted(subjects));
  }
  return subject;
}

// The folders of `subject`; Error without parameters, a warning without
// masks.
SubjectLayout LocateSubject(const fs::path& src, const std::string& subject) {
  SubjectLayout layout;
  layout.subject = subject;
  layout.img_dir = src / "img" / subject;
  layout.mask_dir = src / "mask" / subject;
  layout.param_dir = src / "parameter" / subject;
  if (!IsDirectory(layout.param_dir))
    Fail(
        "{}: not found; expected <view>_intrinsic.npy and "
        "<view>_extrinsic.npy for subject '{}'",
        layout.param_dir.string(), subject);
  if (!IsDirectory(layout.mask_dir))
    LogWarning("{}: no mask folder; importing without masks",
               layout.mask_dir.string());
  return layout;
}

// The views: every <view>_intrinsic.npy of `param_dir`, in numeric order
// when all names are integers, else lexicographic.
std::vector<std::string> FindViews(const fs::path& param_dir) {
  const std::string suffix = kIntrinsic;
  std::vector<std::string> views;
  for (const auto& entry : fs::directory_iterator(param_dir)) {
    const std::string file = entry.path().filename().string();
    if (entry.is_regular_file() && file.size() > suffix.size() &&
        file.compare(file.size() - suffix.size(), suffix.size(), suffix) == 0)
      views.push_back(file.substr(0, file.size() - suffix.size()));
  }
  if (views.empty())
    Fail("{}: no <view>_intrinsic.npy files", param_dir.string());
  if (std::all_of(views.begin(), views.end(), IsInteger)) {
    std::sort(views.begin(), views.end(), NumericLess);
  } else {
    std::sort(views.begin(), views.end());
  }
  return views;
}

// A 3x3 K; Error naming the file for another shape.
NpyArray ReadIntrinsic(const fs::path& intrinsic_path) {
  const NpyArray intrinsic = ReadNpy(intrinsic_path);
  if (intrinsic.shape != std::vector<size_t>{3, 3})
    Fail("{}: expected a 3x3 intrinsic matrix, got shape {}",
         intrinsic_path.string(), ShapeString(intrinsic.shape));
  return intrinsic;
}

// A 3x4 world->camera [R|t], or 4x4 with last row [0 0 0 1]; Error naming
// the file otherwise.
NpyArray ReadExtrinsic(const fs::path& extrinsic_path) {
  const NpyArray extrinsic = ReadNpy(extrinsic_path);
  const bool is_3x4 = extrinsic.shape == std::vector<size_t>{3, 4};
  const bool is_4x4 = extrinsic.shape == std::vector<size_t>{4, 4};
  if (is_4x4) {
    const double* last = extrinsic.data.data() + 12;
    if (last[0] != 0 || last[1] != 0 || last[2] != 0 || last[3] != 1)
      Fail(
          "{}: expected a 3x4 world->camera [R|t] matrix, or 4x4 with "
          "last row [0 0 0 1]; got shape (4, 4) with last row [{} {} {} "
          "{}]",
          extrinsic_path.string(), last[0], last[1], last[2], last[3]);
  } else if (!is_3x4) {
    Fail(
        "{}: expected a 3x4 world->camera [R|t] matrix (or 4x4 with last "
        "row [0 0 0 1]), got shape {}",
        extrinsic_path.string(), ShapeString(extrinsic.shape));
  }
  return extrinsic;
}

// Camera `view` from its K and [R|t] (row-major), sized like its image;
// Error naming the parameter files when it is not a valid camera.
Camera ViewCamera(const std::string& view, const NpyArray& intrinsic,
                  const NpyArray& extrinsic, const fs::path& image_path,
                  const fs::path& intrinsic_path,
                  const fs::path& extrinsic_path) {
  Camera camera;
  camera.name = view;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      camera.K(r, c) = intrinsic.data[3 * r + c];
      camera.R(r, c) = extrinsic.data[4 * r + c];
    }
  for (int r = 0; r < 3; ++r) camera.t[r] = extrinsic.data[4 * r + 3];
  // The size comes from the image itself.
  const cv::Mat image = ReadColorImage(image_path);
  camera.width = image.cols;
  camera.height = image.rows;
  try {
    camera.Check();
  } catch (const Error& e) {
    Fail("{} / {}: {}", intrinsic_path.string(),
         extrinsic_path.filename().string(), e.what());
  }
  return camera;
}

// A view as imported: its camera (K as stored) and its mask as written
// (empty without one).
struct ImportedView {
  Camera camera;
  bool has_mask = false;
  cv::Mat mask;
};

// Reads and checks the parameters and image of `view`, and writes its image
// and mask into `out_dir`.
ImportedView ImportView(const SubjectLayout& layout, const std::string& view,
                        const fs::path& out_dir) {
  const fs::path intrinsic_path = layout.param_dir / (view + kIntrinsic);
  const fs::path extrinsic_path = layout.param_dir / (view + "_extrinsic.npy");
  RequireFile(extrinsic_path,
              fmt::format("extrinsic of view '{}' (3x4 world->camera [R|t], "
                          "beside {})",
                          view, intrinsic_path.filename().string()));
  const NpyArray intrinsic = ReadIntrinsic(intrinsic_path);
  const NpyArray extrinsic = ReadExtrinsic(extrinsic_path);

  const fs::path image_path = FindByStem(layout.img_dir, view);
  if (image_path.empty())
    Fail("{}: no image for view '{}' (has {}; looked for {}.jpg|png)",
         layout.img_dir.string(), view, intrinsic_path.filename().string(),
         view);

  ImportedView imported;
  imported.camera = ViewCamera(view, intrinsic, extrinsic, image_path,
                               intrinsic_path, extrinsic_path);
  const Camera& camera = imported.camera;
  ImportImage(image_path, camera, nullptr, out_dir);
  const fs::path mask_path = FindByStem(layout.mask_dir, view);
  imported.has_mask =
      ImportMask(mask_path, camera, out_dir,
                 (layout.mask_dir / view).string() + ".jpg|png");
  if (imported.has_mask)
    imported.mask = ReadMaskImage(MaskWritePath(out_dir, camera.name));
  return imported;
}

// Images without parameters are not cameras: say so rather than drop them
// silently.
void WarnImagesWithoutParameters(const SubjectLayout& layout,
                                 const std::vector<std::string>& views) {
  for (const auto& entry : fs::directory_iterator(layout.img_dir)) {
    const std::string stem = entry.path().stem().string();
    const std::string ext = LowerExtension(entry.path());
    if (entry.is_regular_file() &&
        std::find(kCaptureExtensions.begin(), kCaptureExtensions.end(), ext) !=
            kCaptureExtensions.end() &&
        std::find(views.begin(), views.end(), stem) == views.end())
      LogWarning("{}: no {}{} in {}; ignored", entry.path().string(), stem,
                 kIntrinsic, layout.param_dir.string());
  }
}

}  // namespace

RowConvention ImportDiffuStereo(const fs::path& src, const fs::path& out_dir,
                                const ImportOptions& options) {
  options.Check();
  const SubjectLayout layout =
      LocateSubject(src, FindSubject(src, options.subject));
  const std::vector<std::string> views = FindViews(layout.param_dir);

  PrepareOutput(out_dir);
  Rig rig;
  int masks = 0;
  std::vector<cv::Mat> mask_images;
  for (const std::string& view : views) {
    ImportedView imported = ImportView(layout, view, out_dir);
    masks += imported.has_mask ? 1 : 0;
    mask_images.push_back(imported.mask);
    rig.cameras.push_back(imported.camera);
  }
  WarnImagesWithoutParameters(layout, views);

  rig.Check();
  RowConvention used = RowConvention::kOpenCv;
  rig = ResolveRows(rig, mask_images, options.rows, &used);
  rig.Check();
  WriteCamerasJson(rig, out_dir / "cameras.json");
  LogInfo(
      "imported {} cameras ({} with masks) of subject '{}' from {} into "
      "{}",
      rig.cameras.size(), masks, layout.subject, src.string(),
      out_dir.string());
  return used;
}

void ImportDiffuStereoSequence(const fs::path& src, const fs::path& out,
                               const ImportOptions& options, double fps) {
  const fs::path img_root = src / "img";
  if (!IsDirectory(img_root))
    Fail("{}: not found; expected the DiffuStereo layout img/<frame>/...",
         img_root.string());
  const std::vector<std::string> frames =
      FrameFolders(img_root, [](const fs::path&) { return true; });
  if (frames.empty())
    Fail("{}: no frame folders (expected img/<frame>/<view>.jpg|png)",
         img_root.string());
  ImportOptions frame_options = options;
  ImportFrames(frames, src, out, fps, [&](const std::string& frame) {
    frame_options.subject = frame;
    // One rig: the first frame's reading of K holds for all.
    frame_options.rows = ImportDiffuStereo(src, out / frame, frame_options);
  });
}

}  // namespace diffustereo
