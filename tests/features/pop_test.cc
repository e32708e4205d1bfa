// The pop test (core/features/pop.h) on synthetic walks the test writes: a segment thrown
// 30 degrees off its path for 1, 3 or 5 frames is found with its joint, first frame and
// length, and measured at about its size; the walk itself has no pop; a twist about the
// bone (which no viewer sees) is none; a joint that stops dead, or turns round, is none;
// rows fed one at a time, or the frames themselves, give what the whole sequence gives; a one-frame pop of a 120-Hz
// clip that the 30-Hz frames do not sample is found at the source rate, in 30-Hz frames; the
// accumulator finds each joint's best span of an exhaustive search.
#include <gtest/gtest.h>

#include "core/common/rotation.h"
#include "core/features/features.h"
#include "core/features/pop.h"
#include "core/retarget/canonical_body.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::CanonicalFramesOf;
using natmo::testing::SyntheticWalk;

// The clip's largest pop, over joints.
struct Found {
  double excess_deg = 0.0;
  int joint = -1, frame = -1, frames = 0;
};
Found Largest(const Pop& p) {
  const int j = p.Largest();
  if (j < 0) return {};
  return {p.joints[j].excess_deg, j, p.joints[j].frame, p.joints[j].frames};
}

Found PopOf(const std::vector<CanonicalFrame>& frames) {
  auto seq = ExtractFeaturesFromFrames(frames, kFeatureRate);
  EXPECT_TRUE(seq.ok()) << seq.status().ToString();
  PopAccumulator p;
  if (seq.ok()) p.Add(*seq);
  return Largest(p.Get());
}

// `frames` with `joint` turned by `degrees` about `axis` (its parent's frame) on frames
// [start, start + length).
std::vector<CanonicalFrame> Popped(std::vector<CanonicalFrame> frames, int joint, int start, int length,
                                   double degrees, const Eigen::Vector3d& axis) {
  const Eigen::Quaterniond turn(Eigen::AngleAxisd(degrees * kDegToRad, axis.normalized()));
  for (int f = start; f < start + length; ++f) frames[f].local[joint] = (turn * frames[f].local[joint]).normalized();
  return frames;
}

TEST(PopTest, APopOfOneToFiveFramesIsFoundWhereItIsAtAboutItsSize) {
  const auto walk = CanonicalFramesOf(SyntheticWalk(77, 150));
  ASSERT_EQ(walk.size(), 150u);
  const Found clean = PopOf(walk);
  std::printf("walk: pop %.2f deg (joint %d, frame %d)\n", clean.excess_deg, clean.joint, clean.frame);
  EXPECT_LT(clean.excess_deg, PopModel::kVisiblePopDeg);
  // Perpendicular to the forearm's bone (X in the T-pose): the hand moves 30 degrees.
  for (int length : {1, 3, 5}) {
    const Found pop = PopOf(Popped(walk, kLRadius, 60, length, 30, Eigen::Vector3d::UnitZ()));
    std::printf("%d-frame pop: %.2f deg (joint %d, frame %d, %d frames)\n", length, pop.excess_deg, pop.joint, pop.frame,
                pop.frames);
    EXPECT_EQ(pop.joint, kLRadius);
    EXPECT_EQ(pop.frame, 60);
    EXPECT_EQ(pop.frames, length);
    // 30 degrees of direction is a chord of 2 sin(15 deg) = 29.7 "degrees"; the walk's own
    // curvature takes a little off.
    EXPECT_GT(pop.excess_deg, 20.0);
    EXPECT_LT(pop.excess_deg, 31.0);
  }
}

TEST(PopTest, ATwistAboutTheBoneIsNoPop) {
  const auto walk = CanonicalFramesOf(SyntheticWalk(77, 150));
  // The forearm's bone is X: its direction does not move.
  const Found twist = PopOf(Popped(walk, kLRadius, 60, 2, 40, TPoseDirection(kLRadius)));
  EXPECT_LT(twist.excess_deg, PopModel::kVisiblePopDeg);
}

