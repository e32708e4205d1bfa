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
  EXPECT_NE(bad.output.find("was trained with another method, seed or ensemble shape than member file 0"), std::string::npos)
      << bad.output;
  // So is merging against other --data than the members were trained on: the file is named.
  const std::string other_data = natmo::testing::WriteSyntheticClips(dir, "other", 5, 90, 79);
  auto elsewhere = RunCommand(train + " --data " + other_data + " -q --out " + dir.File("elsewhere.natmo") + " merge" + parts);
  EXPECT_EQ(elsewhere.exit_code, 2);
  EXPECT_NE(elsewhere.output.find("member file 0 (") , std::string::npos) << elsewhere.output;
  EXPECT_NE(elsewhere.output.find("was trained on other data than --data"), std::string::npos) << elsewhere.output;
}

// natmo-train combine: whole bundles of two families become one ensemble whose members
// are both bundles' members, unchanged, under the min rule.
TEST(DistributedTrainingTest, CombineKeepsEveryMemberAndTakesTheMinimumOverBoth) {
  TempDir dir;
  const std::string data = natmo::testing::WriteSyntheticClips(dir, "data", 5, 90, 78);
  const std::string train = Binary("client/natmo-train");
  const std::string hmm = dir.File("hmm.natmo"), nb = dir.File("nb.natmo"), mixed = dir.File("mixed.natmo");
  ASSERT_EQ(RunCommand(train + " --data " + data + " --method hmm --states 3 --max-iterations 3 --seed 9 -q --out " + hmm).exit_code, 0);
  ASSERT_EQ(RunCommand(train + " --data " + data + " --method nb --single --seed 9 -q --out " + nb).exit_code, 0);
  auto c = RunCommand(train + " --data " + data + " -q --model-version 7 --out " + mixed + " combine " + hmm + " " + nb);
  ASSERT_EQ(c.exit_code, 0) << c.output;
  const std::string clips = data + "/walk_1.bvh " + dir.Write("new.bvh", WriteBvh(natmo::testing::SyntheticWalk(4545, 90)));
  auto score = [&](const std::string& model) {
    auto r = RunCommand(Binary("client/natmo") + " score --json --model-file " + model + " " + clips);
    EXPECT_NE(r.exit_code, 2) << r.output;
    return nlohmann::json::parse(r.output);
  };
  const auto a = score(hmm), b = score(nb), m = score(mixed);
  ASSERT_EQ(m.size(), 2u);
  for (size_t i = 0; i < m.size(); ++i) {
    ASSERT_EQ(m[i]["members"].size(), a[i]["members"].size() + b[i]["members"].size());
    for (size_t k = 0; k < a[i]["members"].size(); ++k) EXPECT_EQ(m[i]["members"][k], a[i]["members"][k]);
    for (size_t k = 0; k < b[i]["members"].size(); ++k)
      EXPECT_EQ(m[i]["members"][a[i]["members"].size() + k], b[i]["members"][k]);
    EXPECT_EQ(m[i]["sequence_score"], std::min(a[i]["sequence_score"].get<double>(), b[i]["sequence_score"].get<double>()));
  }
  // Bundles trained on other data cannot be combined: their normalizations differ.
  const std::string other_data = natmo::testing::WriteSyntheticClips(dir, "other", 5, 90, 79);
  const std::string other = dir.File("other.natmo");
  ASSERT_EQ(RunCommand(train + " --data " + other_data + " --method nb --single --seed 9 -q --out " + other).exit_code, 0);
  auto bad = RunCommand(train + " --data " + data + " -q --out " + dir.File("bad.natmo") + " combine " + hmm + " " + other);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("model file 1 ("), std::string::npos) << bad.output;
  EXPECT_NE(bad.output.find("was trained on other data than --data"), std::string::npos) << bad.output;
  // The same family twice has nothing to tell apart.
  auto twice = RunCommand(train + " --data " + data + " -q --out " + dir.File("twice.natmo") + " combine " + nb + " " + nb);
  EXPECT_EQ(twice.exit_code, 2);
  EXPECT_NE(twice.output.find("is in two of the model files"), std::string::npos) << twice.output;
}

}  // namespace
}  // namespace natmo
