// Distributed training as the Kubernetes Indexed Job runs it, with the real binaries:
// natmo-train --member i for every member, then natmo-train merge. The merged bundle
// scores every clip exactly as a single-process training with the same seed.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::Binary;
using natmo::testing::RunCommand;
using natmo::testing::TempDir;

TEST(DistributedTrainingTest, MemberByMemberPlusMergeScoresLikeOneProcess) {
  TempDir dir;
  const std::string data = natmo::testing::WriteSyntheticClips(dir, "data", 5, 90, 77);
  const std::string common = " --data " + data + " --method hmm --states 3 --max-iterations 3 --seed 9 --model-version 4 -q";
  const std::string train = Binary("client/natmo-train");
  auto whole = RunCommand(train + common + " --out " + dir.File("whole.natmo"));
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  std::string parts;
  for (int i = 0; i < 26; ++i) {
    const std::string out = dir.File("member-" + std::to_string(i) + ".natmo");
    auto r = RunCommand(train + common + " --member " + std::to_string(i) + " --out " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    parts += " " + out;
  }
  auto merged = RunCommand(train + " --data " + data + " -q --out " + dir.File("merged.natmo") + " merge" + parts);
  ASSERT_EQ(merged.exit_code, 0) << merged.output;
  // Score the training clips and two new ones with both bundles through the CLI.
  const std::string clips = data + "/walk_0.bvh " + data + "/walk_3.bvh " +
                            dir.Write("new1.bvh", WriteBvh(natmo::testing::SyntheticWalk(4242, 100))) + " " +
                            dir.Write("new2.bvh", WriteBvh(natmo::testing::SyntheticWalk(4343, 70)));
  auto a = RunCommand(Binary("client/natmo") + " score --json --model-file " + dir.File("whole.natmo") + " " + clips);
  auto b = RunCommand(Binary("client/natmo") + " score --json --model-file " + dir.File("merged.natmo") + " " + clips);
  ASSERT_NE(a.exit_code, 2) << a.output;
  ASSERT_NE(b.exit_code, 2) << b.output;
  auto ja = nlohmann::json::parse(a.output), jb = nlohmann::json::parse(b.output);
  ASSERT_EQ(ja.size(), 4u);
  for (size_t i = 0; i < ja.size(); ++i) {
    EXPECT_EQ(ja[i]["score"], jb[i]["score"]) << i;
    EXPECT_EQ(ja[i]["threshold"], jb[i]["threshold"]);
    for (size_t m = 0; m < ja[i]["members"].size(); ++m) EXPECT_EQ(ja[i]["members"][m], jb[i]["members"][m]);
  }
  // Merging members from different seeds is refused.
  auto other = RunCommand(train + " --data " + data + " --method hmm --states 3 --max-iterations 3 --seed 10 -q --member 0 --out " +
                          dir.File("other.natmo"));
  ASSERT_EQ(other.exit_code, 0);
  std::string mixed = parts;
  mixed.replace(mixed.find(dir.File("member-0.natmo")), dir.File("member-0.natmo").size(), dir.File("other.natmo"));
  auto bad = RunCommand(train + " --data " + data + " -q --out " + dir.File("bad.natmo") + " merge" + mixed);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("different data, method, seed, profile or calibration hold-out"), std::string::npos) << bad.output;
}

}  // namespace
}  // namespace natmo
