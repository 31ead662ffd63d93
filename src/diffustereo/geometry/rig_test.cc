#include "diffustereo/geometry/rig.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <set>

#include "diffustereo/geometry/primitives.h"
#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

TEST(Rig, RingOrderAnglesAndBaselines) {
  RingRigOptions options;
  options.num_cameras = 8;
  options.radius_m = 2.5;
  Rig rig = MakeRingRig(options);
  // Shuffle the file order: the ring order must not depend on it.
  std::mt19937 rng(3);
  std::shuffle(rig.cameras.begin(), rig.cameras.end(), rng);
  const RingLayout layout = ComputeRingLayout(rig);

  // Cameras at height 1.3 look at (0, 0.95, 0): the axes meet there.
  EXPECT_LT((layout.subject_center - options.target).norm(), 1e-9);
  EXPECT_LT((layout.up - Eigen::Vector3d::UnitY()).norm(), 1e-9);
  ASSERT_EQ(layout.order.size(), 8u);
  EXPECT_EQ(layout.order[0], 0);
  // Consecutive azimuths 45 degrees apart, names following the ring.
  const int first = std::stoi(rig.cameras[layout.order[0]].name.substr(3));
  for (int k = 0; k < 8; ++k) {
    EXPECT_NEAR(layout.azimuth_deg[layout.order[k]], 45.0 * k, 1e-9);
    const int id = std::stoi(rig.cameras[layout.order[k]].name.substr(3));
    EXPECT_EQ(id, (first + k) % 8);
  }

  const auto pairs = NeighbourPairs(rig, layout);
  ASSERT_EQ(pairs.size(), 16u);
  const double elevation = std::atan2(1.3 - 0.95, 2.5);
  // Two directions at 45 degrees azimuth and the same elevation.
  const double expected_angle =
      std::acos(std::cos(elevation) * std::cos(elevation) * std::cos(M_PI / 4) +
                std::sin(elevation) * std::sin(elevation)) *
      180 / M_PI;
  const double expected_baseline = 2 * 2.5 * std::sin(M_PI / 8);
  for (const CameraPair& p : pairs) {
    EXPECT_NE(p.m, p.n);
    EXPECT_NEAR(p.angle_deg, expected_angle, 1e-9);
    EXPECT_NEAR(p.baseline_m, expected_baseline, 1e-9);
  }
}

TEST(Rig, ExtraCamerasAtGivenAngles) {
  RingRigOptions options;
  options.num_cameras = 4;
  options.height_m = options.target.y();  // level: angle == azimuth
  options.extra_azimuths_deg = {20, 30, 45};
  const Rig rig = MakeRingRig(options);
  ASSERT_EQ(rig.cameras.size(), 7u);
  const RingLayout layout = ComputeRingLayout(rig);
  for (int i = 0; i < 3; ++i) {
    const Camera& extra = rig.cameras[4 + i];
    EXPECT_NEAR(AngleBetweenDeg(rig.cameras[0], extra, layout.subject_center),
                options.extra_azimuths_deg[i], 1e-9);
  }
}

TEST(Rig, TheThirdViewIsTheNearestOnTheOtherSide) {
  RingRigOptions options;  // 8 cameras, 45 degrees apart
  options.height_m = options.target.y();
  options.extra_azimuths_deg = {20, 30};  // cam00's side towards cam01
  const Rig rig = MakeRingRig(options);
  const RingLayout layout = ComputeRingLayout(rig);
  const int cam00 = rig.Find("cam00"), cam01 = rig.Find("cam01");
  const int cam07 = rig.Find("cam07");
  ASSERT_GE(cam00, 0);
  const int extra20 = 8, extra30 = 9;
  // A ring pair: the other ring neighbour (not cam02, 90 degrees away).
  EXPECT_EQ(ThirdView(rig, layout, cam00, cam01), cam07);
  EXPECT_EQ(ThirdView(rig, layout, cam00, cam07), extra20);
  EXPECT_EQ(ThirdView(rig, layout, cam01, cam00), rig.Find("cam02"));
  // Among the ring cameras only.
  std::vector<int> ring(8);
  for (int k = 0; k < 8; ++k) ring[k] = k;
  EXPECT_EQ(ThirdView(rig, layout, cam00, extra30, ring), cam07);
  EXPECT_EQ(ThirdView(rig, layout, cam00, cam07, ring), cam01);
  // A two-camera rig has no third view.
  options.num_cameras = 2;
  options.extra_azimuths_deg.clear();
  const Rig two = MakeRingRig(options);
  EXPECT_EQ(ThirdView(two, ComputeRingLayout(two), 0, 1), -1);
}

