#include "core/motion/asf_amc.h"

#include <gtest/gtest.h>

#include <cmath>

namespace natmo {
namespace {

constexpr const char* kAsf = R"(# test skeleton
:version 1.10
:name tiny
:units
  mass 1.0
  length 1.0
  angle deg
:documentation
  free text here
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rx
    limits (-90.0 90.0)
  end
  begin
     id 2
     name lower
     direction 0 1 0
     length 3
     axis 10 -20 30 XYZ
    dof rx ry rz
    limits (-inf inf)
           (-90 90)
           (-90 90)
  end
  begin
    id 3
    name fixed
    direction 0 0 1
    length 1
    axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root upper fixed
    upper lower
  end
)";

constexpr const char* kAmc = R"(#!OML:ASF tiny.asf
:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 0 0 0
upper 90
lower 0 0 0
2
root 1.5 2 3 10 -20 30
upper -30
lower 5 10 -15
)";

double QuatDistance(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return std::min((a.coeffs() - b.coeffs()).norm(), (a.coeffs() + b.coeffs()).norm());
}

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const size_t p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return s.replace(p, from.size(), to);
}

TEST(AsfTest, ParsesBonesHierarchyDofsAndLimits) {
  auto sk = ParseAsf(kAsf, "tiny.asf");
  ASSERT_TRUE(sk.ok()) << sk.status().ToString();
  ASSERT_EQ(sk->num_joints(), 4);
  EXPECT_EQ(sk->joints[0].name, "root");
  EXPECT_EQ(sk->joints[1].name, "upper");
  EXPECT_EQ(sk->joints[2].name, "lower");
  EXPECT_EQ(sk->joints[2].parent, 1);
  EXPECT_EQ(sk->joints[3].name, "fixed");
  EXPECT_EQ(sk->joints[3].parent, 0);
  EXPECT_TRUE(sk->joints[3].channels.empty());
  ASSERT_EQ(sk->joints[2].limits.size(), 3u);
  EXPECT_TRUE(std::isinf(sk->joints[2].limits[0].first));
  EXPECT_DOUBLE_EQ(sk->joints[2].limits[1].second, 90.0);
  // The child of 'upper' starts at upper's end: offset = upper's bone vector.
  EXPECT_TRUE(sk->joints[2].offset.isApprox(Eigen::Vector3d(2, 0, 0)));
  EXPECT_NEAR(sk->meters_per_unit, 0.0254, 1e-12);
}

TEST(AmcTest, AxisFrameGivesLocalRotationCMCinv) {
  auto sk = ParseAsf(kAsf, "tiny.asf");
  ASSERT_TRUE(sk.ok());
  auto m = ParseAmc(kAmc, "tiny.amc", *sk, 120.0);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->num_frames, 2);
  // upper: C = Rz(90), M = Rx(90) => C M C^-1 = a 90-degree turn about C*x = +y.
  const Eigen::Quaterniond expected(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
  EXPECT_LT(QuatDistance(m->rotation(0, 1), expected), 1e-12);
  // Bone ends (the golden convention): upper end = root + Ry(90)*(2,0,0) = (1,2,1);
  // lower has identity M so its end = (1,2,1) + Ry(90)*(0,3,0) = (1,5,1).
  const auto ends = SegmentEnds(*m, 0);
  EXPECT_TRUE(ends[1].isApprox(Eigen::Vector3d(1, 2, 1), 1e-12)) << ends[1].transpose();
  EXPECT_TRUE(ends[2].isApprox(Eigen::Vector3d(1, 5, 1), 1e-12)) << ends[2].transpose();
  EXPECT_TRUE(ends[3].isApprox(Eigen::Vector3d(1, 2, 4), 1e-12)) << ends[3].transpose();
}

TEST(AmcTest, DofsComposeInReverseListedOrderInsideTheAxisFrame) {
  auto sk = ParseAsf(kAsf, "tiny.asf");
  auto m = ParseAmc(kAmc, "tiny.amc", *sk, 120.0);
  ASSERT_TRUE(m.ok());
  auto deg = [](double d) { return d * M_PI / 180.0; };
  auto rx = [&](double d) { return Eigen::Quaterniond(Eigen::AngleAxisd(deg(d), Eigen::Vector3d::UnitX())); };
  auto ry = [&](double d) { return Eigen::Quaterniond(Eigen::AngleAxisd(deg(d), Eigen::Vector3d::UnitY())); };
  auto rz = [&](double d) { return Eigen::Quaterniond(Eigen::AngleAxisd(deg(d), Eigen::Vector3d::UnitZ())); };
  const Eigen::Quaterniond c = rz(30) * ry(-20) * rx(10);  // axis 10 -20 30 XYZ
  const Eigen::Quaterniond mm = rz(-15) * ry(10) * rx(5);  // dof rx ry rz = 5 10 -15
  EXPECT_LT(QuatDistance(m->rotation(1, 2), c * mm * c.conjugate()), 1e-12);
  EXPECT_LT(QuatDistance(m->rotation(1, 0), rz(30) * ry(-20) * rx(10)), 1e-12);
  EXPECT_TRUE(m->translation(1, 0).isApprox(Eigen::Vector3d(1.5, 2, 3)));
}

