// The readers of keyframed and archive formats (glTF, FBX/Collada through assimp, AMASS
// .npz) on fixtures the tests write: glTF and .npz by tests/motion/scene_fixtures.h, and
// Collada and glb by assimp's own exporter (the `assimp` command, from a BVH natmo writes)
// where it is installed. Each read must give back the source motion: the same world joint
// positions, frame for frame.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iostream>

#include "core/common/file_util.h"
#include "core/motion/bvh.h"
#include "core/motion/motion_file.h"
#include "core/motion/reader.h"
#include "tests/fixtures.h"
#include "tests/motion/scene_fixtures.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

using testing::TempDir;

// Largest distance between the world positions of same-named joints, over all frames.
// `scale` multiplies the read motion's positions (file units to the source's).
double MaxPositionError(const Motion& source, const Motion& read, double scale = 1.0) {
  EXPECT_EQ(read.num_frames, source.num_frames);
  double worst = 0;
  std::vector<Eigen::Vector3d> ps, pr;
  std::vector<Eigen::Quaterniond> rs, rr;
  for (int f = 0; f < std::min(source.num_frames, read.num_frames); ++f) {
    ForwardKinematics(source, f, &ps, &rs);
    ForwardKinematics(read, f, &pr, &rr);
    int matched = 0;
    for (int j = 0; j < source.skeleton.num_joints(); ++j) {
      const int k = read.skeleton.FindJoint(source.skeleton.joints[j].name);
      if (k < 0) continue;
      ++matched;
      worst = std::max(worst, (ps[j] - scale * pr[k]).norm());
    }
    EXPECT_EQ(matched, source.skeleton.num_joints()) << "frame " << f << ": joints missing from the read skeleton";
  }
  return worst;
}

Result<Motion> Read(const std::string& format, const std::string& bytes, const std::string& name,
                    const ReadOptions& o = {}) {
  return ParseMotionBytes(format, bytes, o, name);
}

TEST(GltfReaderTest, TextAndBinaryFilesGiveBackTheSourceMotion) {
  const Motion walk = testing::SyntheticWalk(3, 45);
  for (bool binary : {false, true}) {
    const std::string bytes = testing::WriteGltf({{"walk", &walk}}, binary);
    auto m = Read("gltf", bytes, binary ? "walk.glb" : "walk.gltf");
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    EXPECT_EQ(m->num_frames, 45);
    EXPECT_DOUBLE_EQ(m->frame_rate, 30.0);  // from the keys' spacing
    EXPECT_DOUBLE_EQ(m->skeleton.meters_per_unit, 1.0);  // glTF's unit is the meter
    EXPECT_TRUE(m->Validate().ok());
    EXPECT_LT(MaxPositionError(walk, *m), 1e-4) << (binary ? "glb" : "gltf");
    // The end sites came along as joints (leaf segments).
    EXPECT_GE(m->skeleton.FindJoint("head_end"), 0);
  }
}

TEST(GltfReaderTest, AnimationsAreListedAndChosenByNameOrIndex) {
  const Motion walk = testing::SyntheticWalk(3, 45), other = testing::SyntheticWalk(9, 20);
  const std::string bytes = testing::WriteGltf({{"walk", &walk}, {"wave", &other}}, true);
  const MotionReader* reader = ReaderForFormat("glb");
  ASSERT_NE(reader, nullptr);
  auto list = reader->Animations(bytes, {}, "two.glb");
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].name, "walk");
  EXPECT_EQ((*list)[1].name, "wave");
  EXPECT_NEAR((*list)[0].duration_seconds, 44 / 30.0, 1e-6);
  EXPECT_EQ((*list)[1].keys, 20);
  EXPECT_DOUBLE_EQ((*list)[1].frame_rate, 30.0);
  ReadOptions o;
  for (const std::string choice : {"wave", "1"}) {
    o.animation = choice;
    auto m = Read("gltf", bytes, "two.glb", o);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    EXPECT_LT(MaxPositionError(other, *m), 1e-4) << choice;
  }
  o.animation = "";
  auto first = Read("gltf", bytes, "two.glb", o);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->num_frames, 45);
  o.animation = "run";
  auto missing = Read("gltf", bytes, "two.glb", o);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("two.glb"), std::string::npos) << missing.status().message();
  EXPECT_NE(missing.status().message().find("wave"), std::string::npos) << "the error lists what the file holds";
  // A sample rate of the caller's choosing: twice as many frames, the same motion at the keys.
  o.animation = "walk";
  o.sample_rate = 60;
  auto dense = Read("gltf", bytes, "two.glb", o);
  ASSERT_TRUE(dense.ok()) << dense.status().ToString();
  EXPECT_EQ(dense->num_frames, 89);
  EXPECT_DOUBLE_EQ(dense->frame_rate, 60.0);
}

