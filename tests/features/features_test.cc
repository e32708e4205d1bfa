#include "core/features/features.h"

#include <gtest/gtest.h>

#include "core/features/groups.h"
#include "core/motion/bvh.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

// CMU's names under a "root" so the cmu-asf profile binds it; lengths in meters (CMU's
// BVH lengths, ~15 units a leg, scaled by CMU's 0.0564 m a unit: stated units that made
// 15 m legs would be overruled as a confused unit).
Skeleton CmuNamedSkeleton() {
  Skeleton sk = natmo::testing::CmuBvhSkeleton("root");
  for (auto& j : sk.joints) {
    j.offset *= 0.0564;
    if (j.end_offset) *j.end_offset *= 0.0564;
  }
  sk.meters_per_unit = 1.0;
  return sk;
}

Retargeter Bind(const Skeleton& sk) {
  auto rig = Retargeter::Create(sk);
  EXPECT_TRUE(rig.ok()) << rig.status().ToString();
  return *rig;
}

Eigen::Quaterniond RowQuat(const Eigen::MatrixXd& d, int row, int col) {
  return Eigen::Quaterniond(d(row, col), d(row, col + 1), d(row, col + 2), d(row, col + 3));
}

TEST(FeaturesTest, GroupDimensionsAreThePapers) {
  const auto& g = FeatureGroups();
  ASSERT_EQ(g.size(), 26u);
  for (int i = 0; i < 18; ++i) EXPECT_EQ(g[i].columns.size(), 8u) << g[i].name;
  EXPECT_EQ(g[18].name, "root");
  EXPECT_EQ(g[18].columns.size(), 7u);
  EXPECT_EQ(g[FindGroup("left_arm")].columns.size(), 24u);
  EXPECT_EQ(g[FindGroup("right_arm")].columns.size(), 24u);
  EXPECT_EQ(g[FindGroup("left_leg")].columns.size(), 24u);
  EXPECT_EQ(g[FindGroup("right_leg")].columns.size(), 24u);
  EXPECT_EQ(g[FindGroup("head_neck")].columns.size(), 24u);
  EXPECT_EQ(g[FindGroup("torso_root")].columns.size(), 31u);
  EXPECT_EQ(g[FindGroup("full_body")].columns.size(), 72u);
  // Every column is in range and the full body takes rotations only.
  for (const auto& grp : g)
    for (int c : grp.columns) {
      EXPECT_GE(c, 0);
      EXPECT_LT(c, kFeatureDims);
    }
  for (int c : g[FindGroup("full_body")].columns) EXPECT_LT(c, kVelocityOffset);
}

TEST(FeaturesTest, KnownPoseGivesKnownQuaternions) {
  const Skeleton sk = CmuNamedSkeleton();
  Motion m = MakeRestMotion(sk, 30.0, 3);
  const int lhumerus = sk.FindJoint("lhumerus");
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 2, 3).normalized()));
  for (int f = 0; f < 3; ++f) m.rotation(f, lhumerus) = Eigen::Quaterniond(-q.w(), -q.x(), -q.y(), -q.z());
  auto fs = ExtractFeatures(m, Bind(sk));
  ASSERT_TRUE(fs.ok());
  ASSERT_EQ(fs->pieces.size(), 1u);
  const auto& d = fs->pieces[0].data;
  ASSERT_EQ(d.rows(), 3);
  ASSERT_EQ(d.cols(), 151);
  // Stored on the w >= 0 half even though the motion holds -q.
  const Eigen::Quaterniond got = RowQuat(d, 1, kRotationOffset + 4 * kLHumerus);
  EXPECT_NEAR(got.w(), q.w(), 1e-12);
  EXPECT_NEAR(got.x(), q.x(), 1e-12);
  EXPECT_NEAR(got.z(), q.z(), 1e-12);
  // A still pose has identity velocities; other joints identity rotations.
  EXPECT_NEAR(d(1, kVelocityOffset + 4 * kLHumerus), 1.0, 1e-12);
  EXPECT_NEAR(d(1, kRotationOffset + 4 * kHead), 1.0, 1e-12);
}

