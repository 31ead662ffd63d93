#include "diffustereo/stereo/stereo_eval.h"

#include <gtest/gtest.h>

#include "diffustereo/body/test_body.h"
#include "diffustereo/synth/synth_capture.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

namespace fs = std::filesystem;

TEST(StereoEval, StatsCountThresholds) {
  FlowErrorStats s;
  for (double e : {0.1, 0.4, 0.7, 2.0, 5.0}) s.Add(e);
  const nlohmann::json j = s.ToJson();
  EXPECT_NEAR(j["avg_err_px"].get<double>(), 8.2 / 5, 1e-12);
  EXPECT_NEAR(j["lt_0.5"].get<double>(), 40.0, 1e-12);
  EXPECT_NEAR(j["lt_1"].get<double>(), 60.0, 1e-12);
  EXPECT_NEAR(j["lt_3"].get<double>(), 80.0, 1e-12);
}

TEST(StereoEval, ClassicalBeatsCoarseOnASyntheticCapture) {
  const fs::path dir = TestDir() / "capture";
  const BodyModel& body = BundledBody();
  SynthOptions synth;
  synth.seed = 1003;
  synth.views = 8;
  synth.resolution = 320;
  synth.supersample = 1;
  synth.extra_angles_deg = {20, 45};
  synth.person.subdivisions = 1;
  SynthesizeCapture(&body, synth, dir);
  StereoEvalOptions options;
  options.data = {dir};
  options.methods = {"coarse", "classical"};
  options.hull_voxel_m = 0.008;
  const nlohmann::json r = EvaluateStereo(options);
  for (const char* angle : {"20", "45"}) {
    SCOPED_TRACE(angle);
    const auto& coarse = r["rows"]["coarse"][angle];
    const auto& classical = r["rows"]["classical"][angle];
    EXPECT_GT(coarse["pixels"].get<int64_t>(), 1000);
    EXPECT_EQ(classical["pixels"].get<int64_t>(),
              coarse["pixels"].get<int64_t>());
    EXPECT_LE(coarse["lt_0.5"].get<double>(), coarse["lt_1"].get<double>());
    EXPECT_LE(coarse["lt_1"].get<double>(), coarse["lt_3"].get<double>());
    // The matched coarse depth is off by a fraction of a pixel (measured
    // 0.36 px at 20 degrees, 0.62 at 45), and the classical refinement of
    // it is better still (0.31 and 0.52: 0.87 x and 0.84 x).
    const double coarse_px = coarse["avg_err_px"].get<double>();
    EXPECT_GT(coarse_px, 0.2);
    EXPECT_LT(coarse_px, 1.0);
    EXPECT_LT(classical["avg_err_px"].get<double>(), 0.93 * coarse_px);
    EXPECT_GT(classical["lt_1"].get<double>(), coarse["lt_1"].get<double>());
  }
  EXPECT_NE(FormatStereoTable(r).find("classical"), std::string::npos);
  // A diffusion row without a model is refused.
  options.methods = {"diffusion"};
  options.models["diffusion"] = (dir / "missing.dsm").string();
  EXPECT_THROW(EvaluateStereo(options), Error);
}

TEST(StereoEval, BadOptionsAreRefusedBeforeAnyWork) {
  StereoEvalOptions o;
  EXPECT_TRUE(Contains(ErrorOf([&] { o.Check(); }), "no --data"));
  o.data = {"/nonexistent"};
  o.methods = {"coarse", "magic"};
  EXPECT_TRUE(Contains(ErrorOf([&] { EvaluateStereo(o); }), "magic"));
  o.methods = {"coarse"};
  o.hull_voxel_m = 0;
  EXPECT_TRUE(Contains(ErrorOf([&] { o.Check(); }), "hull voxel"));
}

}  // namespace
}  // namespace diffustereo
