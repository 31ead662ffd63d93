// A rig: ordered cameras around a subject, its ring order and neighbour pairs.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "diffustereo/geometry/camera.h"

namespace diffustereo {

struct Rig {
  std::vector<Camera> cameras;

  // Index of the camera called `name`, or -1.
  int Find(const std::string& name) const;
  // Throws Error if there are no cameras, a name repeats or is empty, or a
  // camera fails Camera::Check.
  void Check() const;
};

// Where the cameras stand around the subject.
struct RingLayout {
  // World point closest (least squares) to all optical axes: the subject.
  Eigen::Vector3d subject_center = Eigen::Vector3d::Zero();
  // Unit vertical of the rig: normal of the camera ring, oriented like the
  // cameras' mean image-up.
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  // Camera indices by increasing azimuth (counter-clockwise seen from above),
  // starting at camera 0.
  std::vector<int> order;
  // Per camera index: azimuth in degrees in [0, 360), camera 0 at 0.
  std::vector<double> azimuth_deg;
};

RingLayout ComputeRingLayout(const Rig& rig);

// Two cameras that see the subject from neighbouring directions.
struct CameraPair {
  int m = 0;              // reference camera index
  int n = 0;              // neighbour camera index
  double angle_deg = 0;   // angle between the two centres seen from the subject
  double baseline_m = 0;  // distance between the two centres
};

// For every camera in ring order, the pairs with its left and its right ring
// neighbour (one pair when the rig has two cameras).
std::vector<CameraPair> NeighbourPairs(const Rig& rig,
                                       const RingLayout& layout);

// Stereo partners within the angles a stereo model was trained for.
struct StereoPartners {
  std::vector<CameraPair> used;      // per camera in ring order, <= 2 each
  std::vector<CameraPair> rejected;  // ring neighbours outside the range
  std::vector<int> without_partner;  // cameras with no partner at all
};

// For every camera, on each side of it around the ring (by azimuth), the
// nearest camera whose angle from it (seen from the subject) lies in
// [min_deg, max_deg] (within 1 degree): on a regular ring these are its ring
// neighbours; on a ring with extra cameras close together, the next ones far
// enough apart; on a rig too sparse for the range, none (the view keeps its
// coarse depth). The ring neighbours not used are listed as rejected.
StereoPartners ChooseStereoPartners(const Rig& rig, const RingLayout& layout,
                                    double min_deg, double max_deg);

// A third view for the pair (m, n): the camera nearest to m (by angle seen
// from the subject, at least min_deg) on the other side of m from n around
// the ring, among `candidates` (camera indices; empty: all). -1 if none.
// It sees m's surface along another epipolar direction than n does.
int ThirdView(const Rig& rig, const RingLayout& layout, int m, int n,
              const std::vector<int>& candidates = {}, double min_deg = 5);

// Angle in degrees between the directions from `subject` to the two centres.
double AngleBetweenDeg(const Camera& a, const Camera& b,
                       const Eigen::Vector3d& subject);
double BaselineM(const Camera& a, const Camera& b);

}  // namespace diffustereo