TEST(GltfReaderTest, BadFilesAreClearErrorsNamingTheFile) {
  const Motion walk = testing::SyntheticWalk(3, 10);
  const auto doc = nlohmann::json::parse(testing::WriteGltf({{"walk", &walk}}, false));
  struct Case {
    std::string name;
    nlohmann::json doc;
    std::string expect;
  };
  std::vector<Case> cases;
  {
    auto d = doc;
    d.erase("animations");
    cases.push_back({"no animation", d, "animation"});
  }
  {
    auto d = doc;
    d["animations"][0]["samplers"][0]["output"] = 999;
    cases.push_back({"bad accessor", d, "accessor"});
  }
  {
    auto d = doc;
    d["animations"][0]["channels"][0]["target"]["node"] = 500;
    cases.push_back({"bad node", d, "node"});
  }
  {
    auto d = doc;
    d["buffers"][0]["uri"] = "walk.bin";  // external: a request's bytes cannot refer to files
    cases.push_back({"external buffer", d, "external buffer"});
  }
  {
    auto d = doc;
    d["buffers"][0]["uri"] = std::string(5000, 'a');  // a name no filesystem takes: found by fuzz_scene
    cases.push_back({"unusable buffer name", d, "external buffer"});
  }
  {
    auto d = doc;
    d["accessors"][1]["count"] = 100000;  // runs past its buffer
    cases.push_back({"short buffer", d, ""});
  }
  for (const auto& c : cases) {
    auto r = Read("gltf", c.doc.dump(), "bad.gltf");
    ASSERT_FALSE(r.ok()) << c.name << " read as a valid file";
    EXPECT_NE(r.status().message().find("bad.gltf"), std::string::npos) << c.name << ": " << r.status().message();
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << c.name << ": " << r.status().message();
  }
  auto empty = Read("gltf", "", "empty.glb");
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("empty.glb"), std::string::npos);
}

TEST(GltfReaderTest, ExternalBuffersAreReadOnlyBesideAFileOnDisk) {
  const Motion walk = testing::SyntheticWalk(3, 12);
  auto doc = nlohmann::json::parse(testing::WriteGltf({{"walk", &walk}}, false));
  // The data: URI's bytes moved into walk.bin beside walk.gltf.
  const std::string uri = doc["buffers"][0]["uri"];
  TempDir dir;
  dir.Write("walk.bin", testing::FromBase64(uri.substr(uri.find(',') + 1)));
  doc["buffers"][0]["uri"] = "walk.bin";
  const std::string path = dir.Write("walk.gltf", doc.dump());
  auto from_disk = LoadMotionFile(path);
  ASSERT_TRUE(from_disk.ok()) << from_disk.status().ToString();
  EXPECT_LT(MaxPositionError(walk, *from_disk), 1e-4);
  // A buffer outside the file's directory is refused, even on disk.
  doc["buffers"][0]["uri"] = "../walk.bin";
  auto outside = LoadMotionFile(dir.Write("sub/walk.gltf", doc.dump()));
  ASSERT_FALSE(outside.ok());
  EXPECT_NE(outside.status().message().find("external buffer"), std::string::npos) << outside.status().message();
  // A name the filesystem refuses (over NAME_MAX) is an error naming the file, not an exception.
  doc["buffers"][0]["uri"] = std::string(300, 'b') + ".bin";
  auto unusable = LoadMotionFile(dir.Write("long.gltf", doc.dump()));
  ASSERT_FALSE(unusable.ok());
  EXPECT_NE(unusable.status().message().find("long.gltf"), std::string::npos) << unusable.status().message();
}

