// Issue 32's position bar on converters that keep the motion: 20 real CMU takes and 20 real
// Bandai-Namco clips written by the tests' own writers (scene_fixtures.h: .glb, rounded once
// to glTF's 32-bit floats, read by tinygltf; Collada text with 17 digits and ASCII FBX 7.4
// with integer tick times, both read by assimp, which holds values as floats) and read back
// give every joint's world position within 1e-4 of the source file's unit in every frame,
// and the default model's score within 0.05. The exporter round trip (Blender) misses the
// position bar by Blender's own single-precision arithmetic, not by the formats or the
// readers. The same clips as AMASS .npz (SMPL-H poses: another rig, so the canonical motion
// and the scores are what is compared). Needs ../shared/data; says SKIPPED otherwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "core/retarget/retarget.h"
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

// Under AddressSanitizer these real-clip round trips cost 90-150 s each (a third of the
// sanitizer stage's CI time): there 5 clips of each set run the same code on real data,
// and the Release stage runs all 20.
#if defined(__SANITIZE_ADDRESS__)
constexpr size_t kClipsPerSet = 5;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr size_t kClipsPerSet = 5;
#else
constexpr size_t kClipsPerSet = 20;
#endif
#else
constexpr size_t kClipsPerSet = 20;
#endif

// 20 CMU takes and 20 Bandai-Namco clips (spread over each set) and the default model.
class RealClipsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    NATMO_REQUIRE_SHARED_DATA("cmu");
    NATMO_REQUIRE_SHARED_DATA("bandai-namco/dataset-1/data");
    clips = FirstFiles(testing::SharedData("cmu"), ".amc", kClipsPerSet);
    const auto bn = FirstFiles(testing::SharedData("bandai-namco/dataset-1/data"), ".bvh", kClipsPerSet);
    clips.insert(clips.end(), bn.begin(), bn.end());
    ASSERT_EQ(clips.size(), 2 * kClipsPerSet);
    auto loaded = LoadEnsembleFile(natmo::testing::DefaultModelPath());
    ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
    model = *loaded;
  }
  TempDir dir;
  std::vector<std::string> clips;
  std::shared_ptr<const Ensemble> model;
};

class ScenePrecisionTest : public RealClipsTest, public ::testing::WithParamInterface<std::string> {};

TEST_P(ScenePrecisionTest, RealClipsThroughADoublePrecisionWriterKeepTheirPositions) {
  double worst = 0, worst_score = 0;
  std::string worst_clip;
  for (const auto& path : clips) {
    const RoundTrip r = RoundTripError(dir, path, GetParam(), *model);
    EXPECT_TRUE(r.position < 1e-4) << path << ": a joint is " << r.position << " source units off through " << GetParam();
    EXPECT_TRUE(r.score < 0.05) << path << ": the default model's score moved " << r.score << " through " << GetParam();
    if (r.position > worst) worst = r.position, worst_clip = path;
    worst_score = std::max(worst_score, r.score);
  }
  std::cout << clips.size() << " clips through " << GetParam() << ": worst joint position error " << worst << " file units ("
            << worst_clip << "), worst score change " << worst_score << "\n";
}

