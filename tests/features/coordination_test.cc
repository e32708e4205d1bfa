// The coordination statistic (core/features/coordination.h): fitted on natural clips, it
// finds a joint pushed away from where the rest of the body puts it, names that joint,
// and leaves unseen natural clips alone.
#include "core/features/coordination.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/motion/resample.h"
#include "core/train/fit.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

FeatureSequence Features(const Motion& m) {
  auto f = ExtractFeaturesAtModelRate(m, *MatchAnyProfile(m.skeleton));
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return std::move(f).value();
}

// A careless edit: `joint` (canonical) turned up to `degrees` about a fixed axis over
// frames [start, start + len), raised-cosine envelope.
Motion Edit(Motion m, int joint, double degrees, int start, int len) {
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, 1.0, -0.4).normalized();
  for (int f = start; f < start + len; ++f) {
    const double env = 0.5 - 0.5 * std::cos(2 * M_PI * (f - start) / (len - 1));
    const int j = joint + 1;  // the fixture's joint 0 is the root
    m.rotation(f, j) = (m.rotation(f, j) * Eigen::Quaterniond(Eigen::AngleAxisd(degrees * M_PI / 180 * env, axis)))
                           .normalized();
  }
  return m;
}

// Frames [start, start + n) of `m`.
Motion Slice(const Motion& m, int start, int n) {
  Motion out = m;
  const size_t nj = m.skeleton.joints.size();
  out.num_frames = n;
  out.rotations.assign(m.rotations.begin() + start * nj, m.rotations.begin() + (start + n) * nj);
  out.translations.assign(m.translations.begin() + start * nj, m.translations.begin() + (start + n) * nj);
  out.frame_lines.clear();
  return out;
}

// One performer: every clip is a stretch of the same synthetic walk (the fixture draws a
// new body, with new phase relations between joints, for every seed), some replayed a
// little faster or slower, so the joints keep one coordination across clips.
Motion Performer() { return natmo::testing::SyntheticWalk(300, 4000); }
Motion Clip(const Motion& performer, int i) {
  Motion m = Slice(performer, 150 * i, 260);
  auto scaled = TimeScale(m, 0.9 + 0.02 * (i % 10));
  EXPECT_TRUE(scaled.ok());
  return Slice(*scaled, 0, 240);
}

class CoordinationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Motion performer = Performer();
    for (int i = 0; i < 12; ++i) train_.push_back(Features(Clip(performer, i)));
    for (const auto& f : train_) ptrs_.push_back(&f);
    auto clusters = FitTempoModel(ptrs_, 4, 1);
    ASSERT_TRUE(clusters.ok()) << clusters.status().ToString();
    clusters_ = std::move(clusters).value();
    for (int c = 0; c < kNumCanonicalJoints; ++c) joints_.push_back(c);
    auto model = FitCoordinationModel(ptrs_, clusters_, joints_, 30);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    model_ = std::move(model).value();
    // Calibrate each joint's worst window on the training clips, as the trainer does on
    // its calibration clips.
    std::vector<std::vector<double>> worst(joints_.size());
    for (const auto& f : train_) {
      CoordinationAccumulator acc(&model_, &clusters_);
      acc.Add(f);
      const auto w = acc.WorstWindows();
      for (size_t s = 0; s < w.size(); ++s) worst[s].push_back(w[s]);
    }
    for (size_t s = 0; s < worst.size(); ++s) {
      const Eigen::Map<const Eigen::VectorXd> v(worst[s].data(), static_cast<Eigen::Index>(worst[s].size()));
      model_.joints[s].max_mean = v.mean();
      model_.joints[s].max_stddev = std::sqrt((v.array() - v.mean()).square().mean()) + 1e-3;
    }
  }
  double Statistic(const Motion& m, int* joint = nullptr) const {
    CoordinationAccumulator acc(&model_, &clusters_);
    acc.Add(Features(m));
    return acc.Statistic(joint);
  }
  std::vector<FeatureSequence> train_;
  std::vector<const FeatureSequence*> ptrs_;
  std::vector<int> joints_;
  TempoModel clusters_;
  CoordinationModel model_;
};

TEST_F(CoordinationTest, FindsAndNamesAJointPushedOffItsCapture) {
  ASSERT_TRUE(model_.Validate(4).ok());
  const int lhumerus = 6, rfemur = 15;
  ASSERT_EQ(CanonicalJointName(lhumerus), "lhumerus");
  ASSERT_EQ(CanonicalJointName(rfemur), "rfemur");
  double natural_max = -1e9, edited_min = 1e9;
  const Motion performer = Performer();
  for (int i = 12; i < 17; ++i) {  // stretches the model has not seen
    const Motion clip = Clip(performer, i);
    natural_max = std::max(natural_max, Statistic(clip));
    for (int joint : {lhumerus, rfemur}) {
      int found = -1;
      const double edited = Statistic(Edit(clip, joint, 35, 80, 45), &found);
      edited_min = std::min(edited_min, edited);
      EXPECT_EQ(found, joint) << "clip " << i;
    }
  }
  std::printf("coordination statistic: unseen natural clips <= %.2f, edited copies >= %.2f\n", natural_max,
              edited_min);
  EXPECT_GT(edited_min, 10 * natural_max);
}

TEST_F(CoordinationTest, ShortClipsUseTheirMeanAndMissingModelsAreOff) {
  CoordinationAccumulator acc(&model_, &clusters_);
  const FeatureSequence f = Features(natmo::testing::SyntheticWalk(77, 10));
  acc.Add(f);
  double mean = 0;
  std::vector<double> residuals(model_.joints.size());
  for (Eigen::Index t = 0; t < f.pieces[0].data.rows(); ++t) {
    const FeatureRow row = f.pieces[0].data.row(t);
    model_.FrameResiduals(clusters_.Nearest(row), row, residuals.data());
    mean += residuals[0];
  }
  EXPECT_NEAR(acc.WorstWindows()[0], mean / f.pieces[0].data.rows(), 1e-12);
  CoordinationAccumulator off(nullptr, &clusters_);
  off.Add(f);
  int joint = 5;
  EXPECT_EQ(off.Statistic(&joint), 0.0);
  EXPECT_EQ(joint, -1);
}

TEST_F(CoordinationTest, InconsistentModelsAreDataLoss) {
  CoordinationModel bad = model_;
  bad.joints[0].weights.conservativeResize(bad.joints[0].weights.rows() - 4, Eigen::NoChange);
  EXPECT_EQ(bad.Validate(4).code(), StatusCode::kDataLoss);
  EXPECT_NE(bad.Validate(4).message().find("pose clusters"), std::string::npos);
  bad = model_;
  bad.joints[2].max_stddev = 0;
  EXPECT_EQ(bad.Validate(4).code(), StatusCode::kDataLoss);
  bad = model_;
  bad.joints[1].inverse_covariance(0, 0) = std::nan("");
  EXPECT_EQ(bad.Validate(4).code(), StatusCode::kDataLoss);
  EXPECT_EQ(FitCoordinationModel(ptrs_, TempoModel{}, joints_, 30).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace natmo
