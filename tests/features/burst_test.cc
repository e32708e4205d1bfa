// The burst statistic (core/features/burst.h) on synthetic walks the test writes: a splice
// between two walks makes most joints accelerate in one frame and the statistic names that
// frame; a pop on one joint moves one joint in eighteen; the same walk unspliced has no
// such frame; rows fed one at a time give what the whole sequence gives; white noise is
// read back in degrees (the smoothness test's perceptual floor).
#include <gtest/gtest.h>

#include <random>

#include "core/features/burst.h"
#include "core/features/features.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::CanonicalFramesOf;
using natmo::testing::SyntheticWalk;
using natmo::testing::WithWhiteJitter;

Burst BurstOf(const std::vector<CanonicalFrame>& frames) {
  auto seq = ExtractFeaturesFromFrames(frames, kFeatureRate);
  EXPECT_TRUE(seq.ok()) << seq.status().ToString();
  BurstAccumulator b;
  if (seq.ok()) b.Add(*seq);
  return b.Get();
}

// Walk a's frames up to `at`, then walk b's from `at` on.
std::vector<CanonicalFrame> Spliced(const std::vector<CanonicalFrame>& a, const std::vector<CanonicalFrame>& b, int at) {
  std::vector<CanonicalFrame> out(a.begin(), a.begin() + at);
  out.insert(out.end(), b.begin() + at, b.end());
  return out;
}

TEST(BurstTest, ASpliceBurstsAtItsFrameAndTheWalkItCameFromDoesNot) {
  const auto a = CanonicalFramesOf(SyntheticWalk(77, 150));
  const auto b = CanonicalFramesOf(SyntheticWalk(99, 150));
  ASSERT_EQ(a.size(), 150u);
  const Burst clean = BurstOf(a);
  const Burst splice = BurstOf(Spliced(a, b, 80));
  std::printf("burst: walk %.3f (frame %d), spliced %.3f (frame %d, joint %d)\n", clean.statistic, clean.frame,
              splice.statistic, splice.frame, splice.joint);
  EXPECT_LT(clean.statistic, 0.3);
  EXPECT_GT(splice.statistic, 0.6);  // most of the 18 joints at once
  // The acceleration of the step into frame 80 is centred on frame 79 or 80.
  EXPECT_GE(splice.frame, 78);
  EXPECT_LE(splice.frame, 81);
  EXPECT_GE(splice.joint, 0);
  EXPECT_LT(splice.joint, kNumCanonicalJoints);
}

TEST(BurstTest, APopOnOneJointIsOneJointInEighteen) {
  auto popped = CanonicalFramesOf(SyntheticWalk(77, 150));
  popped[60].local[kLRadius] =
      (popped[60].local[kLRadius] * Eigen::Quaterniond(Eigen::AngleAxisd(40 * kDegToRad, Eigen::Vector3d::UnitY())))
          .normalized();
  const Burst pop = BurstOf(popped);
  EXPECT_EQ(pop.joint, kLRadius);
  EXPECT_GE(pop.frame, 59);
  EXPECT_LE(pop.frame, 61);
  // Share of joints: the elbow, and at most its noise-level neighbours.
  EXPECT_LT(pop.statistic, 3.0 / kNumCanonicalJoints);
  EXPECT_GE(pop.statistic, 1.0 / kNumCanonicalJoints - 1e-9);
}

TEST(BurstTest, RowsOneAtATimeGiveWhatTheSequenceGives) {
  const auto frames = CanonicalFramesOf(SyntheticWalk(5, 90));
  auto seq = ExtractFeaturesFromFrames(frames, kFeatureRate);
  ASSERT_TRUE(seq.ok());
  BurstAccumulator whole, rows;
  whole.Add(*seq);
  size_t before = rows.history_bytes();
  EXPECT_EQ(before, 0u);
  ForEachRow(*seq, [&](const FeatureRow& r) { rows.Add(r); });
  EXPECT_GT(rows.history_bytes(), before);
  EXPECT_EQ(whole.Get().statistic, rows.Get().statistic);
  EXPECT_EQ(whole.Get().frame, rows.Get().frame);
  EXPECT_EQ(whole.Get().joint, rows.Get().joint);
}

// White noise of a known spread on every joint's rotation: the jitter estimate reads it
// back, above the walk's own (its 0.17 deg per frame of noise and its motion).
TEST(BurstTest, JitterReadsWhiteNoiseInDegrees) {
  const auto walk = CanonicalFramesOf(SyntheticWalk(5, 300));
  const auto noisy = [&](double sigma_deg) { return BurstOf(WithWhiteJitter(walk, sigma_deg, 3)); };
  const Burst spread = noisy(0.3);
  const double clean = BurstOf(walk).jitter_deg, small = spread.jitter_deg, large = noisy(3.0).jitter_deg;
  std::printf("jitter: walk %.2f deg, +0.3 deg noise %.2f, +3 deg noise %.2f\n", clean, small, large);
  EXPECT_LT(clean, BurstAccumulator::kVisibleJitterDeg);
  EXPECT_LT(small, BurstAccumulator::kVisibleJitterDeg);
  EXPECT_GT(small, clean);
  EXPECT_GT(large, 2.5);  // 3 deg per axis, read back within the walk's own share
  EXPECT_LT(large, 3.6);
  // Spread over the body: the median joint is about as jittery as the worst, not local.
  EXPECT_GT(spread.jitter_median_deg, 0.5 * spread.jitter_deg);
  EXPECT_LE(spread.jitter_median_deg, spread.jitter_deg);
  EXPECT_FALSE(spread.JitterIsLocal());
  // On one joint only: that joint is the most jittery, and is named.
  const Burst b = BurstOf(WithWhiteJitter(walk, 2.0, 4, kRWrist));
  EXPECT_EQ(b.jitter_joint, kRWrist);
  EXPECT_GT(b.jitter_deg, BurstAccumulator::kVisibleJitterDeg);
  EXPECT_TRUE(b.JitterIsLocal());  // one limb's noise, not the capture's
  // Sub-degree on that one joint is still local: "too fast" counts it (ClipScore::tempo_z).
  const Burst c = BurstOf(WithWhiteJitter(walk, 0.8, 5, kRWrist));
  std::printf("0.8 deg on the right wrist: jitter %.2f deg, median joint %.2f deg\n", c.jitter_deg, c.jitter_median_deg);
  EXPECT_LT(c.jitter_deg, BurstAccumulator::kVisibleJitterDeg);
  EXPECT_TRUE(c.JitterIsLocal());
}

TEST(BurstTest, FewerThanThreeFramesHaveNoBurst) {
  const auto frames = CanonicalFramesOf(SyntheticWalk(5, 2));
  const Burst b = BurstOf(frames);
  EXPECT_EQ(b.statistic, 0.0);
  EXPECT_EQ(b.frame, -1);
  EXPECT_EQ(b.joint, -1);
}

}  // namespace
}  // namespace natmo