// Axis-angle poses for `joints` joints over `frames` frames, deterministic.
std::vector<double> SomePoses(int frames, int joints) {
  std::vector<double> p(static_cast<size_t>(frames) * joints * 3);
  for (size_t i = 0; i < p.size(); ++i) p[i] = 0.4 * std::sin(0.37 * static_cast<double>(i) + 0.1 * (i % 7));
  return p;
}

TEST(NpzReaderTest, SmplFamiliesReadTheirJointsRotationsAndTranslation) {
  TempDir dir;
  for (const auto& [joints, model] : std::vector<std::pair<int, std::string>>{{24, "smpl"}, {52, "smplh"}, {55, "smplx"}}) {
    const int frames = 25;
    const auto poses = SomePoses(frames, joints);
    std::vector<double> trans;
    for (int f = 0; f < frames; ++f) trans.insert(trans.end(), {0.01 * f, 0.9, -0.02 * f});
    const std::string path = testing::WriteAmassNpz(dir, model + ".npz", poses, joints, trans, 120.0,
                                                    joints == 55 ? "mocap_frame_rate" : "mocap_framerate");
    auto m = LoadMotionFile(path);
    ASSERT_TRUE(m.ok()) << model << ": " << m.status().ToString();
    EXPECT_EQ(m->skeleton.num_joints(), joints) << model;
    EXPECT_EQ(m->skeleton.name, model + " (female)");
    EXPECT_EQ(m->num_frames, frames);
    EXPECT_DOUBLE_EQ(m->frame_rate, 120.0);
    EXPECT_EQ(m->skeleton.joints[0].name, "pelvis");
    EXPECT_EQ(m->skeleton.joints[m->skeleton.FindJoint("left_knee")].parent, m->skeleton.FindJoint("left_hip"));
    for (int f : {0, 7, 24})
      for (int j : {0, 4, 21, joints - 1}) {
        const double* v = &poses[(static_cast<size_t>(f) * joints + j) * 3];
        const Eigen::Vector3d aa(v[0], v[1], v[2]);
        const Eigen::Quaterniond want(Eigen::AngleAxisd(aa.norm(), aa.normalized()));
        EXPECT_LT(want.angularDistance(m->rotation(f, j)), 1e-12) << model << " frame " << f << " joint " << j;
      }
    EXPECT_LT((m->translation(24, 0) - Eigen::Vector3d(0.24, 0.9, -0.48)).norm(), 1e-12);
    EXPECT_TRUE(m->Validate().ok());
  }
}

