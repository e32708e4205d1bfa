// The dynamics test (ClipScore::dynamics_z, core/ensemble/clip_scoring.h) on synthetic
// walks the suite writes: the trainer calibrates it on the HMM members that read a limb or
// the whole body; a walk cut into another walk is unpredictable from its past at the cut,
// the walk itself is not; a file and its stream agree; model files carry it and refuse a
// torn one; files from before it score as they did.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/groups.h"
#include "tests/ensemble/walk_ensemble_suite.h"

namespace natmo {
namespace {

class DynamicsTest : public natmo::testing::WalkEnsembleSuite {
 protected:
  static bool SpansJoints(const Member& m) {
    return m.group_id < 0 || FeatureGroups()[m.group_id].kind == GroupKind::kLimb ||
           FeatureGroups()[m.group_id].kind == GroupKind::kFullBody;
  }
};

TEST_F(DynamicsTest, TheTrainerCalibratesTheLimbAndFullBodyHmms) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const Calibration& cal = e->info().calibration;
  ASSERT_TRUE(cal.dynamics());
  std::vector<int> want;
  for (size_t i = 0; i < e->members().size(); ++i)
    if (SpansJoints(e->members()[i])) want.push_back(static_cast<int>(i));
  EXPECT_EQ(cal.dynamics_members, want);
  EXPECT_EQ(want.size(), 7u) << "six limbs and the full body";
  for (size_t j = 0; j < cal.dynamics_members.size(); ++j) {
    EXPECT_TRUE(std::isfinite(cal.dynamics_mean[j])) << j;
    EXPECT_GE(cal.dynamics_stddev[j], 0.1) << j;
  }
  EXPECT_GE(cal.dynamics_clip_stddev, 0.1);
}

TEST_F(DynamicsTest, ACutIsUnpredictableFromItsPastAtTheCut) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  const ClipScore clean = Score(*e, Walk());
  const ClipScore cut = Score(*e, Spliced(80));
  std::printf("dynamics z: walk %.2f, cut %.2f at frame %d (%s); threshold %.2f; decided by %s\n", clean.dynamics_z,
              cut.dynamics_z, cut.dynamics_frame,
              cut.dynamics_member >= 0 ? e->members()[cut.dynamics_member].name.c_str() : "-", e->info().threshold,
              cut.decided_by.c_str());
  EXPECT_GT(clean.dynamics_z, e->info().threshold);
  EXPECT_LT(cut.dynamics_z, clean.dynamics_z - 3.0);
  EXPECT_LE(cut.score, cut.dynamics_z);
  ASSERT_GE(cut.dynamics_member, 0);
  EXPECT_TRUE(SpansJoints(e->members()[cut.dynamics_member]));
  EXPECT_GE(cut.dynamics_frame, 79);
  EXPECT_LE(cut.dynamics_frame, 82);
  // Every tested member's lowest gain is in the clip score; the untested members' too.
  for (const int i : e->info().calibration.dynamics_members) EXPECT_TRUE(std::isfinite(cut.member_gain[i])) << i;
}

TEST_F(DynamicsTest, AFileAndItsStreamAgree) {
  const auto e = Build(*bundle_);
  ASSERT_TRUE(e);
  for (const auto& frames : {Walk(), Spliced(60)}) {
    const ClipScore offline = Score(*e, frames);
    const ClipScore streamed = StreamSummary(e, frames, 30.0);
    EXPECT_NEAR(streamed.dynamics_z, offline.dynamics_z, 1e-4 * std::max(1.0, std::abs(offline.dynamics_z)));
    EXPECT_EQ(streamed.dynamics_member, offline.dynamics_member);
    EXPECT_EQ(streamed.dynamics_frame, offline.dynamics_frame);
    EXPECT_NEAR(streamed.score, offline.score, 1e-4 * std::max(1.0, std::abs(offline.score)));
    EXPECT_EQ(streamed.decided_by, offline.decided_by);
  }
}

TEST_F(DynamicsTest, ModelFilesCarryItAndRefuseATornOne) {
  const std::string path = dir_->File("dynamics.natmo");
  ASSERT_TRUE(WriteBundleFile(*bundle_, path).ok());
  auto read = LoadEnsembleFile(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  const auto built = Build(*bundle_);
  ASSERT_TRUE(built);
  const Calibration& want = built->info().calibration;
  EXPECT_EQ((*read)->info().calibration.dynamics_members, want.dynamics_members);
  EXPECT_EQ((*read)->info().calibration.dynamics_mean, want.dynamics_mean);
  EXPECT_EQ((*read)->info().calibration.dynamics_clip_stddev, want.dynamics_clip_stddev);

  const auto refused = [](const v1::ModelBundle& b, const std::string& says) {
    auto e = BuildEnsemble(b, "torn.natmo");
    ASSERT_FALSE(e.ok()) << says;
    EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(e.status().message().find(says), std::string::npos) << e.status().message();
  };
  v1::ModelBundle torn = *bundle_;
  torn.mutable_calibration()->mutable_dynamics_mean()->RemoveLast();
  refused(torn, "dynamics calibration has 7 members, 6 means and 7 spreads");
  v1::ModelBundle beyond = *bundle_;
  beyond.mutable_calibration()->set_dynamics_member(2, 99);
  refused(beyond, "names member 99");
  v1::ModelBundle twice = *bundle_;
  twice.mutable_calibration()->set_dynamics_member(1, twice.calibration().dynamics_member(0));
  refused(twice, "each once");
  v1::ModelBundle negative = *bundle_;
  negative.mutable_calibration()->set_dynamics_stddev(0, -1.0);
  refused(negative, "dynamics calibration of member");
  v1::ModelBundle clip = *bundle_;
  clip.mutable_calibration()->set_dynamics_clip_stddev(std::nan(""));
  refused(clip, "dynamics calibration's clip statistics are invalid");
}

TEST_F(DynamicsTest, FilesFromBeforeItScoreAsTheyDid) {
  v1::ModelBundle old = *bundle_;
  natmo::testing::ClearDynamicsCalibration(old.mutable_calibration());
  const auto e = Build(old, "old.natmo");
  ASSERT_TRUE(e);
  EXPECT_FALSE(e->info().calibration.dynamics());
  const ClipScore s = Score(*e, Spliced(80));
  EXPECT_EQ(s.dynamics_z, 0.0);
  EXPECT_EQ(s.dynamics_member, -1);
  EXPECT_EQ(s.score, std::min({s.sequence.score, s.window_z, s.tempo_z, s.coordination_z, s.smoothness_z, s.dip_z,
                               s.splice_z, s.pop_z}));
  EXPECT_NE(s.decided_by, "dynamics");
}

}  // namespace
}  // namespace natmo
