// Synthetic motion the tests write themselves: a CMU-named skeleton (so the cmu-bvh
// profile binds it) doing a periodic "walk" whose joints swing sinusoidally with
// per-clip phase, amplitude and tempo, plus small noise. Deterministic for a seed.
#pragma once

#include <cmath>
#include <random>
#include <string>

#include "core/motion/bvh.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "tests/test_util.h"

namespace natmo::testing {

// Root + 18 joints named as CMU names them, each a child of the root. `root` "hip" binds
// the cmu-bvh profile, "root" the cmu-asf one.
inline Skeleton CmuBvhSkeleton(const std::string& root = "hip") {
  Skeleton sk;
  sk.source_format = SourceFormat::kBvh;
  std::vector<std::string> names = {root};
  for (int c = 0; c < kNumCanonicalJoints; ++c) names.emplace_back(CanonicalJointName(c));
  for (auto& n : names) {
    if (n == "lmetatarsal") n = "lfoot";
    if (n == "rmetatarsal") n = "rfoot";
  }
  for (size_t i = 0; i < names.size(); ++i) {
    Joint j;
    j.name = names[i];
    j.parent = i == 0 ? -1 : 0;
    j.offset = Eigen::Vector3d(0, i == 0 ? 0 : 1, 0);
    if (i == 0)
      for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) j.channels.push_back({Channel::Kind::kTranslation, a});
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) j.channels.push_back({Channel::Kind::kRotation, a});
    if (i > 0) j.end_offset = Eigen::Vector3d(0, 1, 0);
    sk.joints.push_back(j);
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

// Writes `clips` synthetic BVH files into dir/name_i.bvh and returns the directory.
inline std::string WriteSyntheticClips(const TempDir& dir, const std::string& sub, int clips, int frames, uint64_t seed) {
  for (int i = 0; i < clips; ++i)
    dir.Write(sub + "/walk_" + std::to_string(i) + ".bvh", WriteBvh(SyntheticWalk(seed + i, frames + 7 * i)));
  return dir.File(sub);
}

}  // namespace natmo::testing
