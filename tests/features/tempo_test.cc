// The tempo statistic (core/features/tempo.h): log omega measures a frequency in the
// right units, a time stretch moves it by log 2, and the pose-conditioned model fitted on
// natural clips puts half-speed copies of unseen clips below every natural one. The
// roughness beside it finds the top octave a capture has and interpolated motion lacks.
#include "core/features/tempo.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/motion/resample.h"
#include "core/train/fit.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

// Feature rows of joint 0 turned by theta[f] about x (30 Hz): the velocity quaternion
// spans f-1 -> f+1, as ComputeFeatureRow writes it.
std::vector<FeatureRow> RowsFromAngles(const std::vector<double>& theta) {
  std::vector<FeatureRow> rows;
  for (size_t f = 1; f + 1 < theta.size(); ++f) {
    FeatureRow r = FeatureRow::Zero();
    for (int c = 0; c < kNumCanonicalJoints; ++c) r[kRotationOffset + 4 * c] = r[kVelocityOffset + 4 * c] = 1.0;
    const double d = theta[f + 1] - theta[f - 1];
    r[kVelocityOffset] = std::cos(d / 2);
    r[kVelocityOffset + 1] = std::sin(d / 2);
    r[kRotationOffset] = std::cos(theta[f] / 2);
    r[kRotationOffset + 1] = std::sin(theta[f] / 2);
    rows.push_back(r);
  }
  return rows;
}

// theta(t) = amp sin(2 pi hz t), frames 0 .. frames + 1, plus uniform noise of +-noise rad.
std::vector<double> Swing(double hz, double amp, int frames, double noise = 0.0) {
  std::vector<double> theta;
  std::mt19937_64 g(99);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int f = 0; f <= frames + 1; ++f) {
    const double jitter = noise * u(g);  // drawn every frame, so the swing is the same with or without noise
    theta.push_back(amp * std::sin(2 * M_PI * hz * f / kFeatureRate) + jitter);
  }
  return theta;
}
std::vector<FeatureRow> SwingRows(double hz, double amp, int frames) { return RowsFromAngles(Swing(hz, amp, frames)); }

double MeanLogOmega(const std::vector<FeatureRow>& rows) {
  LogOmegaTracker tracker;
  double sum = 0;
  int n = 0;
  for (const auto& r : rows)
    if (auto sample = tracker.Add(r)) sum += sample->log_omega, ++n;
  return sum / n;
}

TEST(TempoTest, LogOmegaIsTheSwingFrequencyAndHalvesWithHalfSpeed) {
  // For a sinusoid |a| / |v| = omega |sin(phase - d)| / |cos(phase)| (d: the backward
  // difference's half frame), whose log averages to log omega over phases. The frequency is
  // incommensurate with 30 Hz so that the frames sample phases evenly.
  const double hz = 1.07;
  const double full = MeanLogOmega(SwingRows(hz, 0.6, 3000));
  EXPECT_NEAR(full, std::log(2 * M_PI * hz), 0.05);
  const double half = MeanLogOmega(SwingRows(hz / 2, 0.6, 6000));
  EXPECT_NEAR(full - half, std::log(2.0), 0.05);
  // The first row has no acceleration; still frames stay finite.
  LogOmegaTracker tracker;
  FeatureRow still = SwingRows(1.0, 0.0, 1)[0];
  EXPECT_FALSE(tracker.Add(still).has_value());
  auto sample = tracker.Add(still);
  ASSERT_TRUE(sample.has_value());
  EXPECT_TRUE(std::isfinite(sample->log_omega));
  EXPECT_EQ(sample->speed, 0.0);
}

double MeanLogRoughness(const std::vector<FeatureRow>& rows) {
  TempoAccumulator acc(nullptr);
  for (const auto& r : rows) acc.Add(r);
  return acc.Smoothness();
}

