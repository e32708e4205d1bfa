// Issue 32's position bar on converters that compute in double: 20 real CMU takes and 20
// real Bandai-Namco clips written as .glb (tinygltf path) and as Collada .dae (assimp path)
// by the tests' own writers (scene_fixtures.h: the motion's local rotations and
// translations, in meters; glTF rounds them once to its 32-bit floats, Collada is text) and
// read back give every joint's world position within 1e-4 of the source file's unit in
// every frame. The exporter round trip (Blender, assimp)
// misses that bar by their own single-precision arithmetic, not by the format or the reader.
// Needs ../shared/data; says SKIPPED otherwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/motion/motion_file.h"
#include "tests/motion/scene_fixtures.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

std::vector<std::string> FirstFiles(const std::string& dir, const std::string& ext, size_t n) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().extension() == ext) out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  // Spread over the set (every k-th file), not the first subject's takes only.
  std::vector<std::string> picked;
  const size_t step = std::max<size_t>(1, out.size() / n);
  for (size_t i = 0; i < out.size() && picked.size() < n; i += step) picked.push_back(out[i]);
  return picked;
}

// The largest world-position error of `path`'s joints after writing it with `write` (into
// `file`) and reading it back, in the source's units.
double RoundTripError(const TempDir& dir, const std::string& path, const std::string& ext) {
  auto src = LoadMotionFile(path);
  EXPECT_TRUE(src.ok()) << src.status().ToString();
  if (!src.ok()) return 1e9;
  const double mpu = src->skeleton.meters_per_unit;
  const std::string bytes = ext == ".glb" ? testing::WriteGltf({{"take", &*src}}, /*binary=*/true, mpu)
                                          : testing::WriteCollada(*src, mpu);
  const std::string file = dir.Write(fs::path(path).stem().string() + ext, bytes);
  auto read = LoadMotionFile(file);
  EXPECT_TRUE(read.ok()) << path << ": " << read.status().ToString();
  if (!read.ok()) return 1e9;
  EXPECT_EQ(read->num_frames, src->num_frames) << file;
  std::map<std::string, int> by_name;
  for (int j = 0; j < read->skeleton.num_joints(); ++j) by_name[read->skeleton.joints[j].name] = j;
  std::vector<Eigen::Vector3d> a, b;
  std::vector<Eigen::Quaterniond> ra, rb;
  double error = 0;
  int compared = 0;
  for (int f = 0; f < std::min(src->num_frames, read->num_frames); ++f) {
    ForwardKinematics(*src, f, &a, &ra);
    ForwardKinematics(*read, f, &b, &rb);
    for (int j = 0; j < src->skeleton.num_joints(); ++j) {
      const auto it = by_name.find(src->skeleton.joints[j].name);
      if (it == by_name.end()) continue;
      error = std::max(error, (b[it->second] * read->skeleton.meters_per_unit / mpu - a[j]).norm());
      ++compared;
    }
  }
  EXPECT_GE(compared, src->num_frames * (src->skeleton.num_joints() - 2)) << file << ": joints lost on the way";
  return error;
}

class ScenePrecisionTest : public ::testing::TestWithParam<std::string> {};

TEST_P(ScenePrecisionTest, RealClipsThroughADoublePrecisionWriterKeepTheirPositions) {
  NATMO_REQUIRE_SHARED_DATA("cmu");
  NATMO_REQUIRE_SHARED_DATA("bandai-namco/dataset-1/data");
  TempDir dir;
  std::vector<std::string> clips = FirstFiles(testing::SharedData("cmu"), ".amc", 20);
  const auto bn = FirstFiles(testing::SharedData("bandai-namco/dataset-1/data"), ".bvh", 20);
  clips.insert(clips.end(), bn.begin(), bn.end());
  ASSERT_EQ(clips.size(), 40u);
  double worst = 0;
  std::string worst_clip;
  for (const auto& path : clips) {
    const double error = RoundTripError(dir, path, GetParam());
    EXPECT_LT(error, 1e-4) << path << ": a joint is " << error << " source units off through " << GetParam();
    if (error > worst) worst = error, worst_clip = path;
  }
  std::cout << "40 clips through " << GetParam() << ": worst joint position error " << worst << " file units ("
            << worst_clip << ")\n";
}

INSTANTIATE_TEST_SUITE_P(Formats, ScenePrecisionTest, ::testing::Values(".glb", ".dae"),
                         [](const auto& format) { return format.param.substr(1); });

}  // namespace
}  // namespace natmo