TEST(AmcTest, RadiansFromUnitsOrKeyword) {
  const std::string rad_asf = Replace(kAsf, "angle deg", "angle rad");
  // Axis values are radians now: rebuild 'upper' with axis 0 0 pi/2.
  const std::string asf = Replace(rad_asf, "axis 0 0 90 XYZ", "axis 0 0 1.5707963267948966 XYZ");
  auto sk = ParseAsf(asf, "rad.asf");
  ASSERT_TRUE(sk.ok()) << sk.status().ToString();
  std::string amc = Replace(kAmc, ":DEGREES\n", "");
  amc = Replace(amc, "upper 90", "upper 1.5707963267948966");
  auto m = ParseAmc(amc, "rad.amc", *sk, 120.0);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_LT(QuatDistance(m->rotation(0, 1), Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()))),
            1e-12);
}

TEST(AsfAmcTest, RoundTripPreservesEveryValue) {
  auto sk = ParseAsf(kAsf, "tiny.asf");
  ASSERT_TRUE(sk.ok());
  auto m = ParseAmc(kAmc, "tiny.amc", *sk, 120.0);
  ASSERT_TRUE(m.ok());
  const std::string asf2 = WriteAsf(*sk);
  auto sk2 = ParseAsf(asf2, "written.asf");
  ASSERT_TRUE(sk2.ok()) << sk2.status().ToString() << "\n" << asf2;
  auto amc2 = WriteAmc(*m);
  ASSERT_TRUE(amc2.ok());
  auto m2 = ParseAmc(*amc2, "written.amc", *sk2, 120.0);
  ASSERT_TRUE(m2.ok()) << m2.status().ToString() << "\n" << *amc2;
  ASSERT_EQ(m2->num_frames, m->num_frames);
  for (int j = 0; j < sk->num_joints(); ++j) {
    EXPECT_EQ(sk2->joints[j].name, sk->joints[j].name);
    EXPECT_EQ(sk2->joints[j].channels, sk->joints[j].channels);
    EXPECT_LT(QuatDistance(sk2->joints[j].axis_frame, sk->joints[j].axis_frame), 1e-9);
    EXPECT_EQ(sk2->joints[j].limits.size(), sk->joints[j].limits.size());
    for (int f = 0; f < m->num_frames; ++f) {
      EXPECT_LT(QuatDistance(m2->rotation(f, j), m->rotation(f, j)), 1e-6);
      EXPECT_LT((m2->translation(f, j) - m->translation(f, j)).norm(), 1e-6);
    }
  }
  // The dof values themselves survive (they are in the canonical Euler range).
  EXPECT_NE(amc2->find("lower 5 10 -15"), std::string::npos) << *amc2;
  EXPECT_NE(amc2->find("root 1.5 2 3 10 -20 30"), std::string::npos) << *amc2;
}

TEST(AmcTest, FileEndingInsideTheLastFrameRepeatsItsMissingBonesWithAWarning) {
  auto sk = ParseAsf(kAsf, "tiny.asf");
  const std::string amc = Replace(kAmc, "lower 5 10 -15\n", "");
  auto m = ParseAmc(amc, "cut.amc", *sk, 120.0);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->num_frames, 2);
  EXPECT_LT(QuatDistance(m->rotation(1, 2), m->rotation(0, 2)), 1e-15);
  ASSERT_EQ(m->warnings.size(), 1u);
  EXPECT_NE(m->warnings[0].find("cut.amc:8: the file ends inside frame 2; lower repeat the previous frame"),
            std::string::npos)
      << m->warnings[0];
}

TEST(AmcTest, WriterNeedsAnAsfSkeleton) {
  Motion m;
  m.skeleton.source_format = SourceFormat::kBvh;
  EXPECT_EQ(WriteAmc(m).status().code(), StatusCode::kFailedPrecondition);
}

struct BadCase {
  const char* name;
  std::string asf;
  std::string amc;
  const char* expect;
};

