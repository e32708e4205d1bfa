// The evaluation pipeline end to end on fixtures the test writes: natmo-train ->
// natmo-testset -> natmo-eval. Checks the report directory a user gets (Table 1 layout,
// ROC/AUC per method, every clip's scores in JSON and CSV) and that the worst clips per
// category are rendered as natmo report pages linked from report.md.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/common/file_util.h"
#include "tests/fixtures.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;

TEST(EvalCliTest, TrainTestsetEvalWritesTheReportAndWorstClipPages) {
  testing::TempDir dir;
  const std::string train = testing::WriteSyntheticClips(dir, "train", 6, 200, 40);
  const std::string held_out = testing::WriteSyntheticClips(dir, "held_out", 3, 200, 90);
  const std::string model = dir.File("m.natmo");
  auto t = testing::RunCommand(testing::Binary("client/natmo-train") + " --data " + train +
                               " --method nb --out " + model + " --seed 3 2>&1");
  ASSERT_EQ(t.exit_code, 0) << t.output;
  auto s = testing::RunCommand(testing::Binary("client/natmo-testset") + " --data " + held_out + " --out " +
                               dir.File("testset") + " --seed 5 2>&1");
  ASSERT_EQ(s.exit_code, 0) << s.output;
  const std::string out = dir.File("report");
  auto e = testing::RunCommand(testing::Binary("client/natmo-eval") + " --manifest " + dir.File("testset/manifest.csv") +
                               " --model " + model + " --out " + out + " --no-plots --clip-pages 1 2>&1");
  ASSERT_EQ(e.exit_code, 0) << e.output;

  auto report = nlohmann::json::parse(*ReadFile(out + "/report.json"));
  ASSERT_EQ(report["methods"].size(), 2u);  // natmo's score and the paper's sequence score
  const int clips = report["clips"];
  ASSERT_GT(clips, 10);
  for (const auto& m : report["methods"]) {
    EXPECT_GE(m["auc"].get<double>(), 0.0);
    EXPECT_LE(m["auc"].get<double>(), 1.0);
    EXPECT_EQ(m["scored"].get<int>() + m["failed"].get<int>(), clips);
  }
  const auto& categories = report["categories"];
  EXPECT_GE(categories.size(), 8u);
  auto scores = nlohmann::json::parse(*ReadFile(out + "/scores.json"));
  EXPECT_EQ(static_cast<int>(scores.size()), report["methods"][0]["scored"].get<int>());
  std::ifstream csv(out + "/scores.csv");
  int rows = -1;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, report["methods"][0]["scored"].get<int>() + report["methods"][1]["scored"].get<int>());

  // One page per category for the worst clip, linked from report.md, plus their index.
  const std::string md = *ReadFile(out + "/report.md");
  int pages = 0;
  for (const auto& [c, list] : report["methods"][0]["worst_clips"].items()) {
    ASSERT_EQ(list.size(), 1u) << c;
    ASSERT_TRUE(list[0].contains("page")) << c;
    const std::string page = list[0]["page"];
    EXPECT_TRUE(fs::exists(out + "/" + page)) << page;
    EXPECT_NE(md.find("](" + page + ")"), std::string::npos) << page;
    ++pages;
  }
  EXPECT_EQ(pages, static_cast<int>(categories.size()));
  const std::string index = *ReadFile(out + "/clips/index.html");
  EXPECT_NE(index.find("natmo-eval: worst clips per category"), std::string::npos);
  EXPECT_NE(md.find("| Method |"), std::string::npos);
}

}  // namespace
}  // namespace natmo
