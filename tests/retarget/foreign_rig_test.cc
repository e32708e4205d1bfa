// The same CMU clips on four foreign rigs (core/eval/foreign_rig.h): the writer keeps the
// clip's world joint positions; natmo maps each rig automatically; its canonical features
// equal the original's (merged joints aside) and the default model scores them alike.
// Needs ../shared/data/cmu (skipped with a message otherwise).
#include "core/eval/foreign_rig.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/features.h"
#include "core/features/groups.h"
#include "core/motion/bvh.h"
#include "core/motion/motion_file.h"
#include "core/motion/resample.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

using natmo::testing::SharedData;

// Clips of six CMU subjects: walks, a run, a dance, martial arts, a cartwheel.
const char* const kClips[] = {"cmu/07/07_04-walk.amc", "cmu/09/09_06-run.amc", "cmu/131/131_01.amc",
                              "cmu/135/135_02.amc", "cmu/49/49_08_cartwheel.amc", "cmu/01/01_01.amc"};

std::shared_ptr<const Ensemble> DefaultModel() {
  static auto model = *LoadEnsembleFile(natmo::testing::DefaultModelPath());
  return model;
}

// Max over frames of |a - b| per canonical joint (rotation and velocity columns), and of
// the root's columns; the sequences must have the same pieces.
struct FeatureGap {
  std::array<double, kNumCanonicalJoints> joint{};
  double root = 0;
};
FeatureGap Gap(const FeatureSequence& a, const FeatureSequence& b) {
  FeatureGap g;
  EXPECT_EQ(a.num_frames, b.num_frames);
  EXPECT_EQ(a.splits, b.splits);
  for (size_t p = 0; p < std::min(a.pieces.size(), b.pieces.size()); ++p) {
    const Eigen::MatrixXd d = (a.pieces[p].data - b.pieces[p].data).cwiseAbs();
    for (int c = 0; c < kNumCanonicalJoints; ++c)
      g.joint[c] = std::max({g.joint[c], d.middleCols(kRotationOffset + 4 * c, 4).maxCoeff(),
                             d.middleCols(kVelocityOffset + 4 * c, 4).maxCoeff()});
    g.root = std::max(g.root, d.middleCols(kRootLinearOffset, 7).maxCoeff());
  }
  return g;
}

// Angular error of each canonical joint's rotation between two retargetings of one clip,
// frame by frame (degrees): mean and maximum, and the root's.
struct AngleGap {
  std::array<double, kNumCanonicalJoints> mean{}, max{};
  double root_mean = 0;
};
AngleGap Angles(const Motion& a, const Retargeter& ra, const Motion& b, const Retargeter& rb) {
  AngleGap g;
  const int n = std::min(a.num_frames, b.num_frames);
  for (int f = 0; f < n; ++f) {
    const CanonicalFrame x = ra.Frame(a, f), y = rb.Frame(b, f);
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      const double d = x.local[c].angularDistance(y.local[c]) * kRadToDeg;
      g.mean[c] += d / n;
      g.max[c] = std::max(g.max[c], d);
    }
    g.root_mean += x.root_rotation.angularDistance(y.root_rotation) * kRadToDeg / n;
  }
  return g;
}