TEST(FeaturesTest, ConstantRateRotationHasConstantVelocityQuaternion) {
  const Skeleton sk = CmuNamedSkeleton();
  const int n = 20;
  Motion m = MakeRestMotion(sk, 30.0, n);
  const int ltibia = sk.FindJoint("ltibia");
  const double step = 0.05;  // radians per frame about x
  for (int f = 0; f < n; ++f) {
    m.rotation(f, ltibia) = Eigen::Quaterniond(Eigen::AngleAxisd(step * f, Eigen::Vector3d::UnitX()));
    // Root walks 0.1 m per frame along world x while turning about y at a constant rate.
    m.translation(f, 0) = Eigen::Vector3d(0.1 * f, 0, 0);
    m.rotation(f, 0) = Eigen::Quaterniond(Eigen::AngleAxisd(0.02 * f, Eigen::Vector3d::UnitY()));
  }
  auto fs = ExtractFeatures(m, Bind(sk));
  ASSERT_TRUE(fs.ok());
  const auto& d = fs->pieces[0].data;
  const Eigen::Quaterniond expected(Eigen::AngleAxisd(2 * step, Eigen::Vector3d::UnitX()));
  const Eigen::Quaterniond root_expected(Eigen::AngleAxisd(0.04, Eigen::Vector3d::UnitY()));
  for (int f = 0; f < n; ++f) {  // edges too: the one-sided difference is squared
    const Eigen::Quaterniond v = RowQuat(d, f, kVelocityOffset + 4 * kLTibia);
    EXPECT_LT((v.coeffs() - expected.coeffs()).norm(), 1e-12) << "frame " << f;
    const Eigen::Quaterniond rv = RowQuat(d, f, kRootAngularOffset);
    EXPECT_LT((rv.coeffs() - root_expected.coeffs()).norm(), 1e-12) << "frame " << f;
    // Linear velocity 3 m/s along world x, seen from the turning root frame.
    const Eigen::Vector3d world_v(3.0, 0, 0);
    const Eigen::Vector3d local = m.rotation(f, 0).conjugate() * world_v;
    EXPECT_LT((d.row(f).segment<3>(kRootLinearOffset).transpose() - local).norm(), 1e-9) << "frame " << f;
  }
}

TEST(FeaturesTest, HemisphereCrossingSplitsTheSequence) {
  const Skeleton sk = CmuNamedSkeleton();
  const int n = 12;
  Motion m = MakeRestMotion(sk, 30.0, n);
  const int head = sk.FindJoint("head");
  // Rotate from 150 to 260 degrees about z: w crosses zero at 180 degrees, between
  // frame 3 (180 - 30/1 ...) and the next.
  for (int f = 0; f < n; ++f)
    m.rotation(f, head) = Eigen::Quaterniond(Eigen::AngleAxisd((150.0 + 10.0 * f) * M_PI / 180, Eigen::Vector3d::UnitZ()));
  auto fs = ExtractFeatures(m, Bind(sk));
  ASSERT_TRUE(fs.ok());
  // 150,160,170,180 | 190,...: w = cos(angle/2) changes sign after 180 (frame 3 has w = 0).
  ASSERT_EQ(fs->pieces.size(), 2u);
  EXPECT_EQ(fs->splits, std::vector<int>{4});
  EXPECT_EQ(fs->pieces[0].data.rows(), 4);
  EXPECT_EQ(fs->pieces[1].start_frame, 4);
  EXPECT_EQ(fs->pieces[1].data.rows(), 8);
  for (const auto& p : fs->pieces)
    for (int r = 0; r < p.data.rows(); ++r) EXPECT_GE(p.data(r, kRotationOffset + 4 * kHead), 0.0);
  // Velocities stay continuous across the split: 20 degrees per two frames everywhere.
  for (const auto& p : fs->pieces)
    for (int r = 0; r < p.data.rows(); ++r)
      EXPECT_NEAR(p.data(r, kVelocityOffset + 4 * kHead), std::cos(10.0 * M_PI / 180), 1e-12);
}

TEST(FeaturesTest, AMissingThoraxSharesTheUpperBacksRotation) {
  // The same spine with no thorax joint: upperback's rotation spans both segments and is
  // shared in equal halves, and the thorax member stays on.
  Skeleton sk = CmuNamedSkeleton();
  const int thorax = sk.FindJoint("thorax"), upperback = sk.FindJoint("upperback");
  std::vector<Joint> joints;
  for (int j = 0; j < sk.num_joints(); ++j) {
    if (j == thorax) continue;
    Joint jt = sk.joints[j];
    if (jt.parent == thorax) jt.parent = upperback, jt.offset += sk.joints[thorax].offset;
    if (jt.parent > thorax) --jt.parent;
    joints.push_back(jt);
  }
  sk.joints = joints;
  Motion m = MakeRestMotion(sk, 30.0, 2);
  const Eigen::Quaterniond bend(Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitX()));
  m.rotation(0, sk.FindJoint("upperback")) = m.rotation(1, sk.FindJoint("upperback")) = bend;
  const Retargeter rig = Bind(sk);
  EXPECT_EQ(rig.mapping().joints[kThorax].rule, MappingRule::kShared);
  EXPECT_TRUE(rig.all_present());
  auto fs = ExtractFeatures(m, rig);
  ASSERT_TRUE(fs.ok()) << fs.status().ToString();
  const Eigen::Quaterniond half(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  for (int c : {kUpperBack, kThorax}) {
    const Eigen::Quaterniond got = RowQuat(fs->pieces[0].data, 0, kRotationOffset + 4 * c);
    EXPECT_LT(got.angularDistance(half), 1e-9) << CanonicalJointName(c);
  }
  EXPECT_TRUE(GroupIsActive(FeatureGroups()[kThorax], rig.present()));
}