// One joint swinging about X at `speeds[f]` degrees a frame (its direction moving by that).
std::vector<CanonicalFrame> Swinging(const std::vector<double>& speeds) {
  std::vector<CanonicalFrame> frames(speeds.size() + 1);
  double angle = 0;
  for (size_t f = 0; f < frames.size(); ++f) {
    for (auto& q : frames[f].local) q = Eigen::Quaterniond::Identity();
    frames[f].local[kLTibia] = Eigen::Quaterniond(Eigen::AngleAxisd(angle * kDegToRad, Eigen::Vector3d::UnitX()));
    if (f < speeds.size()) angle += speeds[f];
  }
  return frames;
}

TEST(PopTest, AJointThatStopsDeadOrTurnsRoundIsNoPop) {
  // A knee extending at 15 degrees a frame (450 deg/s) that locks straight in one frame:
  // the path's velocity jumps, but it does not leave and come back.
  std::vector<double> stop(30, 0.0);
  for (int f = 0; f < 15; ++f) stop[f] = 15.0;
  const Found stopped = PopOf(Swinging(stop));
  std::printf("dead stop: %.2f deg (frame %d)\n", stopped.excess_deg, stopped.frame);
  EXPECT_LT(stopped.excess_deg, PopModel::kVisiblePopDeg);
  // A turnaround at 20 degrees a frame with 10 deg/frame^2: smooth, however fast.
  std::vector<double> turn;
  for (double v = 20; v >= -20; v -= 10) turn.push_back(v);
  for (int f = 0; f < 10; ++f) turn.insert(turn.begin(), 20.0), turn.push_back(-20.0);
  const Found turned = PopOf(Swinging(turn));
  std::printf("turnaround: %.2f deg (frame %d)\n", turned.excess_deg, turned.frame);
  EXPECT_LT(turned.excess_deg, PopModel::kVisiblePopDeg);
  // The same stop with a 20-degree one-frame pop across the path just before it is a pop.
  // (Along the path it would land next to the frame after: a hitch in time, which the
  // chord-and-anchors distance reads as small.)
  auto popped = Popped(Swinging(stop), kLTibia, 10, 1, 20, Eigen::Vector3d::UnitZ());
  const Found pop = PopOf(popped);
  EXPECT_EQ(pop.joint, kLTibia);
  EXPECT_EQ(pop.frame, 10);
  EXPECT_GT(pop.excess_deg, 12.0);
}

TEST(PopTest, RowsOneAtATimeOrFramesGiveTheWholeSequencesPop) {
  const auto frames = Popped(CanonicalFramesOf(SyntheticWalk(5, 120)), kRHumerus, 117, 2, 25, Eigen::Vector3d::UnitY());
  auto seq = ExtractFeaturesFromFrames(frames, kFeatureRate);
  ASSERT_TRUE(seq.ok());
  PopAccumulator whole, rows;
  whole.Add(*seq);
  int added = 0;
  ForEachRow(*seq, [&](const FeatureRow& row) {
    rows.Add(row);
    // Asking mid-stream changes nothing that follows.
    if (++added % 7 == 0) (void)rows.Get();
  });
  const Pop pa = whole.Get(), pb = rows.Get();
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    EXPECT_EQ(pa.joints[j].excess_deg, pb.joints[j].excess_deg) << j;
    EXPECT_EQ(pa.joints[j].frame, pb.joints[j].frame) << j;
    EXPECT_EQ(pa.joints[j].frames, pb.joints[j].frames) << j;
  }
  const Found a = Largest(pa);
  // A pop in the clip's last frames is found from the acceleration before it alone.
  EXPECT_EQ(a.joint, kRHumerus);
  EXPECT_EQ(a.frame, 117);
  EXPECT_GT(a.excess_deg, 15.0);
  // The canonical frames themselves give the rows' pops (a direction does not see the
  // rotation's sign, which a row's hemisphere may flip), to float rounding.
  PopAccumulator from_frames;
  for (const auto& f : frames) from_frames.Add(f);
  const Pop pc = from_frames.Get();
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    EXPECT_EQ(pc.joints[j].frame, pa.joints[j].frame) << j;
    EXPECT_NEAR(pc.joints[j].excess_deg, pa.joints[j].excess_deg, 1e-3) << j;
  }
  // Too short a clip has no span.
  PopAccumulator short_clip;
  for (int i = 0; i < 3; ++i) short_clip.Add(FeatureRow(seq->pieces[0].data.row(i)));
  EXPECT_EQ(short_clip.Get().Largest(), -1);
}

