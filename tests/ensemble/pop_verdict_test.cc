// The pop test in the verdict (ClipScore::pop_z, core/ensemble/clip_scoring.h) on synthetic
// walks the test writes: the trainer calibrates every joint; a two-frame pop of one forearm
// in a walk the model knows falls under the threshold by it, named with its joint, frame and
// length, and its member flagged, while the walk itself does not; a stream says what the
// whole clip says; model files carry it and refuse a torn one; files from before it score
// as they did. At 120 Hz, a one-frame pop that the 30-Hz frames skip is caught at the
// source rate, offline, streamed and from canonical frames alike, by models calibrated with
// it and not by files from before it; at 100 Hz a file and its stream agree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "tests/ensemble/walk_ensemble_suite.h"

namespace natmo {
namespace {


class PopVerdictTest : public natmo::testing::WalkEnsembleSuite {
 protected:
  // The walk with its left forearm thrown 40 degrees across its path on frames 60 and 61.
  static std::vector<CanonicalFrame> Popped() {
    auto frames = Walk();
    const Eigen::Quaterniond turn(Eigen::AngleAxisd(40 * kDegToRad, Eigen::Vector3d::UnitZ()));
    for (int t : {60, 61}) frames[t].local[kLRadius] = (turn * frames[t].local[kLRadius]).normalized();
    return frames;
  }
};

TEST_F(PopVerdictTest, TheTrainerCalibratesEveryJoint) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const PopModel& pop = e->info().calibration.pop;
  ASSERT_FALSE(pop.empty());
  ASSERT_EQ(pop.joint_mean.size(), static_cast<size_t>(kNumCanonicalJoints));
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    EXPECT_TRUE(std::isfinite(pop.joint_mean[j])) << j;
    EXPECT_GE(pop.joint_stddev[j], PopModel::kMinJointSpread) << j;
  }
  EXPECT_GE(pop.clip_stddev, PopModel::kMinClipSpread);
}

TEST_F(PopVerdictTest, APopFallsUnderTheThresholdWhereItIsAndTheWalkDoesNot) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const double threshold = e->info().threshold;
  const ClipScore clean = Score(*e, Walk());
  const ClipScore popped = Score(*e, Popped());
  std::printf("pop z: walk %.2f (%.1f deg), popped %.2f (%.1f deg, joint %d, frame %d, %d frames); threshold %.2f; "
              "popped decided by %s\n",
              clean.pop_z, clean.pop, popped.pop_z, popped.pop, popped.pop_joint, popped.pop_frame, popped.pop_frames,
              threshold, popped.decided_by.c_str());
  EXPECT_GT(clean.pop_z, threshold);
  EXPECT_LT(popped.pop_z, threshold);
  EXPECT_LE(popped.score, popped.pop_z);
  EXPECT_EQ(popped.pop_joint, kLRadius);
  EXPECT_EQ(popped.pop_frame, 60);
  EXPECT_EQ(popped.pop_frames, 2);
  EXPECT_GT(popped.pop, 25.0);  // 40 degrees of direction, less the walk's own curvature
  const bool named = std::any_of(popped.flagged.begin(), popped.flagged.end(),
                                 [&](int i) { return e->members()[i].group_id == kLRadius; });
  EXPECT_TRUE(named);
  if (popped.decided_by == "pop") {
    EXPECT_EQ(popped.place, "lradius");
    EXPECT_EQ(popped.place_frame, 60);
  }
}

TEST_F(PopVerdictTest, AStreamSaysWhatTheWholeClipSays) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const auto frames = Popped();
  const ClipScore offline = Score(*e, frames);
  const ClipScore streamed = StreamSummary(e, frames, kFeatureRate);
  EXPECT_NEAR(streamed.pop_z, offline.pop_z, 1e-9);
  EXPECT_EQ(streamed.pop, offline.pop);
  EXPECT_EQ(streamed.pop_joint, offline.pop_joint);
  EXPECT_EQ(streamed.pop_frame, offline.pop_frame);
  EXPECT_EQ(streamed.pop_frames, offline.pop_frames);
}

