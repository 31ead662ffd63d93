// Importers: build a capture directory (capture.h) from the formats users
// bring (docs/formats.md): a COLMAP text model, or the DiffuStereo /
// DeepMultiCap dataset layout
//
//   SRC/img/<subject>/<view>.jpg|png
//   SRC/mask/<subject>/<view>.jpg|png          (JPEG masks are thresholded)
//   SRC/parameter/<subject>/<view>_intrinsic.npy  3x3 K, float64 or float32
//   SRC/parameter/<subject>/<view>_extrinsic.npy  3x4 world->camera [R|t]
//                                                  (or 4x4 with [0 0 0 1])
//
// Both write OUT/images/<name>.<ext> (the source bytes as they are for
// .png/.jpg/.jpeg, re-encoded as PNG otherwise), OUT/masks/<name>.png (0/255)
// and, last, OUT/cameras.json, so an interrupted import never looks complete
// (an old cameras.json in OUT is removed first). Distortion is kept in
// cameras.json; Capture undistorts at load.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "diffustereo/io/colmap.h"

namespace diffustereo {

// How the DiffuStereo layout's K reads image rows. The authors' code reads
// the same files both ways: as OpenCV intrinsics, or (DiffuStereo's
// `taichi_intrinsic`, DeepMultiCap's `infer_reverse`) as K of an image whose
// rows run bottom-up, i.e. K[1] -> -K[1] and K[1][2] += height.
enum class RowConvention {
  kAuto,    // the one under which the masks agree (OpenCV without masks)
  kOpenCv,  // rows top-down: K and [R|t] as they are
  kRowsUp,  // rows bottom-up; imported with a mirrored world (x -> -x), so
            // that R stays a rotation
};

struct ImportOptions {
  // DiffuStereo layout: which subject (a folder of SRC/img). Empty: the only
  // one; Error listing them if there are several.
  std::string subject;
  RowConvention rows = RowConvention::kAuto;
  void Check() const;  // Error on a subject name with a path separator
};

// Parses "auto" | "opencv" | "rows-up"; Error otherwise.
RowConvention ParseRowConvention(const std::string& name);

// How well `rig` explains `masks` (one per camera, 0/255): the share of
// each mask covered by the projection of the coarse visual hull (a 96^3
// voxel grid around the point nearest all optical axes) carved from all of
// them; the smallest over the views, 0 when nothing is carved.
double SilhouetteAgreement(const Rig& rig, const std::vector<cv::Mat>& masks);

// From a COLMAP text model: cameras.txt + images.txt in SRC/, SRC/sparse/0/ or
// SRC/sparse/ (first found), images in SRC/images/<NAME>, optional masks in
// SRC/masks/<stem>.png|jpg|jpeg or SRC/masks/<NAME>.png. Camera names as in
// ReadColmapText. Throws Error naming the file for a missing or undecodable
// image or a size that differs from cameras.txt; a missing mask only warns.
void ImportColmap(const std::filesystem::path& src,
                  const std::filesystem::path& out_dir);

// From the DiffuStereo layout above. Cameras are the views with an
// <view>_intrinsic.npy, named <view>, ordered numerically when all names are
// integers, else lexicographically; width and height come from the image.
// Throws Error naming the file for a view without image or extrinsic, a
// parameter of the wrong shape, or a mask of the wrong size; a missing mask
// only warns. Returns the reading of K used (kOpenCv or kRowsUp).
RowConvention ImportDiffuStereo(const std::filesystem::path& src,
                                const std::filesystem::path& out_dir,
                                const ImportOptions& options);

// Sequences: one capture per frame, OUT/<frame>/, and OUT/sequence.json
// (frames in natural order, fps, source), as synth-sequence writes them.
// Frames already imported (OUT/<frame>/cameras.json) are skipped.
//
// COLMAP: one model (as ImportColmap finds it) for every frame of
// SRC/frames/<frame>/images/<NAME> (masks in SRC/frames/<frame>/masks/).
void ImportColmapSequence(const std::filesystem::path& src,
                          const std::filesystem::path& out, double fps);
// DiffuStereo layout: every subject folder of SRC/img is a frame; the first
// frame decides the reading of K (--rows auto) for all of them.
void ImportDiffuStereoSequence(const std::filesystem::path& src,
                               const std::filesystem::path& out,
                               const ImportOptions& options, double fps);

}  // namespace diffustereo
