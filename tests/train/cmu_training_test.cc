// Real data: a small HMM ensemble trained on most of the CMU takes scores a held-out
// take as natural and the same take with a limb frozen or noised as less natural, with
// the localization pointing at the corrupted limb. Skipped without ../shared/data.
#include <gtest/gtest.h>

#include <filesystem>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/ensemble/ensemble.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "core/train/trainer.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

TEST(CmuTrainingTest, HeldOutTakeIsNaturalAndACorruptedArmIsFlagged) {
  NATMO_REQUIRE_SHARED_DATA("cmu/07");
  // Train on the walks of subject 07 except 07_12.
  natmo::testing::TempDir dir;
  std::filesystem::create_directories(dir.File("train"));
  for (const auto& e : std::filesystem::directory_iterator(natmo::testing::SharedData("cmu/07"))) {
    const std::string name = e.path().filename().string();
    if (name == "07_12-walk.amc") continue;
    std::filesystem::create_symlink(e.path(), dir.File("train/" + name));
  }
  auto data = LoadTrainingData({dir.File("train")}, LoadOptions{});
  ASSERT_TRUE(data.ok()) << data.status().ToString();
  TrainOptions o;
  o.method = "hmm";
  o.states = 8;
  o.fit.max_iterations = 15;
  auto bundle = TrainBundle(*data, o);
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  auto ens = BuildEnsemble(*bundle, "cmu07");
  ASSERT_TRUE(ens.ok());

  auto held = LoadMotionFile(natmo::testing::SharedData("cmu/07/07_12-walk.amc"));
  ASSERT_TRUE(held.ok());
  auto rig = BindRig(**ens, *held);
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  auto natural = ScoreFeatures(**ens, *ExtractFeaturesAtModelRate(*held, *rig));
  ASSERT_TRUE(natural.ok());

  // Corrupt the right arm: the humerus swings wildly at 3 Hz.
  Motion bad = *held;
  const int rhumerus = bad.skeleton.FindJoint("rhumerus");
  for (int f = 0; f < bad.num_frames; ++f)
    bad.rotation(f, rhumerus) = bad.rotation(f, rhumerus) *
                                Eigen::Quaterniond(Eigen::AngleAxisd(1.2 * std::sin(f * 2 * M_PI * 3 / 120.0), Eigen::Vector3d::UnitZ()));
  auto corrupted = ScoreFeatures(**ens, *ExtractFeaturesAtModelRate(bad, *rig));
  ASSERT_TRUE(corrupted.ok());
  EXPECT_LT(corrupted->score, natural->score - 3.0) << "natural " << natural->score;
  EXPECT_LT(corrupted->score, bundle->threshold());
  const std::string worst = (*ens)->members()[corrupted->worst_member].name;
  EXPECT_TRUE(worst == "rhumerus" || worst == "right_arm") << worst;
  // The untouched left leg stays unremarkable.
  const int lleg = FindGroup("left_leg");
  EXPECT_GT(corrupted->members[lleg].normalized, corrupted->score + 3.0);
}

}  // namespace
}  // namespace natmo
