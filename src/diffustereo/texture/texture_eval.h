// Texture fidelity: an unlit render of a mesh's own colours (atlas or vertex
// colours) into a camera, and the PSNR against a photo inside a mask.
#pragma once

#include <opencv2/core.hpp>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"

namespace diffustereo {

// H x W BGR8: the mesh's vertex colours, else its texture, else grey, with
// no shading (the photos' light is baked into both), black where rays miss.
cv::Mat RenderMeshColors(const TriangleMesh& mesh, const Camera& camera,
                         int supersample = 2);

// PSNR (dB, peak 255) of two BGR8 images over the pixels where `mask` is
// set (all when empty). Throws Error on a size mismatch or an empty mask.
double MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask);

}  // namespace diffustereo