// The training walk at 120 Hz with its left forearm thrown 40 degrees on input frame 241
// alone: the 30-Hz frames are 240 and 244.
Motion PoppedBetweenSamples() {
  Motion m = natmo::testing::SyntheticWalk(5, 600, 120.0);
  const int radius = m.skeleton.FindJoint("lradius");
  EXPECT_GE(radius, 0);
  m.rotation(241, radius) = (m.rotation(241, radius) * Eigen::Quaterniond(Eigen::AngleAxisd(40 * kDegToRad, Eigen::Vector3d::UnitZ()))).normalized();
  return m;
}

TEST_F(PopVerdictTest, APopBetweenTheThirtyHertzFramesIsCaughtAtTheSourceRate) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  ASSERT_TRUE(e->info().calibration.pop.source_rate);
  const Motion popped = PoppedBetweenSamples();
  auto offline = ScoreMotion(*e, popped);
  ASSERT_TRUE(offline.ok()) << offline.status().ToString();
  auto clean = ScoreMotion(*e, natmo::testing::SyntheticWalk(5, 600, 120.0));
  ASSERT_TRUE(clean.ok()) << clean.status().ToString();
  std::printf("120 Hz: clean pop z %.2f (%.1f deg); popped %.2f (%.1f deg, joint %d, frame %d); threshold %.2f\n",
              clean->pop_z, clean->pop, offline->pop_z, offline->pop, offline->pop_joint, offline->pop_frame,
              e->info().threshold);
  EXPECT_GT(clean->pop_z, e->info().threshold);
  EXPECT_LT(offline->pop_z, e->info().threshold);
  EXPECT_EQ(offline->pop_joint, kLRadius);
  EXPECT_EQ(offline->pop_frame, 60);
  EXPECT_EQ(offline->pop_frames, 1);
  EXPECT_GT(offline->pop, 25.0);

  // Streamed at 120 Hz, and sent as canonical frames at 120 Hz: the same pop.
  const auto frames = natmo::testing::CanonicalFramesOf(popped);
  ASSERT_EQ(frames.size(), 600u);
  const ClipScore streamed = StreamSummary(e, frames, 120.0);
  EXPECT_EQ(streamed.pop, offline->pop);
  EXPECT_EQ(streamed.pop_joint, offline->pop_joint);
  EXPECT_EQ(streamed.pop_frame, offline->pop_frame);
  EXPECT_NEAR(streamed.pop_z, offline->pop_z, 1e-9);
  const Pop source = SourceRatePopFor(*e, frames, 120.0);
  EXPECT_EQ(source.joints[kLRadius].excess_deg, offline->pop);

  // A file from before the source-rate test reads the 30-Hz frames only: no pop there.
  v1::ModelBundle old = *bundle_;
  old.mutable_calibration()->clear_pop_source_rate();
  const auto before = Build(old);
  ASSERT_TRUE(before);
  EXPECT_FALSE(before->info().calibration.pop.source_rate);
  auto old_score = ScoreMotion(*before, popped);
  ASSERT_TRUE(old_score.ok());
  EXPECT_LT(old_score->pop, PopModel::kVisiblePopDeg);
  EXPECT_GE(old_score->pop_z, 0.0);
  EXPECT_EQ(SourceRatePopFor(*before, frames, 120.0).Largest(), -1);
}

