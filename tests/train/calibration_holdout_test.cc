// The calibration hold-out and --refit-on-all on 100 synthetic clips (the hold-out starts
// at kMinClipsToHoldOut). Labelled slow: 4 s here, 90 s under ASan (the tempo and
// coordination calibration over 100 clips), so the sanitizer stage leaves it to Release.
#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace natmo

namespace natmo {
namespace {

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