TEST(AmcTest, ForceAllJointsBe3DofReadsLikeItsPlainTwin) {
  // The CMU/USC mocapPlayer tools write every bone with 3 values: its own dofs in ASF
  // order, then zeros; bones without dofs appear too.
  const std::string forced = ":FORCE-ALL-JOINTS-BE-3DOF\n" + std::string(kAmc);
  std::string padded = Replace(forced, "upper 90\n", "upper 90 0 0\nfixed 0 0 0\n");
  padded = Replace(padded, "upper -30\n", "upper -30 0 0\n");
  auto sk = ParseAsf(kAsf, "tiny.asf");
  ASSERT_TRUE(sk.ok());
  auto plain = ParseAmc(kAmc, "tiny.amc", *sk, 120);
  auto three = ParseAmc(padded, "tiny3.amc", *sk, 120);
  ASSERT_TRUE(plain.ok() && three.ok()) << three.status().ToString();
  ASSERT_EQ(three->num_frames, plain->num_frames);
  for (size_t i = 0; i < plain->rotations.size(); ++i) EXPECT_LT(QuatDistance(three->rotations[i], plain->rotations[i]), 1e-12);
  EXPECT_TRUE(three->warnings.empty());
  // A bone line of its own dofs' count is an error in such a file, naming the rule.
  auto short_line = ParseAmc(Replace(forced, "upper 90\n", "upper 90\n"), "f.amc", *sk, 120);
  ASSERT_FALSE(short_line.ok());
  EXPECT_NE(short_line.status().message().find("f.amc:7: bone 'upper' has 1 values; a :FORCE-ALL-JOINTS-BE-3DOF file gives every bone 3"),
            std::string::npos) << short_line.status().message();
  // Non-zero padding is read past, with a warning naming the line.
  auto odd = ParseAmc(Replace(padded, "upper 90 0 0", "upper 90 0 7"), "odd.amc", *sk, 120);
  ASSERT_TRUE(odd.ok());
  ASSERT_EQ(odd->warnings.size(), 1u);
  EXPECT_NE(odd->warnings[0].find("odd.amc:7: 1 padding value(s)"), std::string::npos) << odd->warnings[0];
}

TEST(AsfAmcTest, BadInputIsAClearErrorWithLine) {
  const std::string a = kAsf, m = kAmc;
  const std::vector<BadCase> cases = {
      {"unknown bone in amc", a, Replace(m, "lower 5 10 -15", "elbow 5 10 -15"), "tiny.amc:11: unknown bone 'elbow'"},
      {"wrong value count", a, Replace(m, "upper -30", "upper -30 4"), "tiny.amc:10: bone 'upper' has 2 values; its ASF dofs are 1"},
      {"word in amc", a, Replace(m, "upper -30", "upper x"), "tiny.amc:10: bone 'upper' value 1: 'x' is not a number"},
      {"missing bone", a, Replace(m, "upper 90\n", ""), "tiny.amc:4: frame 1: bone 'upper' is missing"},
      {"frame gap", a, Replace(m, "\n2\n", "\n3\n"), "frame number 3 follows 1"},
      {"truncated asf", a.substr(0, a.find("  end\n  begin\n     id 2")), "", "truncated"},
      {"hierarchy unknown", Replace(a, "upper lower", "upper elbow"), "", "unknown bone 'elbow'"},
      {"bad axis", Replace(a, "axis 0 0 90 XYZ", "axis 0 0 90 XXZ"), "", "tiny.asf:21: bone axis"},
      {"bad dof", Replace(a, "dof rx\n", "dof rq\n"), "", "tiny.asf:22: dof 'rq'"},
      {"length dof unsupported", Replace(a, "dof rx\n", "dof rx l\n"), "", "dof 'l' of bone 'upper' is not supported"},
      {"nan in asf", Replace(a, "length 3", "length nan"), "", "tiny.asf:"},
      {"empty amc", a, "", "no frames"},
      {"data before frame", a, Replace(m, "1\nroot 1 2 3", "root 1 2 3"), "before the first frame number"},
  };
  for (const auto& c : cases) {
    auto sk = ParseAsf(c.asf, "tiny.asf");
    Status st = sk.status();
    if (sk.ok()) {
      ASSERT_FALSE(c.amc.empty() && std::string(c.expect) != "no frames") << c.name << ": ASF unexpectedly parsed";
      auto mo = ParseAmc(c.amc, "tiny.amc", *sk, 120.0);
      ASSERT_FALSE(mo.ok()) << c.name;
      st = mo.status();
    }
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << c.name;
    EXPECT_NE(st.message().find(c.expect), std::string::npos) << c.name << ": got '" << st.message() << "'";
  }
}

}  // namespace
}  // namespace natmo