// At a rate that is no multiple of 30 Hz (100 Hz: the 30-Hz frames fall between the
// clip's), a model that reads the source rate's pops retargets the clip's own frames and
// resamples them, as a stream of the clip does: the file scored offline and the clip
// streamed at its rate give one verdict, member by member. (A file from before it
// resamples the motion first, and keeps doing so.)
TEST_F(PopVerdictTest, AtARateThatIsNoMultipleOfThirtyAFileAndItsStreamAgree) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const Motion m = natmo::testing::SyntheticWalk(5, 500, 100.0);
  auto offline = ScoreMotion(*e, m);
  ASSERT_TRUE(offline.ok()) << offline.status().ToString();
  const ClipScore streamed = StreamSummary(e, natmo::testing::CanonicalFramesOf(m), 100.0);
  EXPECT_NEAR(streamed.score, offline->score, 1e-9);
  EXPECT_NEAR(streamed.sequence.score, offline->sequence.score, 1e-9);
  EXPECT_NEAR(streamed.window_z, offline->window_z, 1e-9);
  EXPECT_NEAR(streamed.coordination_z, offline->coordination_z, 1e-9);
  EXPECT_EQ(streamed.pop, offline->pop);
  ASSERT_EQ(streamed.sequence.members.size(), offline->sequence.members.size());
  for (size_t i = 0; i < offline->sequence.members.size(); ++i)
    EXPECT_NEAR(streamed.sequence.members[i].normalized, offline->sequence.members[i].normalized, 1e-9) << i;
}

TEST_F(PopVerdictTest, ModelFilesCarryItAndRefuseATornOne) {
  const std::string path = dir_->File("pop.natmo");
  ASSERT_TRUE(WriteBundleFile(*bundle_, path).ok());
  auto read = LoadEnsembleFile(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  const PopModel& pop = (*read)->info().calibration.pop;
  ASSERT_EQ(pop.joint_mean.size(), static_cast<size_t>(kNumCanonicalJoints));
  for (int j = 0; j < kNumCanonicalJoints; ++j) EXPECT_EQ(pop.joint_mean[j], bundle_->calibration().pop_joint_mean(j));
  EXPECT_EQ(pop.clip_stddev, bundle_->calibration().pop_clip_stddev());
  EXPECT_TRUE(pop.source_rate);

  v1::ModelBundle torn = *bundle_;
  torn.mutable_calibration()->mutable_pop_joint_stddev()->RemoveLast();
  auto e = BuildEnsemble(torn, "torn.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("torn.natmo: pop calibration has 18 means and 17 spreads for 18 joints"),
            std::string::npos)
      << e.status().message();
  v1::ModelBundle negative = *bundle_;
  negative.mutable_calibration()->set_pop_joint_stddev(kRFemur, -1.0);
  e = BuildEnsemble(negative, "negative.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("negative.natmo: pop calibration of joint rfemur is invalid"), std::string::npos)
      << e.status().message();
  v1::ModelBundle nan_clip = *bundle_;
  nan_clip.mutable_calibration()->set_pop_clip_mean(std::nan(""));
  e = BuildEnsemble(nan_clip, "nan.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("nan.natmo: pop calibration's clip statistics are invalid"), std::string::npos)
      << e.status().message();
}

TEST_F(PopVerdictTest, FilesFromBeforeItScoreAsTheyDid) {
  v1::ModelBundle old = *bundle_;
  old.mutable_calibration()->clear_pop_joint_mean();
  old.mutable_calibration()->clear_pop_joint_stddev();
  old.mutable_calibration()->clear_pop_clip_mean();
  old.mutable_calibration()->clear_pop_clip_stddev();
  natmo::testing::ClearDynamicsCalibration(old.mutable_calibration());  // newer than the pop test
  const auto e = Build(old);
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->info().calibration.pop.empty());
  const ClipScore s = Score(*e, Popped());
  EXPECT_EQ(s.pop_z, 0.0);
  EXPECT_EQ(s.pop_joint, -1);
  EXPECT_EQ(s.pop_frame, -1);
  EXPECT_EQ(s.score,
            std::min({s.sequence.score, s.window_z, s.tempo_z, s.coordination_z, s.smoothness_z, s.dip_z, s.splice_z}));
}

}  // namespace
}  // namespace natmo
