#include "diffustereo/segment/capture_masks.h"

#include <exception>
#include <opencv2/imgproc.hpp>

#include "diffustereo/io/image.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"
#include "diffustereo/util/log.h"
#include "diffustereo/util/threads.h"

namespace diffustereo {

void CaptureMasksOptions::Check() const {
  if (chroma == !background_dir.empty())
    Fail("masks: give either --background DIR (clean plates) or --chroma");
  std::error_code ec;
  if (!chroma && !fs::is_directory(background_dir, ec))
    Fail("{}: background plate directory not found", background_dir.string());
  if (key_bgr && !chroma) Fail("masks: --key needs --chroma");
  mask.Check();
}

namespace {

cv::Mat MaskOfView(const Capture& capture, const Camera& camera,
                   const CaptureMasksOptions& options, PersonMaskStats* stats) {
  const fs::path image_path = capture.FindImage(camera.name);
  if (image_path.empty())
    Fail("{}: no image for camera '{}'", (capture.dir / "images").string(),
         camera.name);
  const cv::Mat image = ReadColorImage(image_path);
  if (image.cols != camera.width || image.rows != camera.height)
    Fail("{}: image is {}x{}, cameras.json says {}x{}", image_path.string(),
         image.cols, image.rows, camera.width, camera.height);
  if (options.chroma) {
    try {
      return PersonMaskFromChroma(image, options.key_bgr, options.mask, stats);
    } catch (const Error& e) {
      Fail("{}: {}", image_path.string(), e.what());
    }
  }
  const fs::path plate_path =
      FindImageFile(options.background_dir, camera.name);
  if (plate_path.empty())
    Fail("{}: no clean plate for camera '{}' (looked for {}.png|jpg)",
         options.background_dir.string(), camera.name, camera.name);
  const cv::Mat plate = ReadColorImage(plate_path);
  if (plate.size() != image.size())
    Fail("{}: plate is {}x{} but the image {} is {}x{}", plate_path.string(),
         plate.cols, plate.rows, image_path.string(), image.cols, image.rows);
  try {
    return PersonMaskFromPlate(image, plate, options.mask, stats);
  } catch (const Error& e) {
    Fail("{} (plate {}): {}", image_path.string(), plate_path.string(),
         e.what());
  }
}

double CompareWithReference(const cv::Mat& mask, const fs::path& reference_dir,
                            const Camera& camera) {
  const fs::path ref = FindImageFile(reference_dir, camera.name);
  if (ref.empty())
    Fail("{}: no reference mask for camera '{}'", reference_dir.string(),
         camera.name);
  const cv::Mat reference = ReadMaskImage(ref);
  if (reference.size() != mask.size())
    Fail("{}: reference mask is {}x{}, the image {}x{}", ref.string(),
         reference.cols, reference.rows, mask.cols, mask.rows);
  return MaskIoU(mask, reference);
}

}  // namespace

bool CaptureHasNoMasks(const Capture& capture) {
  for (int i = 0; i < static_cast<int>(capture.rig.cameras.size()); ++i)
    if (capture.HasMask(i)) return false;
  return true;
}

std::vector<ViewMask> WriteCaptureMasks(const Capture& capture,
                                        const CaptureMasksOptions& options,
                                        const fs::path& reference_dir) {
  options.Check();
  const fs::path out =
      options.output_dir.empty() ? capture.dir / "masks" : options.output_dir;
  if (!options.force)
    for (const Camera& camera : capture.rig.cameras)
      if (!FindImageFile(out, camera.name).empty())
        Fail("{}: masks exist already (camera '{}'); --force replaces them",
             out.string(), camera.name);
  const int n = static_cast<int>(capture.rig.cameras.size());
  std::vector<ViewMask> views(n);
  std::vector<cv::Mat> masks(n);
  std::vector<std::exception_ptr> failures(n);
  // Views in parallel (grabCut is single-threaded); the first failing view
  // in camera order is the error, whatever the threads' timing.
  ParallelFor(n, [&](int64_t i) {
    try {
      const Camera& camera = capture.rig.cameras[i];
      views[i].camera = camera.name;
      masks[i] = MaskOfView(capture, camera, options, &views[i].stats);
      if (!reference_dir.empty())
        views[i].iou = CompareWithReference(masks[i], reference_dir, camera);
    } catch (...) {
      failures[i] = std::current_exception();
    }
  });
  for (const std::exception_ptr& failure : failures)
    if (failure) std::rethrow_exception(failure);
  for (const ViewMask& view : views)
    LogInfo("{}: person {:.1f} % of the image, shadow {:.1f} %{}", view.camera,
            100 * view.stats.foreground_share, 100 * view.stats.shadow_share,
            view.iou ? fmt::format(", IoU {:.4f}", *view.iou) : "");
  for (size_t i = 0; i < views.size(); ++i)
    WriteImageAtomic(out / (views[i].camera + ".png"), masks[i]);
  return views;
}

}  // namespace diffustereo
