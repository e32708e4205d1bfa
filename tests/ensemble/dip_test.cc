// The dip test (ClipScore::dip_z, core/ensemble/clip_scoring.h) on synthetic walks the
// test writes: the trainer calibrates it per member; a two-frame pop on one joint makes the
// clip dip at that joint's member and frame, while the same joint held off its path for the
// whole clip (what a performer the model knows less looks like) lowers the member's
// sequence score and its dip far less than the pop does; model files carry it, refuse a torn one, and files
// from before it score as they did.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/groups.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/tiny_models.h"

namespace natmo {
namespace {

using natmo::testing::CanonicalFramesOf;
using natmo::testing::SyntheticWalk;
using natmo::testing::TempDir;

class DipTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(dir_, "t", 6, 150, 5)}, LoadOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    data_ = std::move(d).value();
    auto b = natmo::testing::TrainSmallHmmEnsemble(data_);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    bundle_ = std::move(b).value();
    auto e = BuildEnsemble(bundle_, "dip");
    ASSERT_TRUE(e.ok()) << e.status().ToString();
    ensemble_ = *e;
  }
  ClipScore Score(const std::vector<CanonicalFrame>& frames) const {
    auto s = ScoreCanonicalFrames(*ensemble_, frames);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? *s : ClipScore{};
  }
  TempDir dir_;
  TrainingData data_;
  v1::ModelBundle bundle_;
  std::shared_ptr<const Ensemble> ensemble_;
};

int Member(const Ensemble& e, const std::string& group) {
  for (size_t i = 0; i < e.members().size(); ++i)
    if (e.members()[i].name == group) return static_cast<int>(i);
  return -1;
}

TEST_F(DipTest, TheTrainerCalibratesEveryMember) {
  const Calibration& cal = ensemble_->info().calibration;
  ASSERT_TRUE(cal.dip());
  ASSERT_EQ(cal.dip_mean.size(), ensemble_->members().size());
  for (size_t i = 0; i < cal.dip_mean.size(); ++i) {
    EXPECT_TRUE(std::isfinite(cal.dip_mean[i])) << i;
    EXPECT_LT(cal.dip_mean[i], 0.0) << i;  // a clip's worst window is below its own level
    EXPECT_GE(cal.dip_stddev[i], 0.1) << i;
  }
  EXPECT_GE(cal.dip_clip_stddev, 0.1);
}

TEST_F(DipTest, APopDipsWhereItIsAndAWholeClipOffsetDoesNot) {
  const auto clean = CanonicalFramesOf(SyntheticWalk(77, 150, 30.0));
  const ClipScore base = Score(clean);
  // Two frames of the left elbow snapped 50 degrees off and back.
  auto popped = clean;
  for (int t : {80, 81})
    popped[t].local[kLRadius] =
        (popped[t].local[kLRadius] * Eigen::Quaterniond(Eigen::AngleAxisd(50 * kDegToRad, Eigen::Vector3d::UnitY()))).normalized();
  const ClipScore pop = Score(popped);
  EXPECT_LT(pop.dip_z, base.dip_z - 3.0);
  ASSERT_GE(pop.dip_member, 0);
  // The member reads the elbow (its joint, its limb or the whole body), and the window
  // that dips ends on the pop.
  const auto& joints = FeatureGroups()[ensemble_->members()[pop.dip_member].group_id].joints;
  EXPECT_NE(std::find(joints.begin(), joints.end(), kLRadius), joints.end()) << ensemble_->members()[pop.dip_member].name;
  EXPECT_GE(pop.dip_frame, 80);
  EXPECT_LE(pop.dip_frame, 81 + ensemble_->members()[pop.dip_member].norm.window_frames);
  EXPECT_LE(pop.score, pop.dip_z);
  // The verdict names the same place: a member that reads the elbow, at the pop.
  std::printf("pop: decided by %s, place %s at frame %d\n", pop.decided_by.c_str(), pop.place.c_str(), pop.place_frame);
  EXPECT_FALSE(pop.decided_by.empty());
  const auto place = std::find_if(ensemble_->members().begin(), ensemble_->members().end(),
                                  [&](const natmo::Member& m) { return m.name == pop.place; });
  ASSERT_NE(place, ensemble_->members().end()) << pop.place;
  ASSERT_GE(place->group_id, 0);
  EXPECT_NE(FeatureGroups()[place->group_id].kind, GroupKind::kFullBody);
  const auto& read = FeatureGroups()[place->group_id].joints;
  EXPECT_NE(std::find(read.begin(), read.end(), kLRadius), read.end()) << pop.place;
  EXPECT_GE(pop.place_frame, 78);
  EXPECT_LE(pop.place_frame, 84);
  // The same elbow held 25 degrees off for the whole clip: its own member's sequence
  // score falls (1.0 -> -13.8 here), its dip by a tenth of the pop's (-1 -> -21, the
  // pop's -197): the level falls with the clip.
  auto offset = clean;
  for (auto& f : offset)
    f.local[kLRadius] = (f.local[kLRadius] * Eigen::Quaterniond(Eigen::AngleAxisd(25 * kDegToRad, Eigen::Vector3d::UnitY()))).normalized();
  const ClipScore off = Score(offset);
  const int elbow = Member(*ensemble_, "lradius");
  ASSERT_GE(elbow, 0);
  const double sequence_drop = base.sequence.members[elbow].normalized - off.sequence.members[elbow].normalized;
  const double dip_drop = base.member_dip[elbow] - off.member_dip[elbow];
  std::printf("elbow: sequence score %.2f -> %.2f (held off), dip %.2f -> %.2f (held off), %.2f (pop)\n",
              base.sequence.members[elbow].normalized, off.sequence.members[elbow].normalized, base.member_dip[elbow],
              off.member_dip[elbow], pop.member_dip[elbow]);
  EXPECT_GT(sequence_drop, 1.0);
  EXPECT_LT(std::abs(dip_drop), 0.25 * (base.member_dip[elbow] - pop.member_dip[elbow]));
}

