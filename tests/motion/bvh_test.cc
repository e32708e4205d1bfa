#include "core/motion/bvh.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/test_util.h"

namespace natmo {
namespace {

// Root with 6 channels, a joint with a different rotation order, a joint with position
// channels of its own, an End Site. Two frames.
constexpr const char* kSmallBvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Head
    {
      OFFSET 0 5 0
      CHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Xrotation
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
  JOINT Leg
  {
    OFFSET 1 0 0
    CHANNELS 1 Zrotation
    End Site
    {
      OFFSET 0 -8 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 90 0 0 0 0 0 0 5 0 0 0 0 45
1.5 2 3 10 20 30 -40 50 60 0.5 5.5 -0.5 15 25 35 -45
)";

double QuatDistance(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return std::min((a.coeffs() - b.coeffs()).norm(), (a.coeffs() + b.coeffs()).norm());
}

TEST(BvhTest, ParsesHierarchyChannelsAndFrames) {
  auto m = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->num_frames, 2);
  EXPECT_DOUBLE_EQ(m->frame_rate, 30.0);  // 1/0.0333333 snapped
  ASSERT_EQ(m->skeleton.num_joints(), 4);
  EXPECT_EQ(m->skeleton.joints[2].name, "Head");
  EXPECT_EQ(m->skeleton.joints[2].parent, 1);
  EXPECT_EQ(m->skeleton.joints[3].parent, 0);
  ASSERT_TRUE(m->skeleton.joints[2].end_offset.has_value());
  EXPECT_TRUE(m->skeleton.joints[2].end_offset->isApprox(Eigen::Vector3d(0, 2, 0)));
  EXPECT_FALSE(m->skeleton.joints[1].end_offset.has_value());
  EXPECT_TRUE(m->translation(0, 0).isApprox(Eigen::Vector3d(1, 2, 3)));
  // Joints without position channels keep their OFFSET; Head's position channels replace it.
  EXPECT_TRUE(m->translation(0, 1).isApprox(Eigen::Vector3d(0, 10, 0)));
  EXPECT_TRUE(m->translation(1, 2).isApprox(Eigen::Vector3d(0.5, 5.5, -0.5)));
}

TEST(BvhTest, KnownPoseGivesKnownQuaternionsAndPositions) {
  auto m = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_TRUE(m.ok());
  // Frame 0: root Zrotation 90 -> q = (cos 45, 0, 0, sin 45).
  const double h = std::sqrt(0.5);
  EXPECT_LT(QuatDistance(m->rotation(0, 0), Eigen::Quaterniond(h, 0, 0, h)), 1e-12);
  // Leg Zrotation 45.
  EXPECT_LT(QuatDistance(m->rotation(0, 3), Eigen::Quaterniond(std::cos(M_PI / 8), 0, 0, std::sin(M_PI / 8))), 1e-12);
  // FK: Chest at root + Rz(90)*(0,10,0) = (1,2,3) + (-10,0,0).
  std::vector<Eigen::Vector3d> pos;
  std::vector<Eigen::Quaterniond> rot;
  ForwardKinematics(*m, 0, &pos, &rot);
  EXPECT_TRUE(pos[1].isApprox(Eigen::Vector3d(-9, 2, 3), 1e-12));
  EXPECT_TRUE(pos[3].isApprox(Eigen::Vector3d(1, 3, 3), 1e-12));
}

TEST(BvhTest, RotationChannelsComposeInListedOrder) {
  auto m = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_TRUE(m.ok());
  auto deg = [](double d) { return d * M_PI / 180.0; };
  // Frame 1, root "Zrotation Xrotation Yrotation" = 10 20 30 -> Rz(10) Rx(20) Ry(30).
  const Eigen::Quaterniond root = Eigen::AngleAxisd(deg(10), Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(deg(20), Eigen::Vector3d::UnitX()) *
                                  Eigen::AngleAxisd(deg(30), Eigen::Vector3d::UnitY());
  EXPECT_LT(QuatDistance(m->rotation(1, 0), root), 1e-12);
  // Chest "Xrotation Yrotation Zrotation" = -40 50 60 -> Rx Ry Rz.
  const Eigen::Quaterniond chest = Eigen::AngleAxisd(deg(-40), Eigen::Vector3d::UnitX()) *
                                   Eigen::AngleAxisd(deg(50), Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(deg(60), Eigen::Vector3d::UnitZ());
  EXPECT_LT(QuatDistance(m->rotation(1, 1), chest), 1e-12);
  // Head "Yrotation Zrotation Xrotation" = 15 25 35.
  const Eigen::Quaterniond head = Eigen::AngleAxisd(deg(15), Eigen::Vector3d::UnitY()) *
                                  Eigen::AngleAxisd(deg(25), Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(deg(35), Eigen::Vector3d::UnitX());
  EXPECT_LT(QuatDistance(m->rotation(1, 2), head), 1e-12);
}

void ExpectSameMotion(const Motion& a, const Motion& b, double tol) {
  ASSERT_EQ(a.num_frames, b.num_frames);
  ASSERT_EQ(a.skeleton.num_joints(), b.skeleton.num_joints());
  EXPECT_NEAR(a.frame_rate, b.frame_rate, 1e-9);
  for (int j = 0; j < a.skeleton.num_joints(); ++j) {
    EXPECT_EQ(a.skeleton.joints[j].name, b.skeleton.joints[j].name);
    EXPECT_EQ(a.skeleton.joints[j].parent, b.skeleton.joints[j].parent);
    EXPECT_LT((a.skeleton.joints[j].offset - b.skeleton.joints[j].offset).norm(), tol);
  }
  for (int f = 0; f < a.num_frames; ++f)
    for (int j = 0; j < a.skeleton.num_joints(); ++j) {
      EXPECT_LT(QuatDistance(a.rotation(f, j), b.rotation(f, j)), tol) << "frame " << f << " joint " << j;
      EXPECT_LT((a.translation(f, j) - b.translation(f, j)).norm(), tol) << "frame " << f << " joint " << j;
    }
}

TEST(BvhTest, RoundTripPreservesEveryValue) {
  auto m = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_TRUE(m.ok());
  const std::string written = WriteBvh(*m);
  auto again = ParseBvh(written, "written.bvh");
  ASSERT_TRUE(again.ok()) << again.status().ToString() << "\n" << written;
  ExpectSameMotion(*m, *again, 1e-6);
  // Channel values in their canonical range come back as written.
  EXPECT_NE(written.find("1.5 2 3 10 20 30 -40 50 60 0.5 5.5 -0.5 15 25 35 -45"), std::string::npos) << written;
  // And the writer is a fixed point.
  EXPECT_EQ(WriteBvh(*again), written);
}

TEST(BvhTest, WriterFollowsTheHierarchyNotTheJointOrder) {
  // A skeleton whose joints are not in depth-first order (a root with two chains, listed
  // breadth first): the file lists the hierarchy depth first, and each frame's values must
  // follow that order, not the record's.
  Skeleton sk;
  sk.source_format = SourceFormat::kBvh;
  const auto add = [&](const char* name, int parent, Eigen::Vector3d offset) {
    Joint j;
    j.name = name;
    j.parent = parent;
    j.offset = offset;
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) j.channels.push_back({Channel::Kind::kRotation, a});
    if (parent < 0) j.channels.insert(j.channels.begin(), {{Channel::Kind::kTranslation, Axis::kX},
                                                           {Channel::Kind::kTranslation, Axis::kY},
                                                           {Channel::Kind::kTranslation, Axis::kZ}});
    j.end_offset = Eigen::Vector3d(0, 1, 0);
    sk.joints.push_back(j);
  };
  add("root", -1, Eigen::Vector3d::Zero());
  add("a1", 0, Eigen::Vector3d(1, 0, 0));
  add("b1", 0, Eigen::Vector3d(-1, 0, 0));
  add("a2", 1, Eigen::Vector3d(0, 1, 0));
  add("b2", 2, Eigen::Vector3d(0, 1, 0));
  Motion m = MakeRestMotion(sk, 30, 2);
  for (int j = 0; j < 5; ++j)
    m.rotation(1, j) = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * (j + 1), Eigen::Vector3d(1, 2, 3).normalized()));
  auto again = ParseBvh(WriteBvh(m), "order.bvh");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  for (int j = 0; j < 5; ++j) {
    const int k = again->skeleton.FindJoint(sk.joints[j].name);
    EXPECT_LT(again->rotation(1, k).angularDistance(m.rotation(1, j)), 1e-9) << sk.joints[j].name;
  }
}

struct BadCase {
  const char* name;
  std::string text;
  const char* expect;  // substring of the error
};

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const size_t p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return s.replace(p, from.size(), to);
}

TEST(BvhTest, BadInputIsAClearErrorWithLine) {
  const std::string good = kSmallBvh;
  const std::vector<BadCase> cases = {
      {"truncated hierarchy", good.substr(0, good.find("JOINT Leg")), "truncated"},
      {"truncated frames", good.substr(0, good.rfind("1.5 2 3")), "small.bvh:33: truncated: the header declares 2 frames, the data holds 1"},
      {"wrong channel count", Replace(good, " 0 0 0 45\n", " 0 0 0\n"), "small.bvh:33: frame 0 has 15 values; the hierarchy declares 16"},
      {"non-number", Replace(good, "1.5 2 3", "1.5 abc 3"), "small.bvh:34: frame 1, value 2: 'abc' is not a number"},
      {"too many frames", Replace(good, "Frames: 2", "Frames: 1"), "small.bvh:34: more frame data than the 1 frames"},
      {"bad channel", Replace(good, "Zrotation Xrotation Yrotation\n  JOINT", "Zrotation Xrotation Wrotation\n  JOINT"), "small.bvh:5:"},
      {"bad offset", Replace(good, "OFFSET 0 10 0", "OFFSET 0 ten 0"), "small.bvh:8: OFFSET value 'ten'"},
      {"duplicate channel", Replace(good, "CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 3 Xrotation Xrotation Zrotation"), "lists a channel twice"},
      {"no motion", good.substr(0, good.find("MOTION")), "no MOTION section"},
      {"zero frame time", Replace(good, "Frame Time: 0.0333333", "Frame Time: 0"), "Frame Time must be a positive"},
      {"empty", "", "empty file"},
      {"not bvh", "hello\n", "small.bvh:1: expected HIERARCHY"},
      {"two roots", Replace(good, "MOTION", "ROOT X\n{\nOFFSET 0 0 0\n}\nMOTION"), "a second ROOT"},
  };
  for (const auto& c : cases) {
    auto r = ParseBvh(c.text, "small.bvh");
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.name;
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos)
        << c.name << ": got '" << r.status().message() << "'";
  }
}

TEST(BvhTest, NonFiniteValuesAreReadAsZeroAndRecorded) {
  // NaN and infinity, as tools spell them: the file reads, each value recorded with its
  // frame, joint and line (the retargeting stage decides whether it matters).
  for (const char* spelling : {"nan", "-nan", "inf", "-Infinity", "1.#QNAN", "-1.#IND", "nan(ind)"}) {
    auto m = ParseBvh(Replace(kSmallBvh, "1.5 2 3", std::string("1.5 ") + spelling + " 3"), "small.bvh");
    ASSERT_TRUE(m.ok()) << spelling << ": " << m.status().ToString();
    ASSERT_EQ(m->nonfinite.size(), 1u) << spelling;
    EXPECT_EQ(m->nonfinite[0].frame, 1);
    EXPECT_EQ(m->nonfinite[0].joint, 0);
    EXPECT_EQ(m->nonfinite[0].line, 34);
    EXPECT_TRUE(m->Validate().ok());
  }
}

TEST(BvhTest, CrLfFilesParse) {
  std::string crlf;
  for (char ch : std::string(kSmallBvh)) {
    if (ch == '\n') crlf += '\r';
    crlf += ch;
  }
  auto m = ParseBvh(crlf, "crlf.bvh");
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->num_frames, 2);
}

