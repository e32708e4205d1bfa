// Real clips through real exporters (issue 32's bar): 20 CMU takes and 20 Bandai-Namco
// clips, each written as BVH, converted by Blender 3.4 (its own BVH importer and FBX,
// Collada and glTF exporters, scripts/blender-convert.py) and by assimp's exporter (glb),
// then read back by natmo. Each conversion must give the same motion, world joint positions
// within 1e-3 of the body's size once the exporter's change of axes and units is taken out
// (one similarity transform per file), and the same score from the default model within
// 0.05. Not 1e-4 of a file unit: Blender's three files miss it alike (6.4e-4 of the body's
// size), so it is Blender's import and export arithmetic, not the formats or natmo's readers;
// assimp's glb is within 4e-7 of the body, and scene_precision_test holds natmo's glTF,
// Collada and FBX readers to 1e-4 of a unit on writers that keep the motion. Needs ../shared/data, `blender` and `assimp`; says SKIPPED otherwise.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/bvh.h"
#include "core/motion/motion_file.h"
#include "core/motion/resample.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

// A joint's name without the prefix every joint of its skeleton shares up to a '_' (the
// armature's name, which Blender's Collada exporter adds).
std::string Unprefixed(const Skeleton& sk, const std::string& name) {
  std::string prefix = sk.joints[0].name;
  for (const auto& j : sk.joints) {
    size_t k = 0;
    while (k < prefix.size() && k < j.name.size() && prefix[k] == j.name[k]) ++k;
    prefix.resize(k);
  }
  const size_t cut = prefix.rfind('_');
  return cut == std::string::npos ? name : name.substr(cut + 1);
}

struct Fit {
  double max_error = 0;  // source units
  double scale = 1;      // source units per read unit
  double body = 1;       // the body's size in frame 0 (its bounding box's diagonal), source units
  int joints = 0;
};

// World positions of the same-named joints over every frame, the read ones mapped onto the
// source's by the best similarity transform (Umeyama); the largest residual.
Fit CompareMotion(const Motion& src, const Motion& read) {
  Fit fit;
  std::map<std::string, int> by_name;
  for (int j = 0; j < read.skeleton.num_joints(); ++j) by_name[Unprefixed(read.skeleton, read.skeleton.joints[j].name)] = j;
  std::vector<std::pair<int, int>> pairs;
  for (int j = 0; j < src.skeleton.num_joints(); ++j) {
    const auto it = by_name.find(src.skeleton.joints[j].name);
    if (it != by_name.end()) pairs.emplace_back(j, it->second);
  }
  fit.joints = static_cast<int>(pairs.size());
  const int frames = std::min(src.num_frames, read.num_frames);
  Eigen::Matrix3Xd a(3, static_cast<Eigen::Index>(pairs.size()) * frames), b(3, a.cols());
  std::vector<Eigen::Vector3d> ps, pr;
  std::vector<Eigen::Quaterniond> ws, wr;
  Eigen::Index col = 0;
  for (int f = 0; f < frames; ++f) {
    ForwardKinematics(src, f, &ps, &ws);
    ForwardKinematics(read, f, &pr, &wr);
    for (const auto& [s, r] : pairs) {
      a.col(col) = ps[s];
      b.col(col++) = pr[r];
    }
  }
  const Eigen::Matrix4d t = Eigen::umeyama(b, a, true);
  if (!pairs.empty()) {
    const auto first = a.leftCols(static_cast<Eigen::Index>(pairs.size()));
    fit.body = (first.rowwise().maxCoeff() - first.rowwise().minCoeff()).norm();
  }
  fit.scale = t.block<3, 3>(0, 0).col(0).norm();
  for (Eigen::Index c = 0; c < a.cols(); ++c)
    fit.max_error = std::max(fit.max_error, (t.block<3, 3>(0, 0) * b.col(c) + t.block<3, 1>(0, 3) - a.col(c)).norm());
  return fit;
}

struct Source {
  std::string name;
  Motion motion;
  double meters_per_unit;
};

std::vector<Source> PickSources() {
  std::vector<Source> out;
  const auto take = [&](const std::string& dir, const std::string& ext, int count, int stride, double mpu) {
    std::vector<std::string> files;
    for (const auto& e : fs::recursive_directory_iterator(testing::SharedData(dir)))
      if (e.path().extension() == ext) files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    for (size_t i = 0; i < files.size() && static_cast<int>(out.size()) < count; i += stride) {
      auto loaded = LoadMotionFile(files[i]);
      ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
      // At 30 Hz (the rate natmo scores at) and at most 5 s: Blender's importer and
      // exporters are the slow part (8 s at the sources' 120 Hz took Blender 20 minutes for
      // the 40 clips), and neither length nor rate adds anything to the check.
      auto m = Resample(*loaded, 30.0);
      ASSERT_TRUE(m.ok()) << m.status().ToString();
      const int keep = std::min(m->num_frames, static_cast<int>(5 * m->frame_rate));
      m->num_frames = keep;
      m->rotations.resize(static_cast<size_t>(keep) * m->skeleton.num_joints());
      m->translations.resize(m->rotations.size());
      if (!m->frame_lines.empty()) m->frame_lines.resize(keep);
      out.push_back({fs::path(files[i]).stem().string(), std::move(m).value(), mpu});
    }
  };
  take("cmu", ".amc", 20, 3, 0);
  const size_t cmu = out.size();
  for (auto& s : out) s.meters_per_unit = s.motion.skeleton.meters_per_unit;
  take("bandai-namco/dataset-1/data", ".bvh", static_cast<int>(cmu) + 20, 8, 0.01);
  return out;
}

