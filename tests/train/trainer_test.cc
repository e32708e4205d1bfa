// The whole offline trainer on synthetic clips written to disk: every family as an
// ensemble and as a single model, determinism for a seed, member-by-member training plus
// merge equal to one process, checkpoints resumed.
#include "core/train/trainer.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/bundle/bundle_io.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::TempDir;
using natmo::testing::WriteSyntheticClips;

TrainOptions Small(const std::string& method, bool ensemble) {
  TrainOptions o;
  o.method = method;
  o.ensemble = ensemble;
  o.states = method == "slds" ? 2 : 4;
  o.components = 6;
  o.buckets = 20;
  o.fit.max_iterations = 4;
  o.fit.kmeans_iterations = 3;
  o.threads = 2;
  o.seed = 42;
  o.version = 7;
  return o;
}

class TrainerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = WriteSyntheticClips(dir_, "natural", 6, 90, 100);
    auto d = LoadTrainingData({root_}, LoadOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    data_ = std::move(d).value();
  }
  TempDir dir_;
  std::string root_;
  TrainingData data_;
};

TEST_F(TrainerTest, LoadsClipsWithTheirProfileAndDigest) {
  EXPECT_EQ(data_.clips.size(), 6u);
  EXPECT_EQ(data_.profile.name, "cmu-asf");  // the names' convention, a record only
  for (bool p : data_.present) EXPECT_TRUE(p);
  EXPECT_EQ(data_.frames, 6 * 90 + 7 * (0 + 1 + 2 + 3 + 4 + 5));
  EXPECT_EQ(data_.digest.size(), 64u);
  // Same files, same digest; a changed file, a different one.
  auto again = LoadTrainingData({root_}, LoadOptions{});
  EXPECT_EQ(again->digest, data_.digest);
  dir_.Write("natural/walk_0.bvh", WriteBvh(natmo::testing::SyntheticWalk(999, 90)));
  auto changed = LoadTrainingData({root_}, LoadOptions{});
  EXPECT_NE(changed->digest, data_.digest);
}

// Roots keep the order given, each sorted within: the same data under other paths is read in
// the same order (and so trains the same model), and a file reached twice is read once.
TEST_F(TrainerTest, RootsAreReadInTheOrderGivenWhereverTheyLie) {
  const std::string z = WriteSyntheticClips(dir_, "z_first", 2, 30, 50);
  const std::string a = WriteSyntheticClips(dir_, "a_second", 2, 30, 60);
  auto files = FindMotionFiles({z, a, a + "/walk_0.bvh"});
  ASSERT_TRUE(files.ok()) << files.status().ToString();
  ASSERT_EQ(files->size(), 4u);
  EXPECT_NE((*files)[0].find("z_first/walk_0"), std::string::npos) << (*files)[0];
  EXPECT_NE((*files)[1].find("z_first/walk_1"), std::string::npos) << (*files)[1];
  EXPECT_NE((*files)[2].find("a_second/walk_0"), std::string::npos) << (*files)[2];
  const std::string z2 = WriteSyntheticClips(dir_, "moved/b", 2, 30, 50);
  const std::string a2 = WriteSyntheticClips(dir_, "moved/y", 2, 30, 60);
  auto here = LoadTrainingData({z, a}, LoadOptions{});
  auto there = LoadTrainingData({z2, a2}, LoadOptions{});
  ASSERT_TRUE(here.ok() && there.ok());
  EXPECT_EQ(here->digest, there->digest);
}

TEST_F(TrainerTest, EveryFamilyTrainsLoadsAndScoresTheTrainingClipsNearZero) {
  for (const std::string method : {"nb", "mog", "hmm", "slds"}) {
    for (bool ensemble : {true, false}) {
      SCOPED_TRACE(method + (ensemble ? " ensemble" : " single"));
      auto b = TrainBundle(data_, Small(method, ensemble));
      ASSERT_TRUE(b.ok()) << b.status().ToString();
      EXPECT_EQ(b->members_size(), ensemble ? 26 : 1);
      const std::string path = dir_.File(method + (ensemble ? "-e" : "-s") + ".natmo");
      ASSERT_TRUE(WriteBundleFile(*b, path).ok());
      auto e = LoadEnsembleFile(path);
      ASSERT_TRUE(e.ok()) << e.status().ToString();
      EXPECT_EQ((*e)->info().method, method);
      EXPECT_GT((*e)->num_parameters(), 0);
      // Training clips score around the training distribution: normalized member scores are small.
      for (const auto& clip : data_.clips) {
        auto s = ScoreFeatures(**e, clip.features);
        ASSERT_TRUE(s.ok());
        for (size_t i = 0; i < s->members.size(); ++i) {
          EXPECT_TRUE(std::isfinite(s->members[i].normalized));
          EXPECT_LT(std::abs(s->members[i].normalized), 8.0) << (*e)->members()[i].name;
        }
        EXPECT_TRUE(s->frame_log_likelihood.allFinite());
      }
      // The paper's PCA for HMM and SLDS only.
      const auto& m0 = b->members(ensemble ? FindGroup("full_body") : 0);
      EXPECT_EQ(m0.pca().components().rows() > 0, method == "hmm" || method == "slds");
    }
  }
}