// AMASS .npz from real clips: the rig changes (SMPL-H's 52 joints on natmo's template), so
// what must survive is the motion on the canonical body. Each clip's canonical frames are
// put on the SMPL-H rig (Retargeter::ToRig), written as AMASS arrays (`poses` axis-angle
// float64, `trans` meters, the clip's rate), read back by natmo's .npz reader and mapped
// like any file (SMPL names, zero-pose T-pose, the hinge rolls from the clip). SMPL has
// one neck joint where CMU has two: those two are compared as their composite, and the
// members reading them are left out of CMU's score comparison.
TEST_F(RealClipsTest, AsSmplhNpzKeepTheirCanonicalMotionAndScores) {
  // The SMPL-H rig as natmo's reader builds it, and its retargeter from the zero pose.
  constexpr int kSmplh = 52;
  auto rest_clip = LoadMotionFile(
      testing::WriteAmassNpz(dir, "rest.npz", std::vector<double>(2 * kSmplh * 3, 0.0), kSmplh, {0, 0, 0, 0, 0, 0}, 120));
  ASSERT_TRUE(rest_clip.ok()) << rest_clip.status().ToString();
  const Skeleton& smplh = rest_clip->skeleton;
  auto smplh_rig = Retargeter::Create(smplh);
  ASSERT_TRUE(smplh_rig.ok()) << smplh_rig.status().ToString();
  ASSERT_TRUE(smplh_rig->all_present());

  double worst_position = 0, worst_angle = 0, worst_profile_angle = 0, worst_neck = 0, worst_root = 0, worst_member = 0, worst_verdict = 0;
  for (const auto& path : clips) {
    SCOPED_TRACE(path);
    auto src = LoadMotionFile(path);
    ASSERT_TRUE(src.ok()) << src.status().ToString();
    auto src_rig = Retargeter::Create(src->skeleton, {}, &*src);
    ASSERT_TRUE(src_rig.ok()) << src_rig.status().ToString();
    auto canonical = src_rig->Frames(*src);
    ASSERT_TRUE(canonical.ok()) << canonical.status().ToString();
    auto on_smplh = smplh_rig->ToRig(*canonical, smplh, src->frame_rate);
    ASSERT_TRUE(on_smplh.ok()) << on_smplh.status().ToString();
    std::vector<double> poses, trans;
    for (int f = 0; f < on_smplh->num_frames; ++f) {
      for (int j = 0; j < kSmplh; ++j) {
        const Eigen::AngleAxisd aa(on_smplh->rotation(f, j));
        const Eigen::Vector3d v = aa.angle() * aa.axis();
        poses.insert(poses.end(), {v.x(), v.y(), v.z()});
      }
      const Eigen::Vector3d t = on_smplh->translation(f, 0);
      trans.insert(trans.end(), {t.x(), t.y(), t.z()});
    }
    auto read = LoadMotionFile(
        testing::WriteAmassNpz(dir, fs::path(path).stem().string() + ".npz", poses, kSmplh, trans, src->frame_rate));
    ASSERT_TRUE(read.ok()) << read.status().ToString();
    ASSERT_EQ(read->num_frames, src->num_frames);
    // The file gives the rig's motion: every SMPL-H joint where ToRig put it (meters).
    std::vector<Eigen::Vector3d> p_written, p_read;
    std::vector<Eigen::Quaterniond> r_written, r_read;
    for (int f = 0; f < read->num_frames; ++f) {
      ForwardKinematics(*on_smplh, f, &p_written, &r_written);
      ForwardKinematics(*read, f, &p_read, &r_read);
      for (int j = 0; j < kSmplh; ++j) {
        const double d = (p_read[j] - p_written[j]).norm();
        if (!(d <= worst_position)) worst_position = d;
      }
    }
    auto read_rig = Retargeter::Create(read->skeleton, {}, &*read);
    ASSERT_TRUE(read_rig.ok()) << read_rig.status().ToString();
    EXPECT_EQ(read_rig->rest_source(), RestSource::kZeroPose) << read_rig->rest_detail();
    // Which canonical joints the source has as SMPL-H has them: CMU's two neck joints are
    // SMPL's one (shared), Bandai-Namco shares them as SMPL does.
    const bool neck_merged = src_rig->mapping().source(kLowerNeck) != src_rig->mapping().source(kUpperNeck);
    // A rig whose T-pose a profile gives (Bandai-Namco) keeps its upper arms' and thighs'
    // rolls as the profile has them; SMPL's zero pose has them turned to the clip's hinges
    // (retarget.h), a fraction of a degree away.
    const bool profile_rest = src_rig->rest_source() == RestSource::kProfile;
    for (int f = 0; f < read->num_frames; ++f) {
      const CanonicalFrame x = src_rig->Frame(*src, f), y = read_rig->Frame(*read, f);
      for (int c = 0; c < kNumCanonicalJoints; ++c) {
        if (neck_merged && (c == kLowerNeck || c == kUpperNeck)) continue;
        const double d = x.local[c].angularDistance(y.local[c]);
        double& worst = profile_rest ? worst_profile_angle : worst_angle;
        if (!(d <= worst)) worst = d;  // a NaN stays
      }
      if (neck_merged) {
        const double d = (x.local[kLowerNeck] * x.local[kUpperNeck]).angularDistance(y.local[kLowerNeck] * y.local[kUpperNeck]);
        if (!(d <= worst_neck)) worst_neck = d;
      }
      const double r = x.root_rotation.angularDistance(y.root_rotation) + (x.root_position - y.root_position).norm();
      if (!(r <= worst_root)) worst_root = r;
    }
    auto before = ScoreMotion(*model, *src), after = ScoreMotion(*model, *read);
    ASSERT_TRUE(before.ok() && after.ok());
    for (size_t i = 0; i < model->members().size(); ++i) {
      bool reads_neck = false;
      for (int c : FeatureGroups()[model->members()[i].group_id].joints) reads_neck |= c == kLowerNeck || c == kUpperNeck;
      if (neck_merged && reads_neck) continue;
      const double d = std::abs(after->sequence.members[i].normalized - before->sequence.members[i].normalized);
      EXPECT_LT(d, 0.05) << model->members()[i].name;
      if (!(d <= worst_member)) worst_member = d;
    }
    if (!neck_merged) {
      EXPECT_NEAR(after->score, before->score, 0.05);
      worst_verdict = std::max(worst_verdict, std::abs(after->score - before->score));
    }
  }
  EXPECT_LT(worst_position, 1e-4);
  EXPECT_LT(worst_angle, 1e-6);
  EXPECT_LT(worst_profile_angle, 0.5 * kDegToRad);
  EXPECT_LT(worst_neck, 1e-6);
  EXPECT_LT(worst_root, 1e-6);
  std::cout << clips.size() << " clips as SMPL-H .npz: worst joint position " << worst_position << " m; worst canonical joint "
            << worst_angle
            << " rad (rest pose from the zero pose), " << worst_profile_angle
            << " rad (from a profile: limb rolls from the hinges on SMPL), CMU neck composite " << worst_neck << " rad, root " << worst_root << " (rad + m); worst member score change " << worst_member
            << ", Bandai-Namco verdict " << worst_verdict << "\n";
}

INSTANTIATE_TEST_SUITE_P(Formats, ScenePrecisionTest, ::testing::Values(".glb", ".dae", ".fbx"),
                         [](const auto& format) { return format.param.substr(1); });

}  // namespace
}  // namespace natmo
