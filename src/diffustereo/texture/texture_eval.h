// Texture fidelity: an unlit render of a mesh's own colours (atlas or vertex
// colours) into a camera, and the PSNR against a photo inside a mask.
#pragma once

#include <opencv2/core.hpp>

#include "diffustereo/geometry/camera.h"
#include "diffustereo/geometry/mesh.h"
#include "diffustereo/texture/view_selection.h"

namespace diffustereo {

// H x W BGR8: the mesh's vertex colours, else its texture, else grey, with
// no shading (the photos' light is baked into both), black where rays miss.
cv::Mat RenderMeshColors(const TriangleMesh& mesh, const Camera& camera,
                         int supersample = 2);

// PSNR (dB, peak 255) of two BGR8 images over the pixels where `mask` is
// set (all when empty). Throws Error on a size mismatch or an empty mask.
double MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask);

// The mesh with vertex colours from `views` (the baseline a texture is
// compared with): each vertex takes the mean of the photos' colours at its
// projection, weighted by the quality (view_selection.h) of the views for the
// faces around it; vertices no view sees take the mean of all colours.
// Replaces any colours, drops UVs and texture.
TriangleMesh ColorVerticesFromViews(const std::vector<TextureView>& views,
                                    const TriangleMesh& mesh,
                                    const ViewSelectionOptions& options = {});

}  // namespace diffustereo
