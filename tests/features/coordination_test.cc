// The coordination statistic (core/features/coordination.h): fitted on natural clips, it
// finds a joint pushed away from where the rest of the body puts it, names that joint,
// and leaves unseen natural clips alone.
#include "core/features/coordination.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/motion/resample.h"
#include "core/train/fit.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

FeatureSequence Features(const Motion& m) {
  auto f = ExtractFeaturesAtModelRate(m, *Retargeter::Create(m.skeleton));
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
    std::vector<std::vector<double>> offsets(joints_.size()), energies(joints_.size());
    for (const auto& f : train_) {
      CoordinationAccumulator acc(&model_, &clusters_);
      acc.Add(f);
      const auto w = acc.WorstWindows();
      for (size_t s = 0; s < w.offset.size(); ++s) offsets[s].push_back(w.offset[s]), energies[s].push_back(w.energy[s]);
    }
    const auto spread = [](const std::vector<double>& x, double* mean, double* sd) {
      const Eigen::Map<const Eigen::VectorXd> v(x.data(), static_cast<Eigen::Index>(x.size()));
      *mean = v.mean();
      *sd = std::sqrt((v.array() - v.mean()).square().mean()) + 1e-3;
    };
    for (size_t s = 0; s < offsets.size(); ++s) {
      spread(offsets[s], &model_.joints[s].max_mean, &model_.joints[s].max_stddev);
      spread(energies[s], &model_.joints[s].energy_mean, &model_.joints[s].energy_stddev);
    }
  }
  double Statistic(const Motion& m, int* joint = nullptr, int* frame = nullptr) const {
    CoordinationAccumulator acc(&model_, &clusters_);
    acc.Add(Features(m));
    return acc.Statistic(joint, frame);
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
      int found = -1, frame = -1;
      const double edited = Statistic(Edit(clip, joint, 35, 80, 45), &found, &frame);
      edited_min = std::min(edited_min, edited);
      EXPECT_EQ(found, joint) << "clip " << i;
      // Located in time too: the worst 30-frame window lies inside the 45-frame edit.
      EXPECT_GE(frame, 80) << "clip " << i;
      EXPECT_LE(frame + 30, 80 + 45) << "clip " << i;
    }
  }
  std::printf("coordination statistic: unseen natural clips <= %.2f, edited copies >= %.2f\n", natural_max,
              edited_min);
  EXPECT_GT(edited_min, 10 * natural_max);
}

// Slow drift of every joint: a sinusoid of `degrees` amplitude, a few seconds long, its
// phase and axis different for each joint (soft tissue and marker drift).
Motion Drift(Motion m, double degrees) {
  std::mt19937_64 g(17);
  std::uniform_real_distribution<double> u(-1, 1);
  for (size_t j = 1; j < m.skeleton.joints.size(); ++j) {
    const Eigen::Vector3d axis = Eigen::Vector3d(u(g), u(g), u(g)).normalized();
    const double phase = 3.14 * u(g), period = 90 + 30 * u(g);
    for (int f = 0; f < m.num_frames; ++f) {
      const double a = degrees * M_PI / 180 * std::sin(2 * M_PI * f / period + phase);
      m.rotation(f, static_cast<int>(j)) = (m.rotation(f, static_cast<int>(j)) * Eigen::Quaterniond(Eigen::AngleAxisd(a, axis))).normalized();
    }
  }
  return m;
}

// The worst windows read back in degrees; with the perceptual floor, a drift of a degree
// over the whole body is no worse than usual, and an edit is found as before.
TEST_F(CoordinationTest, WindowsAreMeasuredInDegreesAndDriftNoOneSeesIsNotAnEdit) {
  const int lhumerus = 6;
  const Motion clip = Clip(Performer(), 13);
  CoordinationAccumulator edited_acc(&model_, &clusters_), drift_acc(&model_, &clusters_);
  edited_acc.Add(Features(Edit(clip, lhumerus, 35, 80, 45)));
  const Motion drifted = Drift(clip, 1.0);
  drift_acc.Add(Features(drifted));
  const auto edited = edited_acc.WorstWindows(), drift = drift_acc.WorstWindows();
  ASSERT_EQ(edited.offset_deg.size(), model_.joints.size());
  const double drift_worst = *std::max_element(drift.offset_deg.begin(), drift.offset_deg.end());
  const double drift_energy = *std::max_element(drift.energy_deg.begin(), drift.energy_deg.end());
  std::printf("worst window: edit (35 deg on lhumerus) %.1f deg there; 1 deg drift at most %.2f deg (offset), %.2f deg (RMS)\n",
              edited.offset_deg[lhumerus], drift_worst, drift_energy);
  EXPECT_GT(edited.offset_deg[lhumerus], 10.0);
  EXPECT_LT(drift_worst, CoordinationModel::kVisibleResidualDeg);
  EXPECT_LT(drift_energy, CoordinationModel::kVisibleResidualDeg);

  CoordinationModel floored = model_;
  floored.visible_residual_deg = CoordinationModel::kVisibleResidualDeg;
  ASSERT_TRUE(floored.Validate(4).ok());
  int slot = -1, start = -1;
  const double without = model_.ClipStatistic(drift, &slot, &start), with = floored.ClipStatistic(drift, &slot, &start);
  const double edit_without = model_.ClipStatistic(edited, &slot, &start);
  const double edit_with = floored.ClipStatistic(edited, &slot, &start);
  std::printf("drift: statistic %.2f without the floor, %.2f with it; edit %.2f and %.2f\n", without, with, edit_without,
              edit_with);
  EXPECT_GT(without, 0.0);  // worse than the training clips' usual worst: it would count
  EXPECT_LE(with, 0.0);
  EXPECT_EQ(edit_with, edit_without);
  EXPECT_EQ(model_.joints[slot].canonical, lhumerus);
  floored.visible_residual_deg = std::nan("");
  EXPECT_EQ(floored.Validate(4).code(), StatusCode::kDataLoss);
}