TEST(FeaturesTest, AbsentWristsAreIdentityAndTheMembersReadingThemOff) {
  Skeleton sk = CmuNamedSkeleton();
  for (const char* w : {"lwrist", "rwrist"}) {
    const int j = sk.FindJoint(w);
    sk.joints[j - 1].end_offset = sk.joints[j].offset;
    sk.joints.erase(sk.joints.begin() + j);
    for (auto& jt : sk.joints)
      if (jt.parent > j) --jt.parent;
  }
  Motion m = MakeRestMotion(sk, 30.0, 2);
  const Retargeter rig = Bind(sk);
  EXPECT_FALSE(rig.present()[kLWrist]);
  EXPECT_EQ(rig.mapping().joints[kLWrist].rule, MappingRule::kAbsent);
  auto fs = ExtractFeatures(m, rig);
  ASSERT_TRUE(fs.ok());
  EXPECT_DOUBLE_EQ(fs->pieces[0].data(0, kRotationOffset + 4 * kLWrist), 1.0);
  EXPECT_FALSE(GroupIsActive(FeatureGroups()[kLWrist], rig.present()));
  EXPECT_FALSE(GroupIsActive(FeatureGroups()[FindGroup("left_arm")], rig.present()));
  EXPECT_FALSE(GroupIsActive(FeatureGroups()[FindGroup("full_body")], rig.present()));
  EXPECT_TRUE(GroupIsActive(FeatureGroups()[FindGroup("left_leg")], rig.present()));
  EXPECT_TRUE(GroupIsActive(FeatureGroups()[FindGroup("root")], rig.present()));
}

TEST(FeaturesTest, AnExactTPoseRigsCanonicalFeaturesAreItsJointsOwnRotations) {
  // The tests' rig stands in the canonical T-pose on the canonical axes, so retargeting
  // leaves each joint's local rotation as it is, but for the hinges' rule: an elbow's or
  // knee's twist about its own bone moves into the wrist or foot below it. The layout-1
  // binding (each joint's own rotation, by the cmu-bvh profile's names) is an independent
  // path to the numbers.
  const Motion m = natmo::testing::SyntheticWalk(31, 90);
  const Retargeter rig = Bind(m.skeleton);
  EXPECT_EQ(rig.rest_source(), RestSource::kZeroPose);
  EXPECT_NEAR(rig.meters_per_unit(), 0.0254 / 0.45, 1e-12);
  auto legacy = MatchProfile(*FindProfile("cmu-bvh"), m.skeleton);
  ASSERT_TRUE(legacy.ok());
  const Retargeter own = Retargeter::Legacy(*legacy);
  for (int f = 0; f < m.num_frames; ++f) {
    const CanonicalFrame a = rig.Frame(m, f), b = own.Frame(m, f);
    EXPECT_LT(a.root_rotation.angularDistance(b.root_rotation), 1e-12);
    EXPECT_LT((a.root_position - b.root_position).norm(), 1e-12);
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      if (IsHinge(c) || IsHinge(c - 1)) continue;
      EXPECT_LT(a.local[c].angularDistance(b.local[c]), 1e-12) << CanonicalJointName(c) << " frame " << f;
    }
    for (int c : {kLRadius, kRRadius, kLTibia, kRTibia}) {
      const Eigen::Vector3d bone = TPoseDirection(c);
      EXPECT_NEAR(ToUpperHemisphere(a.local[c]).vec().dot(bone), 0.0, 1e-12) << "the hinge keeps no twist";
    }
    // The forearm's twist is the wrist's now: forearm and wrist together are unchanged.
    for (int c : {kLRadius, kRRadius})
      EXPECT_LT((a.local[c] * a.local[c + 1]).angularDistance(b.local[c] * b.local[c + 1]), 1e-12);
    // A foot keeps no roll about its own bone; shin and foot together point the foot as before.
    for (int c : {kLTibia, kRTibia}) {
      const Eigen::Vector3d foot = TPoseDirection(c + 1);
      EXPECT_NEAR(ToUpperHemisphere(a.local[c + 1]).vec().dot(foot), 0.0, 1e-12) << "the foot keeps no roll";
      EXPECT_LT(((a.local[c] * a.local[c + 1]) * foot - (b.local[c] * b.local[c + 1]) * foot).norm(), 1e-12);
    }
  }
}

TEST(FeaturesTest, ResamplesToTheModelRate) {
  const Skeleton sk = CmuNamedSkeleton();
  Motion m = MakeRestMotion(sk, 120.0, 121);
  auto fs = ExtractFeaturesAtModelRate(m, Bind(sk));
  ASSERT_TRUE(fs.ok());
  EXPECT_EQ(fs->num_frames, 31);
  EXPECT_DOUBLE_EQ(fs->frame_rate, 30.0);
}

}  // namespace
}  // namespace natmo