TEST(TempoTest, RoughnessIsAFrequencyAndInterpolatedSlowMotionLacksTheCapturesTopOctave) {
  // Smooth swing: |jerk| / |a| scales with the frequency (the speed weighting favours the
  // phases where it is above omega, so the level itself is not log omega).
  const double hz = 1.07;
  const double full = MeanLogRoughness(SwingRows(hz, 0.6, 3000));
  const double half_speed_swing = MeanLogRoughness(SwingRows(hz / 2, 0.6, 6000));
  EXPECT_NEAR(full - half_speed_swing, std::log(2.0), 0.2);
  // A capture: the same swing with a noise floor of +-0.3 degrees, and its half-speed copy
  // made the way editors make one, by interpolating between the captured frames.
  const std::vector<double> captured = Swing(hz, 0.6, 3000, 0.3 * M_PI / 180);
  std::vector<double> slowed;
  for (size_t f = 0; f + 1 < captured.size(); ++f) {
    slowed.push_back(captured[f]);
    slowed.push_back(0.5 * (captured[f] + captured[f + 1]));
  }
  const double noisy = MeanLogRoughness(RowsFromAngles(captured)), slow = MeanLogRoughness(RowsFromAngles(slowed));
  std::printf("log roughness: smooth swing %.2f, captured %.2f, its interpolated half-speed copy %.2f\n", full, noisy,
              slow);
  EXPECT_GT(noisy, full);                      // the noise floor adds to the top octave
  EXPECT_GT(noisy - slow, 2 * std::log(2.0));  // far more than the time stretch alone
  EXPECT_LT(slow, half_speed_swing - 1.0);     // smoother than the motion performed slowly
  // Needs no model; nothing before three frames.
  TempoAccumulator two(nullptr);
  for (const auto& r : SwingRows(hz, 0.6, 2)) two.Add(r);
  EXPECT_EQ(two.Smoothness(), 0.0);
}

FeatureSequence Features(const Motion& m) {
  auto f = ExtractFeaturesAtModelRate(m, *Retargeter::Create(m.skeleton));
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return std::move(f).value();
}

TEST(TempoTest, ModelFittedOnNaturalClipsPutsHalfSpeedCopiesBelowNaturalOnes) {
  std::vector<FeatureSequence> train;
  for (int i = 0; i < 12; ++i) train.push_back(Features(natmo::testing::SyntheticWalk(100 + i, 240)));
  std::vector<const FeatureSequence*> ptrs;
  for (const auto& f : train) ptrs.push_back(&f);
  auto model = FitTempoModel(ptrs, 8, 1);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  ASSERT_TRUE(model->Validate().ok());
  EXPECT_EQ(model->centroids.rows(), 8);
  auto statistic = [&](const FeatureSequence& f) {
    TempoAccumulator acc(&*model);
    acc.Add(f);
    return acc.Statistic();
  };
  double highest_slow = -1e9, lowest_natural = 1e9;
  for (int i = 0; i < 6; ++i) {
    const Motion clip = natmo::testing::SyntheticWalk(500 + i, 240);
    lowest_natural = std::min(lowest_natural, statistic(Features(clip)));
    auto slow = TimeScale(clip, 0.5);
    ASSERT_TRUE(slow.ok());
    highest_slow = std::max(highest_slow, statistic(Features(*slow)));
  }
  std::printf("natural clips >= %.3f, half-speed copies <= %.3f\n", lowest_natural, highest_slow);
  EXPECT_LT(highest_slow, lowest_natural);
  // Deterministic for a seed.
  auto again = FitTempoModel(ptrs, 8, 1);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->centroids, model->centroids);
  EXPECT_EQ(again->stddev, model->stddev);
}

TEST(TempoTest, TinyDataShrinksTheClusterCountAndNoModelMeansNoTest) {
  const FeatureSequence f = Features(natmo::testing::SyntheticWalk(7, 45));
  auto model = FitTempoModel({&f}, 64, 1);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  EXPECT_EQ(model->centroids.rows(), 2);  // 44 frames with an acceleration / 20 per cluster
  EXPECT_GT(model->stddev.minCoeff(), 0.0);
  FeatureSequence one = f;
  one.pieces[0].data.conservativeResize(1, Eigen::NoChange);
  EXPECT_EQ(FitTempoModel({&one}, 64, 1).status().code(), StatusCode::kInvalidArgument);
  TempoAccumulator off(nullptr);
  off.Add(f);
  EXPECT_EQ(off.Statistic(), 0.0);
  EXPECT_EQ(off.frames(), 0);
  // A model filled by hand without Prepare() finds the same centres.
  TempoModel unprepared;
  unprepared.centroids = model->centroids;
  unprepared.mean = model->mean;
  unprepared.stddev = model->stddev;
  ForEachRow(f, [&](const FeatureRow& row) { EXPECT_EQ(unprepared.Nearest(row), model->Nearest(row)); });
}

}  // namespace
}  // namespace natmo