// Each joint's pop is weighed against the same joint's on the calibration clips: a wrist
// that flips in every capture does not outweigh a smaller pop of a femur that never does,
// and pops under what a person sees count as no worse than usual.
// A 120-Hz walk with a one-frame pop on frame 241 (the 30-Hz frames sample every fourth,
// 240 and 244): gone from the 30-Hz test, found at the source rate at its size, in 30-Hz
// frame 60; merged, the larger span wins. At 30 Hz the source-rate test does nothing.
TEST(PopTest, APopBetweenTheThirtyHertzFramesIsFoundAtTheSourceRate) {
  const auto walk = CanonicalFramesOf(SyntheticWalk(77, 600, 120.0));
  ASSERT_EQ(walk.size(), 600u);
  const auto popped = Popped(walk, kLRadius, 241, 1, 30, Eigen::Vector3d::UnitZ());
  std::vector<CanonicalFrame> sampled;
  for (size_t f = 0; f < popped.size(); f += 4) sampled.push_back(popped[f]);
  const Found at_30hz = PopOf(sampled);
  EXPECT_LT(at_30hz.excess_deg, PopModel::kVisiblePopDeg);

  const Pop source = SourceRatePop(popped, 120.0);
  const Found found = Largest(source);
  std::printf("120-Hz pop: %.2f deg (joint %d, 30-Hz frame %d, %d frames); at 30 Hz %.2f deg\n", found.excess_deg,
              found.joint, found.frame, found.frames, at_30hz.excess_deg);
  EXPECT_EQ(found.joint, kLRadius);
  EXPECT_EQ(found.frame, 60);
  EXPECT_EQ(found.frames, 1);
  EXPECT_GT(found.excess_deg, 25.0);
  EXPECT_LT(found.excess_deg, 31.0);
  // The clean walk at 120 Hz has no visible pop either.
  EXPECT_LT(Largest(SourceRatePop(walk, 120.0)).excess_deg, PopModel::kVisiblePopDeg);

  auto seq = ExtractFeaturesFromFrames(sampled, kFeatureRate);
  ASSERT_TRUE(seq.ok());
  PopAccumulator p;
  p.Add(*seq);
  Pop merged = p.Get();
  merged.KeepLarger(source);
  EXPECT_EQ(merged.Largest(), kLRadius);
  EXPECT_DOUBLE_EQ(merged.joints[kLRadius].excess_deg, found.excess_deg);
  for (int j = 0; j < kNumCanonicalJoints; ++j)
    EXPECT_GE(merged.joints[j].excess_deg, std::max(p.Get().joints[j].excess_deg, source.joints[j].excess_deg) - 1e-12);

  EXPECT_EQ(SourceRatePop(sampled, 30.0).Largest(), -1);
  EXPECT_FALSE(SourceRatePopAccumulator::Applies(kFeatureRate));
  EXPECT_TRUE(SourceRatePopAccumulator::Applies(60.0));
}

// Each joint's largest pop, from every span of every length the definition (pop.h)
// allows: written over the whole clip in double precision, without the accumulator's ring
// or its skipping of spans that cannot beat a joint's best.
std::array<PopSpan, kNumCanonicalJoints> ExhaustivePops(const std::vector<CanonicalFrame>& frames) {
  std::array<PopSpan, kNumCanonicalJoints> best{};
  const int n_frames = static_cast<int>(frames.size());
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    std::vector<Eigen::Vector3d> d;
    for (const auto& f : frames) d.push_back(f.local[j].normalized() * TPoseDirection(j));
    for (int first = 1; first < n_frames; ++first)
      for (int n = 1; n <= PopAccumulator::kMaxSpan && first + n < n_frames; ++n) {
        const int a = first - 1, b = first + n;
        const bool before = a >= 2, after = b + 2 < n_frames;
        if (!before && !after) continue;
        double least = 1e300;
        for (int k = 1; k <= n; ++k) {
          const Eigen::Vector3d& u = d[a + k];
          least = std::min({least, (u - d[a] - (d[b] - d[a]) * (static_cast<double>(k) / (n + 1))).norm(),
                            (u - d[a]).norm(), (u - d[b]).norm()});
        }
        double acceleration = 0;
        if (before) acceleration = (d[a] - 2 * d[a - 1] + d[a - 2]).norm();
        if (after) acceleration = std::max(acceleration, (d[b + 2] - 2 * d[b + 1] + d[b]).norm());
        const double excess =
            (least - PopAccumulator::kCurvatureAllowance * (n + 1) * (n + 1) / 8.0 * acceleration) * kRadToDeg;
        if (excess > best[j].excess_deg) best[j] = PopSpan{excess, first, n};
      }
  }
  return best;
}

