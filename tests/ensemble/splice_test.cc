// The splice test (ClipScore::splice_z, core/ensemble/clip_scoring.h) on synthetic walks
// the test writes: the trainer calibrates the burst statistic; a walk cut into another walk
// falls under the threshold by it, at the cut; model files carry it and refuse a torn one;
// files from before it score as they did; a rig without every joint turns it off.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/ensemble/walk_ensemble_suite.h"
#include "tests/tiny_models.h"

namespace natmo {
namespace {

using natmo::testing::CanonicalFramesOf;
using natmo::testing::WithWhiteJitter;
using natmo::testing::SyntheticWalk;

class SpliceTest : public natmo::testing::WalkEnsembleSuite {};

TEST_F(SpliceTest, ACutBetweenWalksFallsUnderTheThresholdAtTheCut) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const Calibration& cal = e->info().calibration;
  ASSERT_TRUE(cal.burst);
  EXPECT_GE(cal.burst_stddev, 0.05);
  const ClipScore clean = Score(*e, Walk());
  const ClipScore cut = Score(*e, Spliced(80));
  std::printf("splice z: walk %.2f (burst z %.2f, dip z %.2f), cut %.2f (burst z %.2f, dip z %.2f); threshold %.2f\n",
              clean.splice_z, clean.burst_z, clean.dip_z, cut.splice_z, cut.burst_z, cut.dip_z, e->info().threshold);
  EXPECT_GT(clean.splice_z, e->info().threshold);
  EXPECT_LT(cut.splice_z, e->info().threshold);
  EXPECT_LT(cut.burst_z, clean.burst_z - 3.0);
  EXPECT_DOUBLE_EQ(cut.splice_z, (cut.burst_z + cut.dip_z) / std::sqrt(2.0));
  EXPECT_LE(cut.score, cut.splice_z);
  EXPECT_GE(cut.burst_frame, 78);
  EXPECT_LE(cut.burst_frame, 81);
  // The bursting joint's member is named among the flagged.
  ASSERT_GE(cut.burst_joint, 0);
  const bool named = std::any_of(cut.flagged.begin(), cut.flagged.end(),
                                 [&](int i) { return e->members()[i].group_id == cut.burst_joint; });
  EXPECT_TRUE(named);
}

// A single full-feature model has no member that names a joint; the verdict names the
// joint that bursts where it decided.
TEST_F(SpliceTest, ASingleModelNamesTheJointThatBurstsAtItsVerdict) {
  auto d = LoadTrainingData({dir_->File("t")}, LoadOptions{});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  auto b = natmo::testing::TrainSmallHmmEnsemble(*d, /*ensemble=*/false);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  // Without the coordination and pop tests, which would name the joint themselves: the
  // full-body member's dip or window decides.
  b->mutable_calibration()->clear_coordination_model();
  b->mutable_calibration()->clear_pop_joint_mean();
  b->mutable_calibration()->clear_pop_joint_stddev();
  const auto e = Build(*b);
  ASSERT_TRUE(e);
  auto popped = Walk();
  for (int t : {60, 61})
    popped[t].local[kLRadius] =
        (popped[t].local[kLRadius] * Eigen::Quaterniond(Eigen::AngleAxisd(50 * kDegToRad, Eigen::Vector3d::UnitY())))
            .normalized();
  const ClipScore s = Score(*e, popped);
  std::printf("single model: decided by %s, place %s at frame %d (burst %s at %d)\n", s.decided_by.c_str(),
              s.place.c_str(), s.place_frame, s.burst_joint >= 0 ? std::string(CanonicalJointName(s.burst_joint)).c_str() : "-",
              s.burst_frame);
  EXPECT_NE(s.decided_by, "coordination");
  EXPECT_NE(s.decided_by, "splice");  // a one-joint pop is no splice: the fallback names the joint
  EXPECT_EQ(s.place, "lradius");
  EXPECT_GE(s.place_frame, 58);
  EXPECT_LE(s.place_frame, 66);
  // The clean walk names a place too, but the whole model: nothing bursts near its worst moment.
  EXPECT_FALSE(Score(*e, Walk()).decided_by.empty());
}

// A knee held bent is a pose, not an acceleration: where a single model's full-body member
// decides, the joint out of coordination at that moment is named, not a joint that happens
// to accelerate.
TEST_F(SpliceTest, ASingleModelNamesTheJointOutOfCoordinationWhereItDecided) {
  auto d = LoadTrainingData({dir_->File("t")}, LoadOptions{});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  auto b = natmo::testing::TrainSmallHmmEnsemble(*d, /*ensemble=*/false);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  // The coordination test's own verdict is weakened (its spread x20) so that the full-body
  // member decides; the test still says which joint is out of coordination, and when.
  b->mutable_calibration()->set_coordination_stddev(20 * b->calibration().coordination_stddev());
  const auto e = Build(*b);
  ASSERT_TRUE(e);
  auto bent = Walk();
  for (int t = 55; t < 100; ++t) {
    const double w = std::min({1.0, (t - 55) / 12.0, (100 - t) / 12.0});  // eased in and out
    bent[t].local[kLTibia] =
        (bent[t].local[kLTibia] * Eigen::Quaterniond(Eigen::AngleAxisd(w * 40 * kDegToRad, Eigen::Vector3d::UnitX())))
            .normalized();
  }
  const ClipScore s = Score(*e, bent);
  std::printf("single model, knee bent 40 deg: decided by %s (score %.2f), place %s at frame %d; coordination %s z %.2f at %d\n",
              s.decided_by.c_str(), s.score, s.place.c_str(), s.place_frame,
              s.coordination_joint >= 0 ? std::string(CanonicalJointName(s.coordination_joint)).c_str() : "-",
              s.coordination_z, s.coordination_frame);
  ASSERT_NE(s.decided_by, "coordination");
  EXPECT_EQ(s.coordination_joint, kLTibia);
  EXPECT_LT(s.coordination_z, 0.0);
  EXPECT_EQ(s.place, "ltibia");
}

TEST_F(SpliceTest, ModelFilesCarryItAndRefuseATornOne) {
  const std::string path = dir_->File("splice.natmo");
  ASSERT_TRUE(WriteBundleFile(*bundle_, path).ok());
  auto read = LoadEnsembleFile(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ((*read)->info().calibration.burst_mean, bundle_->calibration().burst_mean());
  EXPECT_EQ((*read)->info().calibration.burst_stddev, bundle_->calibration().burst_stddev());

  v1::ModelBundle negative = *bundle_;
  negative.mutable_calibration()->set_burst_stddev(-0.5);
  auto e = BuildEnsemble(negative, "negative.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("negative.natmo: burst calibration statistics are invalid"), std::string::npos)
      << e.status().message();
  v1::ModelBundle no_dip = *bundle_;
  no_dip.mutable_calibration()->clear_dip_mean();
  no_dip.mutable_calibration()->clear_dip_stddev();
  e = BuildEnsemble(no_dip, "no-dip.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("needs both"), std::string::npos) << e.status().message();
}

TEST_F(SpliceTest, FilesFromBeforeItScoreAsTheyDid) {
  v1::ModelBundle old = *bundle_;
  old.mutable_calibration()->clear_burst_mean();
  old.mutable_calibration()->clear_burst_stddev();
  natmo::testing::ClearDynamicsCalibration(old.mutable_calibration());  // newer than the splice test
  const auto e = Build(old);
  ASSERT_TRUE(e);
  EXPECT_FALSE(e->info().calibration.burst);
  const ClipScore s = Score(*e, Spliced(80));
  EXPECT_EQ(s.splice_z, 0.0);
  EXPECT_EQ(s.burst_z, 0.0);
  EXPECT_EQ(s.burst_frame, -1);
  EXPECT_GT(s.burst, 0.0);  // the statistic is measured; only the test is off
  EXPECT_EQ(s.score, std::min({s.sequence.score, s.window_z, s.tempo_z, s.coordination_z, s.smoothness_z, s.dip_z}));
}

// Sub-degree jitter is neither "too rough" nor "too fast" for a model with this natmo's
// calibration; a file from before it judges both sides as it did.
TEST_F(SpliceTest, JitterUnderADegreeIsNeitherTooRoughNorTooFast) {
  const auto jittered = WithWhiteJitter(Walk(), 0.5, 9);
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const ClipScore now = Score(*e, jittered);
  v1::ModelBundle old = *bundle_;
  old.mutable_calibration()->clear_burst_mean();
  old.mutable_calibration()->clear_burst_stddev();
  const auto before_it = Build(old);
  ASSERT_TRUE(before_it);
  const ClipScore then = Score(*before_it, jittered);
  const Calibration& cal = e->info().calibration;
  std::printf("0.5 deg jitter: smoothness %.3f (calibration %.3f +- %.3f), z %.2f now, %.2f before the floor\n",
              now.smoothness, cal.smoothness_mean, cal.smoothness_stddev, now.smoothness_z, then.smoothness_z);
  ASSERT_GT(now.smoothness, cal.smoothness_mean);  // rougher than the calibration clips
  EXPECT_EQ(now.smoothness_z, 0.0);
  EXPECT_LT(then.smoothness_z, 0.0);
  std::printf("0.5 deg jitter: tempo %.3f (calibration %.3f +- %.3f), z %.2f now, %.2f before the floor\n", now.tempo,
              cal.tempo_mean, cal.tempo_stddev, now.tempo_z, then.tempo_z);
  ASSERT_GT(now.tempo, cal.tempo_mean);  // jitter raises log omega: "faster" than the calibration clips
  EXPECT_EQ(now.tempo_z, 0.0);
  EXPECT_LT(then.tempo_z, 0.0);
  // The same sub-degree jitter on one wrist only is local (a marker, not the capture): its
  // fast side counts as before the floor.
  const auto one_wrist = WithWhiteJitter(Walk(), 0.8, 10, kRWrist);
  const ClipScore local_now = Score(*e, one_wrist), local_then = Score(*before_it, one_wrist);
  std::printf("0.8 deg jitter on the right wrist: tempo %.3f, z %.2f now, %.2f before the floor\n", local_now.tempo,
              local_now.tempo_z, local_then.tempo_z);
  ASSERT_GT(local_now.tempo, cal.tempo_mean);
  EXPECT_LT(local_now.tempo_z, 0.0);
  EXPECT_EQ(local_now.tempo_z, local_then.tempo_z);
  // Slowed motion is still too slow: the floor gates only the fast side.
  std::vector<CanonicalFrame> slowed;
  const auto walk = Walk();
  for (size_t t = 0; t + 1 < walk.size(); ++t) {
    slowed.push_back(walk[t]);
    CanonicalFrame mid = walk[t];
    for (size_t j = 0; j < mid.local.size(); ++j) mid.local[j] = walk[t].local[j].slerp(0.5, walk[t + 1].local[j]);
    mid.root_position = 0.5 * (walk[t].root_position + walk[t + 1].root_position);
    slowed.push_back(mid);
  }
  const ClipScore slow = Score(*e, slowed);
  std::printf("half speed: tempo %.3f, z %.2f\n", slow.tempo, slow.tempo_z);
  EXPECT_LT(slow.tempo, cal.tempo_mean);
  EXPECT_LT(slow.tempo_z, 0.0);
  // Jitter a person sees, on one wrist (marker noise): the verdict names that wrist, or
  // its arm, whichever test decides.
  const auto wrist = WithWhiteJitter(Walk(), 3.0, 11, kRWrist);
  const ClipScore w = Score(*e, wrist);
  std::printf("3 deg jitter on the right wrist: decided by %s, place %s, jitter %s\n", w.decided_by.c_str(), w.place.c_str(),
              w.natural(*e) ? "passed" : "flagged");
  EXPECT_FALSE(w.natural(*e));
  EXPECT_TRUE(w.place == "rwrist" || w.place == "right_arm") << w.place;
}

TEST_F(SpliceTest, ARigWithoutEveryJointTurnsItOff) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  std::array<bool, kNumCanonicalJoints> present;
  present.fill(true);
  present[kLWrist] = false;
  std::vector<std::string> warnings;
  const auto masked = ForAbsentJoints(*e, present, &warnings);
  ASSERT_TRUE(masked);
  EXPECT_FALSE(masked->info().calibration.burst);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("burst"), std::string::npos) << warnings[0];
  EXPECT_EQ(Score(*masked, Spliced(80)).splice_z, 0.0);
}

}  // namespace
}  // namespace natmo