TEST(NpzReaderTest, NpyArraysAreReadStrictly) {
  TempDir dir;
  const int frames = 4, joints = 24;
  const auto poses = SomePoses(frames, joints);
  const std::vector<double> trans(frames * 3, 0.5);
  const auto rate = testing::NpyDoubles({}, {30.0});
  const auto with_poses = [&](const std::string& name, const std::string& poses_npy) {
    return testing::WriteNpz(dir, name, {{"poses", poses_npy}, {"trans", testing::NpyDoubles({frames, 3}, trans)}, {"mocap_framerate", rate}});
  };
  auto plain = LoadMotionFile(with_poses("plain.npz", testing::NpyDoubles({frames, joints * 3}, poses)));
  ASSERT_TRUE(plain.ok()) << plain.status().ToString();
  // Big-endian doubles, float32 and Fortran order read as the same values.
  {
    std::string be;
    for (double v : poses) {
      char b[8];
      std::memcpy(b, &v, 8);
      for (int i = 7; i >= 0; --i) be += b[i];
    }
    std::string f4;
    for (double v : poses) {
      const float x = static_cast<float>(v);
      f4.append(reinterpret_cast<const char*>(&x), 4);
    }
    std::vector<double> fortran(poses.size());
    for (int r = 0; r < frames; ++r)
      for (int c = 0; c < joints * 3; ++c) fortran[static_cast<size_t>(c) * frames + r] = poses[static_cast<size_t>(r) * joints * 3 + c];
    const std::vector<std::pair<std::string, std::string>> variants = {
        {">f8", testing::Npy(">f8", {frames, joints * 3}, be)},
        {"<f4", testing::Npy("<f4", {frames, joints * 3}, f4)},
        {"fortran", testing::Npy("<f8", {frames, joints * 3},
                                 std::string(reinterpret_cast<const char*>(fortran.data()), fortran.size() * 8), true)}};
    for (const auto& [name, npy] : variants) {
      auto m = LoadMotionFile(with_poses(name + ".npz", npy));
      ASSERT_TRUE(m.ok()) << name << ": " << m.status().ToString();
      const double tol = name == "<f4" ? 1e-6 : 1e-15;
      for (size_t i = 0; i < m->rotations.size(); ++i)
        EXPECT_LT(m->rotations[i].angularDistance(plain->rotations[i]), tol) << name << " " << i;
    }
  }
  struct Bad {
    std::string name, npy, expect;
  };
  const std::string data(poses.size() * 8, '\0');
  const std::vector<Bad> bad = {
      {"int dtype", testing::Npy("<i8", {frames, joints * 3}, data), "poses"},
      {"object dtype", testing::Npy("|O", {frames, joints * 3}, data), "poses"},
      {"short data", testing::Npy("<f8", {frames, joints * 3}, data.substr(0, 100)), "poses"},
      {"wrong joints", testing::NpyDoubles({frames, 30}, std::vector<double>(frames * 30, 0)), "10 joints"},
      {"1-D", testing::NpyDoubles({size_t(frames) * joints * 3}, poses), "poses must be"},
      {"bad magic", "\x93NUMPX" + testing::NpyDoubles({frames, joints * 3}, poses).substr(6), "poses"},
  };
  for (const auto& b : bad) {
    auto r = LoadMotionFile(with_poses("bad.npz", b.npy));
    ASSERT_FALSE(r.ok()) << b.name;
    EXPECT_NE(r.status().message().find("bad.npz"), std::string::npos) << b.name << ": " << r.status().message();
    EXPECT_NE(r.status().message().find(b.expect), std::string::npos) << b.name << ": " << r.status().message();
  }
  auto no_trans = LoadMotionFile(testing::WriteNpz(dir, "notrans.npz", {{"poses", testing::NpyDoubles({frames, joints * 3}, poses)}}));
  ASSERT_FALSE(no_trans.ok());
  EXPECT_NE(no_trans.status().message().find("trans"), std::string::npos);
  // Longer than the caller allows: refused before the arrays are inflated.
  ReadOptions o;
  o.max_seconds = 0.05;  // 1.5 frames at 30 Hz
  const std::string bytes = *ReadFile(dir.File("plain.npz"), 1 << 20);
  auto too_long = ParseMotionBytes("npz", bytes, o, "long.npz");
  ASSERT_FALSE(too_long.ok());
  EXPECT_EQ(too_long.status().code(), StatusCode::kResourceExhausted) << too_long.status().ToString();
}

