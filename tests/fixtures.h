// Synthetic motion the tests write themselves: a CMU-named skeleton (so the cmu-bvh
// profile binds it, and automatic mapping maps it by name) doing a periodic "walk" whose
// joints swing sinusoidally with per-clip phase, amplitude and tempo, plus small noise.
// Deterministic for a seed.
#pragma once

#include <cmath>
#include <random>
#include <string>

#include "core/common/rotation.h"
#include "core/motion/bvh.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "core/retarget/retarget.h"
#include "tests/test_util.h"

namespace natmo::testing {

// Root + 18 joints named as CMU names them, in the paper's hierarchy (spine up to the head,
// arms off the thorax, legs off the root) and an exact T-pose on the canonical axes (X left,
// Y up, Z forward): its canonical-body rotations are its joints' own. Legs 15 units long,
// so the units read from the body are the CMU ASF's (0.0564 m). `root` "hip" binds the
// cmu-bvh profile, "root" the cmu-asf one.
inline Skeleton CmuBvhSkeleton(const std::string& root = "hip") {
  Skeleton sk;
  sk.source_format = SourceFormat::kBvh;
  const auto add = [&](std::string name, int parent, Eigen::Vector3d offset) {
    Joint j;
    j.name = std::move(name);
    j.parent = parent;
    j.offset = offset;
    if (parent < 0)
      for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) j.channels.push_back({Channel::Kind::kTranslation, a});
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) j.channels.push_back({Channel::Kind::kRotation, a});
    sk.joints.push_back(j);
    return static_cast<int>(sk.joints.size()) - 1;
  };
  using V = Eigen::Vector3d;
  const int r = add(root, -1, V::Zero());
  int j = add("lowerback", r, V(0, 0.5, 0));
  j = add("upperback", j, V(0, 2, 0));
  const int thorax = add("thorax", j, V(0, 2, 0));
  j = add("lowerneck", thorax, V(0, 2, 0));
  j = add("upperneck", j, V(0, 1, 0));
  j = add("head", j, V(0, 1, 0));
  sk.joints[j].end_offset = V(0, 2, 0);
  for (const double side : {1.0, -1.0}) {
    const std::string s = side > 0 ? "l" : "r";
    j = add(s + "humerus", thorax, V(side * 1.5, 1.5, 0));
    j = add(s + "radius", j, V(side * 5, 0, 0));
    j = add(s + "wrist", j, V(side * 4.5, 0, 0));
    sk.joints[j].end_offset = V(side * 1.5, 0, 0);
  }
  for (const double side : {1.0, -1.0}) {
    const std::string s = side > 0 ? "l" : "r";
    j = add(s + "femur", r, V(side * 1.5, -0.5, 0));
    j = add(s + "tibia", j, V(0, -7.5, 0));
    j = add(s + "foot", j, V(0, -7.5, 0));
    sk.joints[j].end_offset = V(0, 0, 2.5);
  }
  return sk;
}

// `frames` frames at `rate` Hz. Units: the cmu-bvh profile's (0.0564 m per unit).
inline Motion SyntheticWalk(uint64_t seed, int frames, double rate = 30.0) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n01;
  const Skeleton sk = CmuBvhSkeleton();
  Motion m = MakeRestMotion(sk, rate, frames);
  const double tempo = 0.8 + 0.4 * u(g);  // strides per second
  const int nj = sk.num_joints();
  std::vector<Eigen::Vector3d> axis(nj), amp(nj);
  std::vector<double> phase(nj);
  for (int j = 1; j < nj; ++j) {
    // Draws in named statements: the order in which a call's arguments are evaluated is
    // unspecified (GCC right to left, clang left to right), and the clip must not depend
    // on the compiler. This order reproduces the clips GCC always drew.
    const double az = n01(g), ay = n01(g), ax = n01(g);
    axis[j] = Eigen::Vector3d(ax, ay, az).normalized();
    const double a2 = u(g), a1 = u(g), a0 = u(g);
    amp[j] = Eigen::Vector3d(0.2 + 0.3 * a0, 0.05 * a1, 0.05 * a2);
    phase[j] = 2 * M_PI * u(g);
  }
  double heading = 2 * M_PI * u(g);
  Eigen::Vector3d pos(0, 17, 0);
  for (int f = 0; f < frames; ++f) {
    const double t = f / rate;
    const double w = 2 * M_PI * tempo * t;
    for (int j = 1; j < nj; ++j) {
      const double a = amp[j][0] * std::sin(w + phase[j]) + amp[j][1] * std::sin(2 * w + phase[j]) + 0.003 * n01(g);
      m.rotation(f, j) = Eigen::Quaterniond(Eigen::AngleAxisd(a, axis[j]));
    }
    heading += 0.2 / rate * std::sin(0.3 * w);
    m.rotation(f, 0) = Eigen::Quaterniond(Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitY()));
    pos += m.rotation(f, 0) * Eigen::Vector3d(0, 0, 20.0 * tempo / rate);
    pos.y() = 17 + 0.3 * std::sin(2 * w);
    m.translation(f, 0) = pos;
  }
  return m;
}

// A test clip on the canonical body (automatic mapping; the clip must map).
inline std::vector<CanonicalFrame> CanonicalFramesOf(const Motion& m) {
  auto rig = Retargeter::Create(m.skeleton, {}, &m);
  if (!rig.ok()) return {};
  auto frames = rig->Frames(m);
  return frames.ok() ? std::move(frames).value() : std::vector<CanonicalFrame>{};
}

// White rotation jitter of `sigma_deg` per axis on one canonical joint (or every joint
// with joint = -1), the same for a seed: marker noise of a known size.
inline std::vector<CanonicalFrame> WithWhiteJitter(std::vector<CanonicalFrame> frames, double sigma_deg, uint64_t seed,
                                                   int joint = -1) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n01;
  for (auto& f : frames)
    for (size_t j = 0; j < f.local.size(); ++j) {
      if (joint >= 0 && static_cast<int>(j) != joint) continue;
      const Eigen::Vector3d v(n01(g), n01(g), n01(g));
      const double angle = v.norm() * sigma_deg * kDegToRad;
      f.local[j] = (f.local[j] * Eigen::Quaterniond(Eigen::AngleAxisd(angle, v.normalized()))).normalized();
    }
  return frames;
}

// Writes `clips` synthetic BVH files into dir/name_i.bvh and returns the directory.
inline std::string WriteSyntheticClips(const TempDir& dir, const std::string& sub, int clips, int frames, uint64_t seed) {
  for (int i = 0; i < clips; ++i)
    dir.Write(sub + "/walk_" + std::to_string(i) + ".bvh", WriteBvh(SyntheticWalk(seed + i, frames + 7 * i)));
  return dir.File(sub);
}

}  // namespace natmo::testing