TEST(ForeignRigTest, TheSameMotionOnFourRigsGivesTheSameFeaturesAndScores) {
  NATMO_REQUIRE_SHARED_DATA("cmu/07/07_04-walk.amc");
  for (const char* clip : kClips) {
    auto source = LoadMotionFile(SharedData(clip));
    ASSERT_TRUE(source.ok()) << source.status().ToString();
    auto original_rig = Retargeter::Create(source->skeleton, {}, &*source);
    ASSERT_TRUE(original_rig.ok());
    auto original = ExtractFeaturesAtModelRate(*source, *original_rig);
    ASSERT_TRUE(original.ok());
    auto original_score = ScoreMotion(*DefaultModel(), *source);
    ASSERT_TRUE(original_score.ok());
    for (ForeignRig kind : kForeignRigs) {
      SCOPED_TRACE(std::string(clip) + " on " + std::string(ForeignRigName(kind)));
      auto foreign = ReexpressOnRig(*source, kind);
      ASSERT_TRUE(foreign.ok()) << foreign.status().ToString();
      // Through natmo's own reader, as a user's file would come.
      auto read = ParseBvh(WriteBvh(foreign->motion), "rig.bvh");
      ASSERT_TRUE(read.ok()) << read.status().ToString();
      // The writer keeps the clip's world joint positions (1e-4 of the rig's units).
      const double k = source->skeleton.meters_per_unit / foreign->meters_per_unit;
      std::vector<Eigen::Vector3d> p_src, p_rig;
      std::vector<Eigen::Quaterniond> r_src, r_rig;
      double worst_position = 0;
      for (int f = 0; f < read->num_frames; f += 7) {
        ForwardKinematics(*source, f, &p_src, &r_src);
        ForwardKinematics(*read, f, &p_rig, &r_rig);
        for (size_t j = 0; j < foreign->source_joint.size(); ++j) {
          if (foreign->source_joint[j] < 0) continue;
          // By name: the file lists joints depth first.
          const int r = read->skeleton.FindJoint(foreign->motion.skeleton.joints[j].name);
          ASSERT_GE(r, 0);
          worst_position = std::max(worst_position, (p_rig[r] - k * p_src[foreign->source_joint[j]]).norm());
        }
      }
      EXPECT_LT(worst_position, 1e-4);
      // Mapped automatically, every canonical joint found.
      auto rig = Retargeter::Create(read->skeleton, {}, &*read);
      ASSERT_TRUE(rig.ok()) << rig.status().ToString();
      EXPECT_TRUE(rig->all_present());
      EXPECT_NEAR(rig->meters_per_unit(), foreign->meters_per_unit, 1e-12) << rig->units_source();
      auto features = ExtractFeaturesAtModelRate(*read, *rig);
      ASSERT_TRUE(features.ok()) << features.status().ToString();
      const auto merged = MergedCanonicalJoints(kind);
      const auto is_merged = [&](int c) { return std::find(merged.begin(), merged.end(), c) != merged.end(); };
      // Rigs 1-3 give the clip's own features: their rest poses are T- and A-poses whose
      // segments differ from CMU's by rotations about their roll axes. Rig 4's zero pose is
      // no body pose: its bones are its own and the upper arm's and thigh's rolls come from
      // the hinges; the other rolls and the pelvis's pitch are estimated from the clip, each
      // joint measured here in degrees (DESIGN.md, "Canonical body").
      const bool exact = kind != ForeignRig::kUnrealJointOriented;
      EXPECT_EQ(rig->rest_source(), exact ? RestSource::kZeroPose : RestSource::kEstimated) << rig->rest_detail();
      double worst = 0;
      std::string joints;
      if (exact) {
        const FeatureGap gap = Gap(*features, *original);
        for (int c = 0; c < kNumCanonicalJoints; ++c) {
          if (is_merged(c)) continue;
          worst = std::max(worst, gap.joint[c]);
          EXPECT_LT(gap.joint[c], 1e-4) << CanonicalJointName(c);
        }
        EXPECT_LT(gap.root, 1e-4);
      } else {
        const AngleGap gap = Angles(*read, *rig, *source, *original_rig);
        for (int c = 0; c < kNumCanonicalJoints; ++c) {
          worst = std::max(worst, gap.mean[c]);
          joints += fmt::format(" {}={:.1f}", CanonicalJointName(c), gap.mean[c]);
          EXPECT_LT(gap.mean[c], 30.0) << CanonicalJointName(c);
        }
        joints += fmt::format(" root={:.1f}", gap.root_mean);
      }
      // Scores with the default model: the verdict and every member not reading a merged joint.
      auto score = ScoreMotion(*DefaultModel(), *read);
      ASSERT_TRUE(score.ok()) << score.status().ToString();
      double worst_member = 0;
      for (size_t i = 0; i < DefaultModel()->members().size(); ++i) {
        const Member& m = DefaultModel()->members()[i];
        bool reads_merged = false;
        for (int c : FeatureGroups()[m.group_id].joints) reads_merged |= is_merged(c);
        if (reads_merged) continue;
        const double d = std::abs(score->sequence.members[i].normalized - original_score->sequence.members[i].normalized);
        worst_member = std::max(worst_member, d);
        if (exact) {
          EXPECT_LT(d, 0.05) << m.name;
        }
      }
      if (exact && merged.empty()) {
        EXPECT_NEAR(score->score, original_score->score, 0.05);
      }
      std::printf("%-22s %-28s positions %.1e  %s %.2e  members %.3f  verdict %+.3f vs %+.3f %s\n", clip + 4,
                  std::string(ForeignRigName(kind)).c_str(), worst_position, exact ? "features" : "mean deg", worst,
                  worst_member, score->score, original_score->score, joints.c_str());
    }
  }
}

}  // namespace
}  // namespace natmo
