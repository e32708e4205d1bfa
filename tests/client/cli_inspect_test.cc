// The real `natmo inspect` binary on fixtures the test writes.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/motion/bvh.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "tests/fixtures.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

using natmo::testing::Binary;
using natmo::testing::RunCommand;
using natmo::testing::TempDir;

std::string CmuLikeBvh(int frames) {
  Motion m = MakeRestMotion(natmo::testing::CmuBvhSkeleton(), 60.0, frames);
  for (int f = 0; f < frames; ++f) m.translation(f, 0) = Eigen::Vector3d(f * 0.5, 0, 0);
  return WriteBvh(m);
}

TEST(CliInspectTest, JsonDescribesTheClip) {
  TempDir dir;
  const std::string f = dir.Write("clip.bvh", CmuLikeBvh(61));
  auto r = RunCommand(Binary("client/natmo") + " inspect --json " + f);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto j = nlohmann::json::parse(r.output);
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["convention"], "cmu-asf");
  EXPECT_EQ(j[0]["root"]["joint"], "hip");
  // Which joint became which canonical joint, and by which rule.
  ASSERT_EQ(j[0]["mapping"].size(), 18u);
  EXPECT_EQ(j[0]["mapping"][kLFemur]["canonical"], "lfemur");
  EXPECT_EQ(j[0]["mapping"][kLFemur]["joint"], "lfemur");
  EXPECT_EQ(j[0]["mapping"][kLFemur]["rule"], "name");
  EXPECT_EQ(j[0]["mapping"][kLMetatarsal]["joint"], "lfoot");
  EXPECT_TRUE(j[0]["ignored_joints"].empty());
  EXPECT_EQ(j[0]["rest_pose"]["source"], "zero pose");
  EXPECT_NEAR(j[0]["meters_per_unit"].get<double>(), 0.0254 / 0.45, 1e-12);
  EXPECT_EQ(j[0]["frames"], 61);
  EXPECT_EQ(j[0]["frame_rate"], 60.0);
  EXPECT_EQ(j[0]["feature_frames"], 31);
  EXPECT_EQ(j[0]["feature_dims"], 151);
  EXPECT_EQ(j[0]["groups"].size(), 26u);
  EXPECT_EQ(j[0]["groups"][25]["dims"], 72);
  EXPECT_EQ(j[0]["pieces"].size(), 1u);
}

TEST(CliInspectTest, TextOutputAndHelp) {
  TempDir dir;
  const std::string f = dir.Write("clip.bvh", CmuLikeBvh(10));
  auto r = RunCommand(Binary("client/natmo") + " inspect " + f);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("lmetatarsal lfoot"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rest pose   zero pose"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("full_body=72"), std::string::npos) << r.output;
  auto h = RunCommand(Binary("client/natmo") + " inspect --help");
  EXPECT_EQ(h.exit_code, 0);
  EXPECT_NE(h.output.find("--json"), std::string::npos);
}

TEST(CliInspectTest, BadFileExitsTwoWithFileAndLine) {
  TempDir dir;
  std::string text = CmuLikeBvh(3);
  text = text.substr(0, text.size() - 10);  // cut into the last frame
  const std::string f = dir.Write("cut.bvh", text);
  auto r = RunCommand(Binary("client/natmo") + " inspect " + f);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("cut.bvh:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("INVALID_ARGUMENT"), std::string::npos) << r.output;
  auto missing = RunCommand(Binary("client/natmo") + " inspect " + dir.File("nope.bvh"));
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("NOT_FOUND"), std::string::npos) << missing.output;
  auto wrong = RunCommand(Binary("client/natmo") + " inspect --json " + dir.Write("x.txt", "hi"));
  EXPECT_EQ(wrong.exit_code, 2);
  EXPECT_NE(wrong.output.find("unknown motion file type"), std::string::npos) << wrong.output;
}

}  // namespace
}  // namespace natmo
