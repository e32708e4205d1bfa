// Issue 32's position bar on converters that keep the motion: 20 real CMU takes and 20 real
// Bandai-Namco clips written by the tests' own writers (scene_fixtures.h: .glb, rounded once
// to glTF's 32-bit floats, read by tinygltf; Collada text with 17 digits and ASCII FBX 7.4
// with integer tick times, both read by assimp, which holds values as floats) and read back
// give every joint's world position within 1e-4 of the source file's unit in every frame,
// and the default model's score within 0.05. The exporter round trip (Blender) misses the
// position bar by Blender's own single-precision arithmetic, not by the formats or the
// readers. Needs ../shared/data; says SKIPPED otherwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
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

struct RoundTrip {
  double position = 1e9;  // the largest joint position error, source units
  double score = 1e9;     // |score change| with the default model
};

// `path` written as `ext` by the tests' writer, read back, and compared with the source.
RoundTrip RoundTripError(const TempDir& dir, const std::string& path, const std::string& ext, const Ensemble& model) {
  auto src = LoadMotionFile(path);
  EXPECT_TRUE(src.ok()) << src.status().ToString();
  if (!src.ok()) return {};
  // BVH states no unit: Bandai-Namco's are centimetres (../shared/data/README.md).
  const double mpu = src->skeleton.meters_per_unit > 0 ? src->skeleton.meters_per_unit : 0.01;
  src->skeleton.meters_per_unit = mpu;
  const std::string bytes = ext == ".glb"   ? testing::WriteGltf({{"take", &*src}}, /*binary=*/true, mpu)
                            : ext == ".dae" ? testing::WriteCollada(*src, mpu)
                                            : testing::WriteFbxAscii(*src);
  const std::string file = dir.Write(fs::path(path).stem().string() + ext, bytes);
  auto read = LoadMotionFile(file);
  EXPECT_TRUE(read.ok()) << path << ": " << read.status().ToString();
  if (!read.ok()) return {};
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
      const double d = (b[it->second] * read->skeleton.meters_per_unit / mpu - a[j]).norm();
      if (!(d <= error)) error = d;  // a NaN stays (std::max would drop it)
      ++compared;
    }
  }
  EXPECT_GE(compared, src->num_frames * (src->skeleton.num_joints() - 2)) << file << ": joints lost on the way";
  auto before = ScoreMotion(model, *src), after = ScoreMotion(model, *read);
  EXPECT_TRUE(before.ok() && after.ok()) << file;
  if (!before.ok() || !after.ok()) return {};
  return {error, std::abs(after->score - before->score)};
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
  auto model = LoadEnsembleFile(std::string(NATMO_SOURCE_DIR) + "/server/default_model/cmu-hmm-ensemble.natmo");
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  double worst = 0, worst_score = 0;
  std::string worst_clip;
  for (const auto& path : clips) {
    const RoundTrip r = RoundTripError(dir, path, GetParam(), **model);
    EXPECT_TRUE(r.position < 1e-4) << path << ": a joint is " << r.position << " source units off through " << GetParam();
    EXPECT_TRUE(r.score < 0.05) << path << ": the default model's score moved " << r.score << " through " << GetParam();
    if (r.position > worst) worst = r.position, worst_clip = path;
    worst_score = std::max(worst_score, r.score);
  }
  std::cout << "40 clips through " << GetParam() << ": worst joint position error " << worst << " file units ("
            << worst_clip << "), worst score change " << worst_score << "\n";
}

INSTANTIATE_TEST_SUITE_P(Formats, ScenePrecisionTest, ::testing::Values(".glb", ".dae", ".fbx"),
                         [](const auto& format) { return format.param.substr(1); });

}  // namespace
}  // namespace natmo