TEST_F(TrainerTest, SameSeedGivesTheSameModel) {
  auto a = TrainBundle(data_, Small("hmm", true));
  auto b = TrainBundle(data_, Small("hmm", true));
  ASSERT_TRUE(a.ok() && b.ok());
  for (int i = 0; i < a->members_size(); ++i) {
    v1::Member ma = a->members(i), mb = b->members(i);
    ma.clear_training();
    mb.clear_training();
    EXPECT_EQ(ma.SerializeAsString(), mb.SerializeAsString()) << ma.group_name();
  }
  EXPECT_EQ(a->threshold(), b->threshold());
  TrainOptions other = Small("hmm", true);
  other.seed = 43;
  auto c = TrainBundle(data_, other);
  EXPECT_NE(a->members(25).hmm().means().SerializeAsString(), c->members(25).hmm().means().SerializeAsString());
}

TEST_F(TrainerTest, MembersTrainedSeparatelyMergeToTheSameScores) {
  const TrainOptions o = Small("hmm", true);
  auto whole = TrainBundle(data_, o);
  ASSERT_TRUE(whole.ok());
  std::vector<v1::ModelBundle> parts;
  for (int id : MemberIds(o)) {
    auto m = TrainMember(data_, id, o);
    ASSERT_TRUE(m.ok());
    v1::ModelBundle part = BundleSkeleton(data_, o);
    *part.add_members() = *m;
    parts.push_back(part);
  }
  std::reverse(parts.begin(), parts.end());  // order must not matter
  auto merged = MergeMemberBundles(parts, data_);
  ASSERT_TRUE(merged.ok()) << merged.status().ToString();
  ASSERT_TRUE(SetTrainingThreshold(data_, 0.05, &*merged).ok());
  auto e1 = BuildEnsemble(*whole, "whole"), e2 = BuildEnsemble(*merged, "merged");
  ASSERT_TRUE(e1.ok() && e2.ok());
  EXPECT_EQ(whole->threshold(), merged->threshold());
  for (const auto& clip : data_.clips) {
    auto s1 = ScoreFeatures(**e1, clip.features), s2 = ScoreFeatures(**e2, clip.features);
    EXPECT_EQ(s1->score, s2->score);
    for (size_t i = 0; i < s1->members.size(); ++i) EXPECT_EQ(s1->members[i].normalized, s2->members[i].normalized);
  }
  // A missing or duplicated member is refused.
  parts.pop_back();
  EXPECT_EQ(MergeMemberBundles(parts, data_).status().code(), StatusCode::kNotFound);
  parts.push_back(parts.front());
  EXPECT_EQ(MergeMemberBundles(parts, data_).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(TrainerTest, CheckpointsAreWrittenAndReused) {
  TrainOptions o = Small("mog", true);
  o.checkpoint_dir = dir_.File("ckpt");
  auto first = TrainBundle(data_, o);
  ASSERT_TRUE(first.ok());
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(o.checkpoint_dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 26);
  // Replace one checkpoint with a marker value: a resumed run must take it as is.
  const std::string cp = o.checkpoint_dir + "/member-mog-3.natmo";
  auto b = ReadBundleFile(cp);
  ASSERT_TRUE(b.ok());
  b->mutable_members(0)->mutable_normalization()->set_mean(123.5);
  ASSERT_TRUE(WriteBundleFile(*b, cp).ok());
  auto second = TrainBundle(data_, o);
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->members(3).normalization().mean(), 123.5);
  // A checkpoint from another seed is not reused.
  o.seed = 5;
  auto third = TrainBundle(data_, o);
  EXPECT_NE(third->members(3).normalization().mean(), 123.5);
}

TEST(TrainerErrorsTest, BadDataIsAClearError) {
  TempDir dir;
  dir.Write("a/bad.bvh", "HIERARCHY\nROOT x\n{\n");
  auto d = LoadTrainingData({dir.File("a")}, LoadOptions{});
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("bad.bvh:"), std::string::npos) << d.status().message();
  EXPECT_EQ(LoadTrainingData({dir.File("none")}, LoadOptions{}).status().code(), StatusCode::kNotFound);
  LoadOptions skip;
  skip.skip_bad_files = true;
  auto empty = LoadTrainingData({dir.File("a")}, skip);
  EXPECT_EQ(empty.status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace natmo
