#include "core/motion/profile.h"

#include <gtest/gtest.h>

#include "core/motion/bvh.h"

namespace natmo {
namespace {

Skeleton NamedSkeleton(const std::vector<std::string>& names) {
  Skeleton sk;
  for (size_t i = 0; i < names.size(); ++i) {
    Joint j;
    j.name = names[i];
    j.parent = static_cast<int>(i) - 1;
    sk.joints.push_back(j);
  }
  return sk;
}

TEST(ProfileTest, BuiltinsParseAndAreDistinct) {
  const auto& ps = BuiltinProfiles();
  ASSERT_EQ(ps.size(), 3u);
  std::set<std::string> names;
  for (const auto& p : ps) names.insert(p.name);
  EXPECT_EQ(names, (std::set<std::string>{"cmu-asf", "cmu-bvh", "bandai-namco"}));
}

TEST(ProfileTest, MatchesCmuNamesAndReportsMissingJoints) {
  std::vector<std::string> names = {"root"};
  for (int c = 0; c < kNumCanonicalJoints; ++c) names.emplace_back(CanonicalJointName(c));
  // CMU calls the metatarsal bones lfoot/rfoot.
  for (auto& n : names) {
    if (n == "lmetatarsal") n = "lfoot";
    if (n == "rmetatarsal") n = "rfoot";
  }
  auto m = MatchAnyProfile(NamedSkeleton(names));
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->profile_name, "cmu-asf");
  for (int c = 0; c < kNumCanonicalJoints; ++c) EXPECT_TRUE(m->present(c));

  // Remove two joints: the error names exactly those.
  names.erase(std::find(names.begin(), names.end(), "lwrist"));
  names.erase(std::find(names.begin(), names.end(), "rtibia"));
  auto bad = MatchAnyProfile(NamedSkeleton(names));
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kNotFound);
  EXPECT_NE(bad.status().message().find("'cmu-asf': it lacks 2 joint(s): lwrist (lwrist), rtibia (rtibia)"),
            std::string::npos)
      << bad.status().message();
}

TEST(ProfileTest, BandaiProfileHasAbsentJointsAndReferences) {
  auto p = FindProfile("bandai-namco");
  ASSERT_TRUE(p.ok());
  ASSERT_TRUE(p->joint_names[kThorax].has_value());  // null: the rig has none
  EXPECT_TRUE(p->joint_names[kThorax]->empty());
  EXPECT_TRUE(p->joint_names[kUpperNeck]->empty());
  EXPECT_GT(std::abs(p->reference[kLFemur].w() - 1.0), 0.5);  // femurs sit near 180 degrees
  EXPECT_DOUBLE_EQ(p->meters_per_unit, 0.01);
}

TEST(ProfileTest, ProfileFileErrorsAreClear) {
  EXPECT_NE(ParseProfile("{", "p.json").status().message().find("p.json: profile is not a JSON object"),
            std::string::npos);
  // A user's profile may name some joints and leave the rest to automatic mapping; only a
  // complete one binds a layout-1 model.
  const std::string partial = R"({"name":"x","root":["r"],"joints":{"head":["h"],"lwrist":null}})";
  auto p = ParseProfile(partial, "p.json");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_FALSE(p->joint_names[kLowerBack].has_value());
  ASSERT_TRUE(p->joint_names[kHead].has_value());
  EXPECT_EQ(p->joint_names[kHead]->front(), "h");
  EXPECT_TRUE(p->joint_names[kLWrist]->empty());
  EXPECT_FALSE(p->complete());
  EXPECT_NE(ParseProfile(R"({"name":"x","rest_rotations":{"Hips":[0,0,0]}})", "p.json").status().message().find(
                "p.json: rest rotation of 'Hips' must be [w, x, y, z]"),
            std::string::npos);
  const std::string unknown = R"({"name":"x","root":["r"],"joints":{"elbow":["h"]}})";
  EXPECT_NE(ParseProfile(unknown, "p.json").status().message().find("'elbow' is not one of the 18"),
            std::string::npos);
  EXPECT_EQ(FindProfile("/no/such/profile.json").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace natmo
