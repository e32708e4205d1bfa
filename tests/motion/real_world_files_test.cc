// Issue 32's bar on real third-party files: every file in ../shared/data/real-world/ (as
// MotionBuilder, Blender, COLLADA2GLTF and the FBX Collada exporter wrote them; its
// SOURCES.tsv says what each is) is read, its skeleton mapped onto the canonical body and
// scored by the embedded default model without refusal, and `natmo inspect --json` lists
// its animations and joint mapping. SKIPPED without the shared data.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/motion_file.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;

TEST(RealWorldFilesTest, EveryThirdPartyFileIsReadMappedScoredAndInspected) {
  NATMO_REQUIRE_SHARED_DATA("real-world/SOURCES.tsv");
  auto bundle = ReadBundleFile(natmo::testing::DefaultModelPath());
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  auto ensemble = BuildEnsemble(*bundle, "default");
  ASSERT_TRUE(ensemble.ok());
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(testing::SharedData("real-world")))
    if (e.is_regular_file() && e.path().extension() != ".tsv" && e.path().extension() != ".md") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 7u);
  for (const auto& path : files) {
    SCOPED_TRACE(path);
    auto motion = LoadMotionFile(path);
    ASSERT_TRUE(motion.ok()) << motion.status().ToString();
    EXPECT_GT(motion->num_frames, 1);
    auto score = ScoreMotion(**ensemble, *motion);
    ASSERT_TRUE(score.ok()) << score.status().ToString();
    EXPECT_TRUE(std::isfinite(score->score));
    EXPECT_GT(score->sequence.frames, 1);
    const bool scene = fs::path(path).extension() != ".bvh";
    if (scene) {
      auto animations = ListAnimations(path);
      ASSERT_TRUE(animations.ok()) << animations.status().ToString();
      EXPECT_FALSE(animations->empty());
    }
    const auto inspect = testing::RunCommand(std::string(NATMO_BINARY_DIR) + "/client/natmo inspect --json '" + path + "'");
    ASSERT_EQ(inspect.exit_code, 0) << inspect.output;
    const auto j = nlohmann::json::parse(inspect.output.substr(inspect.output.find('[')));
    ASSERT_EQ(j.size(), 1u);
    EXPECT_EQ(j[0]["mapping"].size(), 18u) << "every canonical joint mapped or shared";
    if (scene) {
      EXPECT_FALSE(j[0]["animations"].empty());
    }
    std::cout << fs::path(path).filename().string() << ": " << motion->num_frames << " frames, "
              << j[0]["skeleton"].dump() << ", score " << score->score << "\n";
  }
}

}  // namespace
}  // namespace natmo