TEST_F(DipTest, ModelFilesCarryItAndRefuseATornOne) {
  const std::string path = dir_.File("dip.natmo");
  ASSERT_TRUE(WriteBundleFile(bundle_, path).ok());
  auto read = LoadEnsembleFile(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ((*read)->info().calibration.dip_mean, ensemble_->info().calibration.dip_mean);
  EXPECT_EQ((*read)->info().calibration.dip_clip_mean, ensemble_->info().calibration.dip_clip_mean);

  v1::ModelBundle torn = bundle_;
  torn.mutable_calibration()->mutable_dip_mean()->RemoveLast();
  auto e = BuildEnsemble(torn, "torn.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("dip calibration has 25 means and 26 spreads for 26 members"), std::string::npos)
      << e.status().message();
  v1::ModelBundle negative = bundle_;
  negative.mutable_calibration()->set_dip_stddev(3, -1.0);
  e = BuildEnsemble(negative, "negative.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("member 3"), std::string::npos) << e.status().message();
}

TEST_F(DipTest, FilesFromBeforeItScoreAsTheyDid) {
  v1::ModelBundle old = bundle_;
  old.mutable_calibration()->clear_dip_mean();
  old.mutable_calibration()->clear_dip_stddev();
  old.mutable_calibration()->clear_dip_clip_mean();
  old.mutable_calibration()->clear_dip_clip_stddev();
  old.mutable_calibration()->clear_burst_mean();  // the splice test came after, and needs the dip
  old.mutable_calibration()->clear_burst_stddev();
  natmo::testing::ClearDynamicsCalibration(old.mutable_calibration());  // and the dynamics test
  auto e = BuildEnsemble(old, "old.natmo");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_FALSE((*e)->info().calibration.dip());
  const auto frames = CanonicalFramesOf(SyntheticWalk(78, 120, 30.0));
  auto s = ScoreCanonicalFrames(**e, frames);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->dip_z, 0.0);
  EXPECT_EQ(s->dip_member, -1);
  EXPECT_EQ(s->score, std::min({s->sequence.score, s->window_z, s->tempo_z, s->coordination_z, s->smoothness_z}));
}

TEST_F(DipTest, RecalibratingAModelOnItsDataGivesItsCalibrationAgain) {
  auto base = RecalibrationBase(bundle_, data_);
  ASSERT_TRUE(base.ok()) << base.status().ToString();
  EXPECT_FALSE(base->has_calibration());
  ASSERT_TRUE(SetTrainingThreshold(data_, 0.05, &*base).ok());
  EXPECT_EQ(base->calibration().SerializeAsString(), bundle_.calibration().SerializeAsString());
  EXPECT_EQ(base->threshold(), bundle_.threshold());
  // A model refit on every clip has no unseen clip left to recalibrate on.
  v1::ModelBundle refit = bundle_;
  refit.set_threshold_source("training-quantile:0.05, refit:6");
  EXPECT_EQ(RecalibrationBase(refit, data_).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace natmo