TEST(ExporterRoundTripTest, TwentyClipsOfEachSetThroughBlenderAndAssimpKeepTheirMotionAndScore) {
  NATMO_REQUIRE_SHARED_DATA("cmu");
  NATMO_REQUIRE_SHARED_DATA("bandai-namco/dataset-1/data");
  if (testing::RunCommand("command -v blender").exit_code != 0)
    GTEST_SKIP() << "SKIPPED: blender is not installed (Debian's blender package; scripts/install-deps installs it)";
  if (testing::RunCommand("command -v assimp").exit_code != 0)
    GTEST_SKIP() << "SKIPPED: the assimp command (Debian's assimp-utils) is not installed";
  const std::vector<Source> sources = PickSources();
  ASSERT_EQ(sources.size(), 40u);
  TempDir dir;
  fs::create_directories(dir.File("out"));
  std::string args;
  for (const auto& s : sources) {
    const std::string bvh = dir.Write("bvh/" + s.name + ".bvh", WriteBvh(s.motion));
    args += fmt::format(" {:.10g} {}", s.meters_per_unit, bvh);
    const auto r = testing::RunCommand("assimp export " + bvh + " " + dir.File("out/" + s.name + ".assimp.glb"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const auto blender = testing::RunCommand("blender -b --factory-startup -P " + std::string(NATMO_SOURCE_DIR) +
                                           "/scripts/blender-convert.py -- " + dir.File("out") + args);
  ASSERT_EQ(blender.exit_code, 0) << blender.output.substr(blender.output.size() > 4000 ? blender.output.size() - 4000 : 0);

  auto bundle = ReadBundleFile(natmo::testing::DefaultModelPath());
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  auto ensemble = BuildEnsemble(*bundle, "default");
  ASSERT_TRUE(ensemble.ok());
  double worst_position = 0, worst_relative = 0, worst_score = 0;
  std::map<std::string, double> worst_by_format, worst_relative_by_format;
  for (const auto& s : sources) {
    auto bvh = LoadMotionFile(dir.File("bvh/" + s.name + ".bvh"));
    ASSERT_TRUE(bvh.ok());
    auto reference = ScoreMotion(**ensemble, *bvh);
    ASSERT_TRUE(reference.ok()) << s.name << ": " << reference.status().ToString();
    for (const std::string ext : {"fbx", "dae", "glb", "assimp.glb"}) {
      const std::string path = dir.File("out/" + s.name + "." + ext);
      auto m = LoadMotionFile(path);
      ASSERT_TRUE(m.ok()) << m.status().ToString();
      EXPECT_EQ(m->num_frames, s.motion.num_frames) << path;
      const Fit fit = CompareMotion(s.motion, *m);
      // Blender's Collada drops a static root above the hips (Bandai-Namco's joint_Root).
      EXPECT_GE(fit.joints, s.motion.skeleton.num_joints() - (ext == "dae" ? 1 : 0)) << path << ": joints lost";
      // Relative to the body's size (see the top of the file; the largest errors are reported).
      const double error = fit.max_error / fit.scale;
      const double relative = fit.max_error / fit.body;
      EXPECT_LT(relative, 1e-3) << path << " (" << fit.max_error << " source units, body " << fit.body << "; "
                                << fit.scale << " source units per file unit)";
      worst_relative = std::max(worst_relative, relative);
      worst_relative_by_format[ext] = std::max(worst_relative_by_format[ext], relative);
      auto score = ScoreMotion(**ensemble, *m);
      ASSERT_TRUE(score.ok()) << path << ": " << score.status().ToString();
      const double d = std::abs(score->score - reference->score);
      EXPECT_LT(d, 0.05) << path << ": " << score->score << " vs the BVH's " << reference->score;
      worst_position = std::max(worst_position, error);
      worst_score = std::max(worst_score, d);
      worst_by_format[ext] = std::max(worst_by_format[ext], d);
    }
  }
  std::cout << "exporter round trip: 40 clips x 4 files; worst position error " << worst_position
            << " file units (" << worst_relative << " of the body's size); worst score change " << worst_score;
  for (const auto& [ext, d] : worst_by_format)
    std::cout << "; " << ext << " score " << d << ", position " << worst_relative_by_format[ext] << " of the body";
  std::cout << "\n";
}

}  // namespace
}  // namespace natmo