// assimp's exporter, run as a user would: BVH (natmo's writer) to glb. (Its Collada export
// of a BVH is not readable by assimp 5.2 itself, "Unable to resolve library reference
// 'hip_matrix-input'", so Collada fixtures come from Blender: tests/motion/blender_*.)
TEST(AssimpExportTest, GlbFromAssimpReadsBackTheBvh) {
  if (testing::RunCommand("command -v assimp").exit_code != 0)
    GTEST_SKIP() << "SKIPPED: the assimp command (Debian's assimp-utils) is not installed";
  TempDir dir;
  const Motion walk = testing::SyntheticWalk(5, 40);
  const std::string bvh = dir.Write("walk.bvh", WriteBvh(walk));
  for (const std::string ext : {"glb"}) {
    const std::string out = dir.File("walk." + ext);
    const auto r = testing::RunCommand("assimp export " + bvh + " " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    auto m = LoadMotionFile(out);
    ASSERT_TRUE(m.ok()) << ext << ": " << m.status().ToString();
    EXPECT_LT(MaxPositionError(walk, *m), 1e-4) << ext;
  }
}

// Every byte-level damage a file can take in transit or on disk: cut at each 1/20th of its
// length, single bytes flipped at 40 places. Each read is an error naming the file or a
// valid motion; never a crash or a hang (the fuzzers push further, scripts/fuzz).
void ExpectDamageIsHandled(const std::string& format, const std::string& bytes, const std::string& name) {
  int errors = 0;
  const auto check = [&](const std::string& damaged, const std::string& what) {
    auto r = Read(format, damaged, name);
    if (r.ok()) {
      EXPECT_TRUE(r->Validate().ok()) << what;
    } else {
      ++errors;
      EXPECT_NE(r.status().message().find(name), std::string::npos) << what << ": " << r.status().message();
    }
  };
  for (int k = 0; k < 20; ++k) check(bytes.substr(0, bytes.size() * k / 20), name + " cut at " + std::to_string(k) + "/20");
  for (int k = 0; k < 40; ++k) {
    std::string flipped = bytes;
    const size_t at = (bytes.size() * (2 * k + 1)) / 80;
    flipped[at] = static_cast<char>(flipped[at] ^ (0x5A + k));
    check(flipped, name + " flipped at " + std::to_string(at));
  }
  EXPECT_GE(errors, 19) << name << ": every cut but the full file is an error";
}

TEST(SceneReaderDamageTest, TruncatedAndCorruptedFilesAreErrorsNotCrashes) {
  const Motion walk = testing::SyntheticWalk(2, 20);
  ExpectDamageIsHandled("gltf", testing::WriteGltf({{"walk", &walk}}, false), "walk.gltf");
  ExpectDamageIsHandled("gltf", testing::WriteGltf({{"walk", &walk}}, true), "walk.glb");
  TempDir dir;
  const std::vector<double> trans(20 * 3, 0.5);
  const std::string npz = testing::WriteAmassNpz(dir, "a.npz", SomePoses(20, 52), 52, trans, 60);
  ExpectDamageIsHandled("npz", *ReadFile(npz, 1 << 24), "a.npz");
  if (testing::RunCommand("command -v assimp").exit_code == 0) {
    // assimp's Collada of a BVH (unreadable whole, see above, but its damage must still be
    // handled: a flipped digit in a <p> list once sent assimp's parser into a 160 s
    // allocation loop) and its glb.
    const std::string bvh = dir.Write("walk.bvh", WriteBvh(walk));
    for (const std::string ext : {"dae", "glb"}) {
      ASSERT_EQ(testing::RunCommand("assimp export " + bvh + " " + dir.File("walk." + ext)).exit_code, 0);
      ExpectDamageIsHandled(ext == "dae" ? "dae" : "gltf", *ReadFile(dir.File("walk." + ext), 1 << 24), "walk." + ext);
    }
  } else {
    std::cout << "SKIPPED part: the assimp command is not installed (damage to assimp-written files)\n";
  }
  for (const std::string rel : {"real-world/collada/pab_walk_fbxcollada.dae", "real-world/gltf/cesium_rigged_figure.glb"}) {
    if (!testing::HaveSharedData(rel)) {
      std::cout << "SKIPPED part: shared data " << testing::SharedData(rel) << " is absent\n";
      continue;
    }
    ExpectDamageIsHandled(rel.find(".dae") != std::string::npos ? "dae" : "gltf",
                          *ReadFile(testing::SharedData(rel), 1 << 26), std::filesystem::path(rel).filename());
  }
  for (const std::string rel : {"real-world/fbx/pab_walk_mobu2015.fbx", "real-world/fbx/ufbx_barbarian_blender293.fbx"}) {
    if (!testing::HaveSharedData(rel)) {
      std::cout << "SKIPPED part: shared data " << testing::SharedData(rel) << " is absent (FBX damage)\n";
      continue;
    }
    ExpectDamageIsHandled("fbx", *ReadFile(testing::SharedData(rel), 1 << 26), std::filesystem::path(rel).filename());
  }
}

}  // namespace
}  // namespace natmo
