// Issue 32's position bar on a converter that computes in double: 20 real CMU takes and 20
// real Bandai-Namco clips written as .glb by the tests' own glTF writer (scene_fixtures.h:
// the motion's local rotations and translations, rounded once to glTF's 32-bit floats, in
// meters) and read back by natmo's glTF reader give every joint's world position within
// 1e-4 of the source file's unit in every frame. The exporter round trip (Blender, assimp)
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

TEST(GltfPrecisionTest, RealClipsThroughADoublePrecisionWriterKeepTheirPositions) {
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
    auto src = LoadMotionFile(path);
    ASSERT_TRUE(src.ok()) << src.status().ToString();
    const double mpu = src->skeleton.meters_per_unit;
    const std::string glb = dir.Write(fs::path(path).stem().string() + ".glb",
                                      testing::WriteGltf({{"take", &*src}}, /*binary=*/true, mpu));
    auto read = LoadMotionFile(glb);
    ASSERT_TRUE(read.ok()) << path << ": " << read.status().ToString();
    ASSERT_EQ(read->num_frames, src->num_frames) << path;
    std::map<std::string, int> by_name;
    for (int j = 0; j < read->skeleton.num_joints(); ++j) by_name[read->skeleton.joints[j].name] = j;
    std::vector<Eigen::Vector3d> a, b;
    std::vector<Eigen::Quaterniond> ra, rb;
    double clip_error = 0;  // source units
    int compared = 0;
    for (int f = 0; f < src->num_frames; ++f) {
      ForwardKinematics(*src, f, &a, &ra);
      ForwardKinematics(*read, f, &b, &rb);
      for (int j = 0; j < src->skeleton.num_joints(); ++j) {
        const auto it = by_name.find(src->skeleton.joints[j].name);
        if (it == by_name.end()) continue;
        const Eigen::Vector3d got = b[it->second] * read->skeleton.meters_per_unit / mpu;
        clip_error = std::max(clip_error, (got - a[j]).norm());
        ++compared;
      }
    }
    EXPECT_GE(compared, src->num_frames * (src->skeleton.num_joints() - 2)) << path << ": joints lost on the way";
    EXPECT_LT(clip_error, 1e-4) << path << ": a joint is " << clip_error << " source units off";
    if (clip_error > worst) worst = clip_error, worst_clip = path;
  }
  std::cout << "40 clips through .glb: worst joint position error " << worst << " file units (" << worst_clip << ")\n";
}

}  // namespace
}  // namespace natmo