TEST(StereoPartners, ARegularRingUsesItsRingNeighbours) {
  RingRigOptions options;
  options.height_m = options.target.y();
  const Rig rig = MakeRingRig(options);
  const RingLayout layout = ComputeRingLayout(rig);
  const StereoPartners p = ChooseStereoPartners(rig, layout, 20, 50);
  const std::vector<CameraPair> ring = NeighbourPairs(rig, layout);
  ASSERT_EQ(p.used.size(), ring.size());
  for (size_t i = 0; i < ring.size(); ++i) {
    EXPECT_EQ(p.used[i].m, ring[i].m);
    EXPECT_EQ(p.used[i].n, ring[i].n);
  }
  EXPECT_TRUE(p.rejected.empty());
  EXPECT_TRUE(p.without_partner.empty());
}

TEST(StereoPartners, AWideRigHasNone) {
  RingRigOptions options;
  options.num_cameras = 4;  // 90 degrees apart
  options.height_m = options.target.y();
  const Rig rig = MakeRingRig(options);
  const StereoPartners p =
      ChooseStereoPartners(rig, ComputeRingLayout(rig), 20, 50);
  EXPECT_TRUE(p.used.empty());
  EXPECT_EQ(p.rejected.size(), 8u);
  EXPECT_NEAR(p.rejected[0].angle_deg, 90, 1e-6);
  EXPECT_EQ(p.without_partner.size(), 4u);
}

TEST(StereoPartners, CamerasTooCloseAreSkippedForTheNextInRange) {
  // 8 ring cameras 45 degrees apart and three more at 20, 30, 40 degrees
  // from cam00: neighbours only 10 degrees apart.
  RingRigOptions options;
  options.height_m = options.target.y();
  options.extra_azimuths_deg = {20, 30, 40};
  const Rig rig = MakeRingRig(options);
  const RingLayout layout = ComputeRingLayout(rig);
  const StereoPartners p = ChooseStereoPartners(rig, layout, 20, 50);
  EXPECT_TRUE(p.without_partner.empty());
  auto partners = [&](const std::string& name) {
    std::set<std::string> out;
    for (const CameraPair& pair : p.used)
      if (rig.cameras[pair.m].name == name)
        out.insert(rig.cameras[pair.n].name);
    return out;
  };
  for (const CameraPair& pair : p.used) {
    EXPECT_GE(pair.angle_deg, 19);
    EXPECT_LE(pair.angle_deg, 51);
  }
  EXPECT_EQ(partners("cam00"), (std::set<std::string>{"cam07", "extra20"}));
  EXPECT_EQ(partners("extra20"), (std::set<std::string>{"cam00", "extra40"}));
  // 30 degrees: cam00 one way; the other way extra40 (10), cam01 (15) are
  // too close and cam02 (60) too far.
  EXPECT_EQ(partners("extra30"), (std::set<std::string>{"cam00"}));
  EXPECT_EQ(partners("cam01"), (std::set<std::string>{"extra20", "cam02"}));
  // The 10-degree ring neighbours are listed as rejected.
  bool rejected_10 = false;
  for (const CameraPair& pair : p.rejected)
    rejected_10 |= std::abs(pair.angle_deg - 10) < 0.5;
  EXPECT_TRUE(rejected_10);
}

TEST(Rig, TwoCamerasGiveOnePairEach) {
  RingRigOptions options;
  options.num_cameras = 2;
  const Rig rig = MakeRingRig(options);
  const auto pairs = NeighbourPairs(rig, ComputeRingLayout(rig));
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_NEAR(pairs[0].baseline_m, 5.0, 1e-9);
}

TEST(Rig, CheckRejectsDuplicateNames) {
  Rig rig = MakeRingRig(RingRigOptions{});
  rig.cameras[1].name = rig.cameras[0].name;
  EXPECT_THROW(rig.Check(), Error);
  EXPECT_THROW(Rig{}.Check(), Error);
}

}  // namespace
}  // namespace diffustereo
