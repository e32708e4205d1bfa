// The calibration hold-out and --refit-on-all on 100 synthetic clips (the hold-out starts
// at kMinClipsToHoldOut). Labelled slow: 4 s here, 90 s under ASan (the tempo and
// coordination calibration over 100 clips), so the sanitizer stage leaves it to Release.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "core/bundle/bundle_io.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::TempDir;
using natmo::testing::WriteSyntheticClips;

TrainOptions Tiny() {
  TrainOptions o;
  o.method = "hmm";
  o.ensemble = false;  // one member: the hold-out is the point
  o.states = 2;
  o.fit.max_iterations = 2;
  o.fit.kmeans_iterations = 3;
  o.threads = 2;
  o.seed = 42;
  o.version = 7;
  o.normalize_members_on_training = true;
  return o;
}

// Synthetic walks on the test rig with its joints renamed as an Unreal mannequin's (a
// second database to the trainer) and its bones scaled by `scale` (another performer).
std::string WriteUnrealClips(const natmo::testing::TempDir& dir, const std::string& sub, int clips, int frames,
                             double scale, uint64_t seed) {
  static const std::map<std::string, std::string> kUnreal = {
      {"hip", "pelvis"},          {"lowerback", "spine_01"}, {"upperback", "spine_02"}, {"thorax", "spine_03"},
      {"lowerneck", "neck_01"},   {"upperneck", "neck_02"},  {"head", "head"},          {"lhumerus", "upperarm_l"},
      {"lradius", "lowerarm_l"},  {"lwrist", "hand_l"},      {"rhumerus", "upperarm_r"}, {"rradius", "lowerarm_r"},
      {"rwrist", "hand_r"},       {"lfemur", "thigh_l"},     {"ltibia", "calf_l"},      {"lfoot", "foot_l"},
      {"rfemur", "thigh_r"},      {"rtibia", "calf_r"},      {"rfoot", "foot_r"}};
  for (int i = 0; i < clips; ++i) {
    Motion m = natmo::testing::SyntheticWalk(seed + i, frames);
    for (Joint& j : m.skeleton.joints) {
      j.name = kUnreal.at(j.name);
      j.offset *= scale;
      if (j.end_offset) *j.end_offset *= scale;
    }
    for (auto& t : m.translations) t *= scale;
    dir.Write(sub + "/walk_" + std::to_string(i) + ".bvh", WriteBvh(m));
  }
  return dir.File(sub);
}

}  // namespace
}  // namespace natmo

namespace natmo {
namespace {

// Two databases: the calibration share is taken within each, so each is both fitted and
// calibrated on. Chosen across both, a database of many small performers (CMU's subjects
// beside Bandai-Namco's few large ones) went into calibration whole and was never fitted.
TEST(CalibrationHoldOutTest, EachDatabaseIsFittedAndCalibratedOn) {
  TempDir dir;
  std::vector<std::string> roots = {WriteSyntheticClips(dir, "big", kMinClipsToHoldOut, 60, 5)};
  // 6 small performers, 18% of the frames: chosen across databases, all six fitted the
  // calibration share and the big database's one performer (too big to hold out) was the
  // only one fitted.
  for (int p = 0; p < 6; ++p)
    roots.push_back(WriteUnrealClips(dir, "small" + std::to_string(p), 10, 150, 1.0 + 0.05 * p, 1000 + 10 * p));
  auto data = LoadTrainingData(roots, LoadOptions{});
  ASSERT_TRUE(data.ok()) << data.status().ToString();
  const auto count = [](const std::vector<TrainingClip>& clips) {
    std::map<std::string, std::pair<int, int64_t>> by_database;  // clips, frames
    for (const auto& c : clips) {
      by_database[c.database].first += 1;
      by_database[c.database].second += c.features.num_frames;
    }
    return by_database;
  };
  const auto fitted = count(data->clips), held = count(data->calibration);
  ASSERT_EQ(fitted.size(), 2u) << "one database was never fitted";
  ASSERT_EQ(held.size(), 2u) << "one database was never calibrated on";
  for (const auto& [database, n] : fitted) {
    const double share = static_cast<double>(held.at(database).second) / (held.at(database).second + n.second);
    EXPECT_GT(share, 0.1) << database;
    EXPECT_LT(share, 0.35) << database;
  }
  // The big database's one performer is held out by file: kMinClipsToHoldOut / 5 of them.
  int files_of_big = 0;
  for (const auto& c : data->calibration) files_of_big += c.path.find("/big/") != std::string::npos;
  EXPECT_EQ(files_of_big, kMinClipsToHoldOut / 5);
}

// From kMinClipsToHoldOut clips on, 20% are held out of fitting (one performer here: by
// file); --refit-on-all then fits every clip and keeps the held-out threshold.
TEST(CalibrationHoldOutTest, HeldOutClipsSetTheThresholdAndRefitKeepsIt) {
  TempDir dir;
  const std::string root = WriteSyntheticClips(dir, "many", kMinClipsToHoldOut, 30, 5);
  auto data = LoadTrainingData({root}, LoadOptions{});
  ASSERT_TRUE(data.ok()) << data.status().ToString();
  EXPECT_EQ(data->calibration.size(), static_cast<size_t>(kMinClipsToHoldOut / 5));
  EXPECT_EQ(data->clips.size() + data->calibration.size(), static_cast<size_t>(kMinClipsToHoldOut));
  EXPECT_FALSE(data->calibration_by_performer);  // one skeleton: single files
  const TrainOptions o = Tiny();
  auto first = TrainBundle(*data, o);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->provenance().calibration_files(), kMinClipsToHoldOut / 5);
  EXPECT_TRUE(std::isfinite(first->threshold()));
  auto refit = RefitOnAllClips(*data, o, *first);
  ASSERT_TRUE(refit.ok()) << refit.status().ToString();
  EXPECT_EQ(refit->threshold(), first->threshold());
  EXPECT_EQ(refit->provenance().files(), kMinClipsToHoldOut);
  EXPECT_EQ(refit->provenance().calibration_files(), kMinClipsToHoldOut / 5);
  EXPECT_EQ(refit->calibration().SerializeAsString(), first->calibration().SerializeAsString());
  EXPECT_NE(refit->members(0).SerializeAsString(), first->members(0).SerializeAsString());  // refit on more clips
  EXPECT_NE(refit->threshold_source().find("refit:100"), std::string::npos) << refit->threshold_source();
  ASSERT_TRUE(BuildEnsemble(*refit, "refit").ok());
  // Nothing held out: nothing to refit from.
  TrainingData none = *data;
  none.calibration.clear();
  EXPECT_EQ(RefitOnAllClips(none, o, *first).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace natmo
