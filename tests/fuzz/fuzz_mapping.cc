// libFuzzer target for the joint mapping and the retargeting stage: random names (from the
// conventions' words, with sides, prefixes, separators and garbage), shuffled hierarchies,
// degenerate rest poses (zero, parallel and huge offsets) and motion. Whatever maps must
// retarget every frame to finite unit rotations, with each canonical joint on a distinct
// skeleton joint; whatever does not must be a clear error, never a crash or a hang.
// Input: byte 0 even = the rest is BVH text (seeds: the foreign rigs); odd = a skeleton
// built from the bytes.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "core/eval/foreign_rig.h"
#include "core/motion/bvh.h"
#include "core/retarget/retarget.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/retarget/cmu_style.h"

namespace {

using natmo::fuzz::Require;

class Bytes {
 public:
  Bytes(const uint8_t* d, size_t n) : d_(d), n_(n) {}
  uint8_t Next() { return i_ < n_ ? d_[i_++] : 0; }
  bool done() const { return i_ >= n_; }

 private:
  const uint8_t* d_;
  size_t n_, i_ = 0;
};

const char* const kWords[] = {"Hips", "pelvis", "root", "Spine", "spine_01", "Chest", "UpperChest", "Neck", "neck_01",
                              "Head", "Shoulder", "clavicle", "Arm", "UpperArm", "upperarm", "ForeArm", "lowerarm",
                              "elbow", "Hand", "wrist", "UpLeg", "thigh", "Leg", "calf", "knee", "Foot", "ankle",
                              "ToeBase", "ball", "Index1", "Thumb1", "twist", "ik_foot", "End", "L5", "T8", "femur",
                              "tibia", "humerus", "radius", "lowerback", "thorax", "", "x", "bassin", "tête"};
const char* const kAffixes[] = {"", "Left", "Right", "_l", "_r", ".L", ".R", "left_", "right_", "mixamorig:", "Bip01_",
                                "DEF-", "l", "r", "|"};

natmo::Motion FromBytes(Bytes* b) {
  natmo::Skeleton sk;
  sk.source_format = natmo::SourceFormat::kBvh;
  const int n = 1 + b->Next() % 48;
  std::set<std::string> names;
  for (int j = 0; j < n; ++j) {
    natmo::Joint jt;
    jt.parent = j == 0 ? -1 : b->Next() % j;
    std::string name = std::string(kAffixes[b->Next() % std::size(kAffixes)]) + kWords[b->Next() % std::size(kWords)] +
                       kAffixes[b->Next() % std::size(kAffixes)];
    if (name.empty() || names.count(name)) name += "_" + std::to_string(j);
    names.insert(name);
    jt.name = name;
    // Offsets: zero, along an axis, or anywhere, from tiny to huge.
    const uint8_t kind = b->Next() % 4;
    const double scale = std::pow(10.0, static_cast<int>(b->Next() % 9) - 4);
    for (int a = 0; a < 3; ++a) jt.offset[a] = kind == 0 ? 0.0 : kind == 1 ? (a == j % 3 ? scale : 0.0) : scale * (b->Next() - 128) / 64.0;
    if (b->Next() % 3 == 0) jt.end_offset = jt.offset * 0.5;
    for (natmo::Axis a : {natmo::Axis::kZ, natmo::Axis::kX, natmo::Axis::kY})
      jt.channels.push_back({natmo::Channel::Kind::kRotation, a});
    sk.joints.push_back(jt);
  }
  const int frames = 2 + b->Next() % 12;
  natmo::Motion m = natmo::MakeRestMotion(sk, 30.0, frames);
  for (int f = 0; f < frames; ++f)
    for (int j = 0; j < n; ++j)
      m.rotation(f, j) = Eigen::Quaterniond(Eigen::AngleAxisd((b->Next() - 128) / 40.0,
                                                              Eigen::Vector3d(b->Next() - 127.5, b->Next() - 127.5, b->Next() - 127.5).normalized()));
  if (b->Next() % 4 == 0) m.nonfinite.push_back({frames - 1, n - 1, 0});
  return m;
}

void Check(const natmo::Motion& m) {
  auto rig = natmo::Retargeter::Create(m.skeleton, {}, &m);
  if (!rig.ok()) {
    Require(!rig.status().message().empty(), "a refused skeleton got no message");
    return;
  }
  std::set<int> used;
  for (int c = 0; c < natmo::kNumCanonicalJoints; ++c) {
    const auto& a = rig->mapping().joints[c];
    Require(a.joint < m.skeleton.num_joints(), "a canonical joint maps past the skeleton");
    if (a.joint >= 0 && a.rule != natmo::MappingRule::kShared)
      Require(used.insert(a.joint).second, "one joint plays two canonical roles");
  }
  Require(std::isfinite(rig->meters_per_unit()) && rig->meters_per_unit() > 0, "units are not a positive number");
  std::vector<std::string> warnings;
  auto frames = rig->Frames(m, &warnings);
  if (!frames.ok()) return;  // a NaN that reaches the body
  for (const auto& f : *frames) {
    Require(f.root_position.allFinite() && f.root_rotation.coeffs().allFinite(), "a non-finite root");
    for (const auto& q : f.local) Require(q.coeffs().allFinite() && std::abs(q.norm() - 1) < 1e-6, "a non-unit rotation");
  }
}

void WriteSeeds(const std::string& dir) {
  const natmo::Motion walk = natmo::testing::CmuStyleWalk(3, 12);
  int k = 0;
  for (natmo::ForeignRig rig : natmo::kForeignRigs) {
    auto r = natmo::ReexpressOnRig(walk, rig);
    Require(r.ok(), "seed rig");
    std::ofstream(dir + "/rig" + std::to_string(k++) + ".bin", std::ios::binary) << '\0' << natmo::WriteBvh(r->motion);
  }
  std::ofstream(dir + "/synthetic.bin", std::ios::binary) << '\0' << natmo::WriteBvh(natmo::testing::SyntheticWalk(1, 6));
  std::string random(200, '\1');
  for (size_t i = 0; i < random.size(); ++i) random[i] = static_cast<char>((i * 37 + 11) % 251);
  random[0] = '\1';
  std::ofstream(dir + "/built.bin", std::ios::binary) << random;
  std::fprintf(stderr, "fuzz_mapping: wrote seeds to %s\n", dir.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  natmo::fuzz::WriteSeedsIfAsked(WriteSeeds);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  if (data[0] % 2 == 0) {
    auto m = natmo::ParseBvh(std::string_view(reinterpret_cast<const char*>(data) + 1, size - 1), "fuzz.bvh");
    if (m.ok() && m->num_frames <= 200) Check(*m);
    return 0;
  }
  Bytes b(data + 1, size - 1);
  Check(FromBytes(&b));
  return 0;
}