// What BVH writers in the wild print, each a variant of kSmallBvh that must read to the
// same skeleton and values: keyword case, tabs, "End Site" glued, spaced colons, a decimal
// comma in Frame Time, no Frames line at all (counted from the data, with a warning), and
// joint names in Latin-1 bytes (kept as bytes; the service edge sanitizes them for output).
TEST(BvhTest, WriterQuirksReadLikeThePlainFile) {
  auto plain = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_TRUE(plain.ok());
  struct Variant {
    std::string name, text;
    bool warns;
  };
  const std::string good = kSmallBvh;
  std::string tabs = good;
  for (char& c : tabs)
    if (c == ' ') c = '\t';
  const std::vector<Variant> variants = {
      {"lowercase keywords", Replace(Replace(Replace(Replace(Replace(good, "HIERARCHY", "hierarchy"), "ROOT", "root"), "MOTION", "Motion"), "End Site", "end site"), "Frames:", "FRAMES:"), false},
      {"tabs", tabs, false},
      {"EndSite glued", Replace(good, "End Site", "EndSite"), false},
      {"spaced colons", Replace(Replace(good, "Frames: 2", "Frames : 2"), "Frame Time: 0.0333333", "Frame Time :0.0333333"), false},
      {"decimal comma", Replace(good, "Frame Time: 0.0333333", "Frame Time: 0,0333333"), false},
      {"no Frames line", Replace(good, "Frames: 2\n", ""), true},
      {"blank lines", Replace(Replace(good, "MOTION\n", "MOTION\n\n"), "Frame Time: 0.0333333\n", "Frame Time: 0.0333333\n\n"), false},
      {"Latin-1 name", Replace(good, "JOINT Leg", "JOINT Hanche_\xe9"), false},
  };
  for (const auto& v : variants) {
    auto m = ParseBvh(v.text, "quirk.bvh");
    ASSERT_TRUE(m.ok()) << v.name << ": " << m.status().ToString();
    EXPECT_EQ(m->num_frames, 2) << v.name;
    EXPECT_DOUBLE_EQ(m->frame_rate, 30.0) << v.name;
    ASSERT_EQ(m->skeleton.num_joints(), 4) << v.name;
    ASSERT_EQ(m->rotations.size(), plain->rotations.size()) << v.name;
    for (size_t i = 0; i < m->rotations.size(); ++i)
      EXPECT_LT(QuatDistance(m->rotations[i], plain->rotations[i]), 1e-12) << v.name << " rotation " << i;
    EXPECT_EQ(!m->warnings.empty(), v.warns) << v.name;
  }
  auto counted = ParseBvh(Replace(good, "Frames: 2\n", ""), "quirk.bvh");
  ASSERT_TRUE(counted.ok());
  ASSERT_FALSE(counted->warnings.empty());
  EXPECT_NE(counted->warnings[0].find("no 'Frames:' line; the data holds 2 frames"), std::string::npos);
  // Still an error: a Frames line that disagrees with the data, or two of them.
  EXPECT_FALSE(ParseBvh(Replace(good, "Frames: 2\n", "Frames: 2\nFrames: 2\n"), "q.bvh").ok());
  EXPECT_FALSE(ParseBvh(Replace(good, "Frame Time: 0.0333333", "Frame Time: 0,03,3"), "q.bvh").ok());
}

}  // namespace
}  // namespace natmo