// The accumulator, which skips the spans that cannot beat a joint's best so far, finds
// every joint's best span of the exhaustive search: on a 120-Hz walk (small steps, where
// most spans are skipped) with pops of 2 to 40 degrees on five joints, and on the walk alone.
TEST(PopTest, EveryJointsLargestPopIsWhatAnExhaustiveSearchFinds) {
  const auto walk = CanonicalFramesOf(SyntheticWalk(5, 900, 120.0));
  auto popped = Popped(walk, kLRadius, 100, 1, 40, Eigen::Vector3d::UnitZ());
  popped = Popped(popped, kRFemur, 300, 3, 12, Eigen::Vector3d::UnitX());
  popped = Popped(popped, kHead, 500, 5, 6, Eigen::Vector3d::UnitZ());
  popped = Popped(popped, kLTibia, 650, 2, 2, Eigen::Vector3d::UnitX());
  popped = Popped(popped, kRHumerus, 896, 2, 20, Eigen::Vector3d::UnitY());  // near the end: no after-acceleration
  for (const std::vector<CanonicalFrame>* frames : std::vector<const std::vector<CanonicalFrame>*>{&walk, &popped}) {
    PopAccumulator accumulated;
    for (const auto& f : *frames) accumulated.Add(f);
    const Pop got = accumulated.Get();
    const auto want = ExhaustivePops(*frames);
    for (int j = 0; j < kNumCanonicalJoints; ++j) {
      SCOPED_TRACE(CanonicalJointName(j));
      EXPECT_NEAR(got.joints[j].excess_deg, want[j].excess_deg, 1e-3);
      EXPECT_EQ(got.joints[j].frame, want[j].frame);
      EXPECT_EQ(got.joints[j].frames, want[j].frames);
    }
    if (frames == &popped) {
      EXPECT_GT(want[kLRadius].excess_deg, 30.0);
    }
  }
}

TEST(PopTest, EachJointIsJudgedAgainstItsOwnCalibration) {
  PopModel model;
  model.joint_mean.assign(kNumCanonicalJoints, PopModel::Scale(1.0));
  model.joint_stddev.assign(kNumCanonicalJoints, PopModel::kMinJointSpread);
  model.joint_mean[kLWrist] = PopModel::Scale(20.0), model.joint_stddev[kLWrist] = 0.5;
  Pop pop;
  pop.joints[kLWrist] = PopSpan{40.0, 10, 1};
  pop.joints[kRFemur] = PopSpan{12.0, 50, 2};
  int joint = -1;
  const double femur = (PopModel::Scale(12.0) - PopModel::Scale(1.0)) / PopModel::kMinJointSpread;  // 5.2
  const double wrist = (PopModel::Scale(40.0) - PopModel::Scale(20.0)) / 0.5;                          // 1.2
  ASSERT_GT(femur, wrist);
  EXPECT_DOUBLE_EQ(model.JointStatistic(pop, &joint), femur);
  EXPECT_EQ(joint, kRFemur);
  Pop small;
  small.joints[kRFemur] = PopSpan{4.0, 50, 1};  // over its calibration, but under the visible floor
  EXPECT_DOUBLE_EQ(model.JointStatistic(small, &joint), 0.0);
  EXPECT_EQ(joint, kRFemur);
  EXPECT_DOUBLE_EQ(model.JointStatistic(Pop{}, &joint), 0.0);
  EXPECT_EQ(joint, -1);
}

}  // namespace
}  // namespace natmo