// Another performer's marker placement turns a joint by a constant over the whole clip:
// the clip's median removes it, so it is not mistaken for an edit of the same size.
// Another performer's marker placement shifts a joint's residual by a constant over the
// whole clip; an edit shifts it over a window. The clip's median takes the first away.
TEST(CoordinationWindowsTest, AConstantShiftIsRemovedAndAWindowedOneIsFoundWhereItIs) {
  const int frames = 200, slots = 2, window = 30;
  std::vector<float> noise(static_cast<size_t>(frames) * 4 * slots);
  std::mt19937_64 g(12345);  // small deterministic noise in [-0.5, 0.5), as the fixtures draw theirs
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (float& x : noise) x = static_cast<float>(u(g));
  const WorstWindows natural = CoordinationWindows(noise, slots, window);
  std::vector<float> shifted = noise, edited = noise;
  for (int t = 0; t < frames; ++t) shifted[static_cast<size_t>(t) * 8 + 1] += 3.0f;  // slot 0, dim 1, every frame
  for (int t = 120; t < 160; ++t) edited[static_cast<size_t>(t) * 8 + 4 + 2] += 3.0f;  // slot 1, dim 2, 40 frames
  const WorstWindows s = CoordinationWindows(shifted, slots, window), e = CoordinationWindows(edited, slots, window);
  EXPECT_NEAR(s.offset[0], natural.offset[0], 0.05 * natural.offset[0]);
  EXPECT_NEAR(s.energy[0], natural.energy[0], 0.05 * natural.energy[0]);
  EXPECT_EQ(s.offset[1], natural.offset[1]);
  EXPECT_GT(e.offset[1], std::log1p(window * 2.0 * 2.0));  // window mean >= 2 of the 3 after the median
  EXPECT_GT(e.offset[1], 3 * natural.offset[1]);
  EXPECT_GE(e.offset_start[1], 120);
  EXPECT_LE(e.offset_start[1] + window, 160);
  EXPECT_EQ(e.offset[0], natural.offset[0]);
  // Jitter: a mean cancels it, the energy does not.
  std::vector<float> jitter = noise;
  for (int t = 40; t < 70; ++t) jitter[static_cast<size_t>(t) * 8 + 3] += (t % 2 ? 3.0f : -3.0f);  // slot 0, dim 3
  const WorstWindows j = CoordinationWindows(jitter, slots, window);
  EXPECT_LT(j.offset[0], 1.5 * natural.offset[0]);
  EXPECT_GT(j.energy[0], std::log1p(2.5 * 2.5));
  EXPECT_EQ(j.energy_start[0], 40);
  // Degenerate inputs give empty answers, not reads past the end.
  EXPECT_TRUE(CoordinationWindows({}, slots, window).offset.empty());
  EXPECT_TRUE(CoordinationWindows(noise, 0, window).energy.empty());
}

TEST_F(CoordinationTest, ShortClipsUseTheirMeanAndMissingModelsAreOff) {
  CoordinationAccumulator acc(&model_, &clusters_);
  const FeatureSequence f = Features(natmo::testing::SyntheticWalk(77, 10));
  acc.Add(f);
  // By hand for joint slot 0: whitened residuals, minus each dimension's median, summed
  // over the one window the 10-frame clip has; log(1 + |sum|^2 / T).
  const Eigen::Index t_len = f.pieces[0].data.rows();
  std::vector<std::vector<float>> dims(4);
  std::vector<float> residuals(4 * model_.joints.size());
  for (Eigen::Index t = 0; t < t_len; ++t) {
    const FeatureRow row = f.pieces[0].data.row(t);
    model_.FrameResiduals(clusters_.Nearest(row), row, residuals.data());
    for (int d = 0; d < 4; ++d) dims[d].push_back(residuals[d]);
  }
  double squared = 0, energy = 0;
  std::vector<double> frame_squared(static_cast<size_t>(t_len));
  for (auto& v : dims) {
    std::vector<float> sorted = v;
    std::sort(sorted.begin(), sorted.end());
    double sum = 0;
    for (size_t t = 0; t < v.size(); ++t) {
      const double c = v[t] - sorted[sorted.size() / 2];
      sum += c;
      frame_squared[t] += c * c;
    }
    squared += sum * sum;
  }
  for (double f2 : frame_squared) energy += std::log1p(f2) / static_cast<double>(t_len);
  const auto worst = acc.WorstWindows();
  EXPECT_NEAR(worst.offset[0], std::log1p(squared / static_cast<double>(t_len)), 1e-6);  // float residuals
  EXPECT_NEAR(worst.energy[0], energy, 1e-6);
  EXPECT_EQ(worst.offset_start[0], 0);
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
  bad.joints[2].energy_stddev = -1;
  EXPECT_EQ(bad.Validate(4).code(), StatusCode::kDataLoss);
  bad = model_;
  bad.joints[1].inverse_covariance(0, 0) = std::nan("");
  EXPECT_EQ(bad.Validate(4).code(), StatusCode::kDataLoss);
  bad = model_;
  bad.joints[1].inverse_covariance.middleRows<4>(4).setIdentity();
  bad.joints[1].inverse_covariance(4, 0) = -1;  // not positive definite: no whitening
  EXPECT_NE(bad.Validate(4).message().find("not positive definite"), std::string::npos);
  EXPECT_EQ(FitCoordinationModel(ptrs_, TempoModel{}, joints_, 30).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace natmo
