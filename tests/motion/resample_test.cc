#include "core/motion/resample.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

namespace natmo {
namespace {

Motion Ramp(int frames, double rate) {
  Skeleton sk;
  Joint root;
  root.name = "root";
  sk.joints.push_back(root);
  Motion m = MakeRestMotion(sk, rate, frames);
  for (int f = 0; f < frames; ++f) {
    m.translation(f, 0) = Eigen::Vector3d(f, 0, 0);
    m.rotation(f, 0) = Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * f, Eigen::Vector3d::UnitZ()));
  }
  return m;
}

TEST(ResampleTest, IntegerRatioPicksEveryKthFrame) {
  const Motion m = Ramp(449, 120.0);
  auto r = Resample(m, 30.0);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->num_frames, 113);  // frames 0, 4, ..., 448
  EXPECT_DOUBLE_EQ(r->frame_rate, 30.0);
  for (int k = 0; k < r->num_frames; ++k) {
    EXPECT_EQ(r->translation(k, 0).x(), 4.0 * k);
    EXPECT_TRUE(r->rotation(k, 0).isApprox(m.rotation(4 * k, 0)));
  }
  EXPECT_TRUE(r->Validate().ok());
}

TEST(ResampleTest, FractionalRatioInterpolates) {
  const Motion m = Ramp(11, 10.0);
  auto r = Resample(m, 25.0);  // every 0.4 source frames
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->num_frames, 26);
  EXPECT_NEAR(r->translation(1, 0).x(), 0.4, 1e-12);
  const double angle = 2.0 * std::acos(std::min(1.0, std::abs(r->rotation(1, 0).w())));
  EXPECT_NEAR(angle, 0.004, 1e-9);
}

TEST(ResampleTest, TimeScaleHalfSpeedDoublesFrames) {
  const Motion m = Ramp(10, 30.0);
  auto r = TimeScale(m, 0.5);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->num_frames, 19);
  EXPECT_NEAR(r->translation(3, 0).x(), 1.5, 1e-12);
  EXPECT_DOUBLE_EQ(r->frame_rate, 30.0);
}

TEST(ResampleTest, RejectsBadRates) {
  EXPECT_EQ(Resample(Ramp(3, 30), 0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Resample(Ramp(3, 30), -1.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(TimeScale(Ramp(3, 30), 0.0).status().code(), StatusCode::kInvalidArgument);
}

// A low source rate multiplies a clip's frames: the count is known before any frame is
// made, and past kMaxResampledFrames resampling refuses instead of allocating for ever
// (or overflowing the int count: 2 frames at 1e-9 Hz are 3e10 frames at 30 Hz).
TEST(ResampleTest, LowRatesAreCountedFirstAndRefusedPastTheLimit) {
  EXPECT_EQ(ResampledFrameCount(2, 0.001, 30.0), 30001.0);
  EXPECT_EQ(ResampledFrameCount(449, 120.0, 30.0), 113.0);  // as IntegerRatioPicksEveryKthFrame makes
  EXPECT_EQ(ResampledFrameCount(0, 0.001, 30.0), 0.0);
  EXPECT_EQ(ResampledFrameCount(1, 1e-12, 30.0), 1.0);  // one frame stays one frame
  auto ok = Resample(Ramp(2, 0.01), 30.0);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(ok->num_frames, 3001);
  for (const double rate : {1e-9, 1e-6}) {
    auto huge = Resample(Ramp(2, rate), 30.0);
    ASSERT_FALSE(huge.ok()) << rate;
    EXPECT_EQ(huge.status().code(), StatusCode::kResourceExhausted) << rate;
    EXPECT_NE(huge.status().message().find("2 frames at " + fmt::format("{:g}", rate) + " Hz"), std::string::npos)
        << huge.status().message();
  }
  EXPECT_EQ(TimeScale(Ramp(3, 30), 1e-9).status().code(), StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace natmo
