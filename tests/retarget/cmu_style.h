// A CMU-style ASF skeleton and a walk on it, written by the tests (numbers of their own,
// not CMU's data): every CMU bone name, CMU's hierarchy, axis frames and dofs (elbows and
// knees hinges about their axis `rx`, wrists twisting, clavicles two dofs, bones without
// dofs), read through natmo's ASF/AMC reader like a real file. Deterministic for a seed.
#pragma once

#include <fmt/format.h>

#include <cmath>
#include <random>
#include <string>

#include "core/motion/asf_amc.h"
#include "core/motion/motion.h"

namespace natmo::testing {

struct CmuStyleBone {
  const char* name;
  const char* parent;
  double dir[3];
  double length;
  double axis[3];
  const char* dofs;  // "" for none
};

inline const std::vector<CmuStyleBone>& CmuStyleBones() {
  static const std::vector<CmuStyleBone> bones = [] {
    std::vector<CmuStyleBone> b = {
        {"lowerback", "root", {0, 1, 0}, 2.0, {0, 0, 0}, "rx ry rz"},
        {"upperback", "lowerback", {0.02, 1, -0.08}, 2.0, {0, 0, 0}, "rx ry rz"},
        {"thorax", "upperback", {0.03, 1, -0.07}, 2.0, {0, 0, 0}, "rx ry rz"},
        {"lowerneck", "thorax", {-0.08, 0.98, 0.18}, 1.5, {0, 0, 0}, "rx ry rz"},
        {"upperneck", "lowerneck", {0.1, 0.97, -0.2}, 1.5, {0, 0, 0}, "rx ry rz"},
        {"head", "upperneck", {0.05, 0.99, -0.1}, 1.6, {0, 0, 0}, "rx ry rz"},
    };
    for (const double s : {1.0, -1.0}) {
      const bool l = s > 0;
      b.push_back({l ? "lhipjoint" : "rhipjoint", "root", {s * 0.7, -0.65, 0.3}, 2.4, {0, 0, 0}, ""});
      b.push_back({l ? "lfemur" : "rfemur", l ? "lhipjoint" : "rhipjoint", {s * 0.34, -0.94, 0}, 7.2, {0, 0, s * 20}, "rx ry rz"});
      b.push_back({l ? "ltibia" : "rtibia", l ? "lfemur" : "rfemur", {s * 0.34, -0.94, 0}, 7.3, {0, 0, s * 20}, "rx"});
      b.push_back({l ? "lfoot" : "rfoot", l ? "ltibia" : "rtibia", {s * 0.08, -0.22, 0.97}, 2.2, {-90, 0, s * 20}, "rx rz"});
      b.push_back({l ? "ltoes" : "rtoes", l ? "lfoot" : "rfoot", {0, 0, 1}, 1.1, {-90, 0, s * 20}, "rx"});
      b.push_back({l ? "lclavicle" : "rclavicle", "thorax", {s * 0.97, 0.25, 0.02}, 3.0, {0, 0, 0}, "ry rz"});
      b.push_back({l ? "lhumerus" : "rhumerus", l ? "lclavicle" : "rclavicle", {s, 0, 0}, 5.0, {180, s * -30, s * -90}, "rx ry rz"});
      b.push_back({l ? "lradius" : "rradius", l ? "lhumerus" : "rhumerus", {s, 0, 0}, 3.3, {180, s * -30, s * -90}, "rx"});
      b.push_back({l ? "lwrist" : "rwrist", l ? "lradius" : "rradius", {s, 0, 0}, 1.6, {0, s * 90, s * 90}, "ry"});
      b.push_back({l ? "lhand" : "rhand", l ? "lwrist" : "rwrist", {s, 0, 0}, 0.6, {0, s * 90, s * 90}, "rx rz"});
      b.push_back({l ? "lfingers" : "rfingers", l ? "lhand" : "rhand", {s, 0, 0}, 0.5, {0, s * 90, s * 90}, "rx"});
      b.push_back({l ? "lthumb" : "rthumb", l ? "lwrist" : "rwrist", {s * 0.7, 0, 0.7}, 0.6, {-90, s * 45, 0}, "rx rz"});
    }
    return b;
  }();
  return bones;
}

inline std::string CmuStyleAsf() {
  std::string t =
      ":version 1.10\n:name VICON\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n:documentation\n  test skeleton\n"
      ":root\n   order TX TY TZ RX RY RZ\n   axis XYZ\n   position 0 0 0\n   orientation 0 0 0\n:bonedata\n";
  int id = 1;
  for (const auto& b : CmuStyleBones()) {
    const double norm = std::sqrt(b.dir[0] * b.dir[0] + b.dir[1] * b.dir[1] + b.dir[2] * b.dir[2]);
    t += fmt::format("  begin\n     id {}\n     name {}\n     direction {} {} {}\n     length {}\n     axis {} {} {}  XYZ\n",
                     id++, b.name, b.dir[0] / norm, b.dir[1] / norm, b.dir[2] / norm, b.length, b.axis[0], b.axis[1],
                     b.axis[2]);
    if (*b.dofs) t += fmt::format("    dof {}\n", b.dofs);
    t += "  end\n";
  }
  t += ":hierarchy\n  begin\n";
  for (const char* parent : {"root", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "lhipjoint", "lfemur",
                             "ltibia", "lfoot", "rhipjoint", "rfemur", "rtibia", "rfoot", "lclavicle", "lhumerus",
                             "lradius", "lwrist", "lhand", "rclavicle", "rhumerus", "rradius", "rwrist", "rhand"}) {
    std::string line;
    for (const auto& b : CmuStyleBones())
      if (std::string(b.parent) == parent) line += std::string(" ") + b.name;
    if (!line.empty()) t += std::string("    ") + parent + line + "\n";
  }
  t += "  end\n";
  return t;
}

// A walk at 120 Hz: legs and arms swing, knees and elbows flex one way (hinges), the rest
// sways; the root advances along +Z turning slowly. Amplitudes and phases vary by seed.
inline std::string CmuStyleWalkAmc(uint64_t seed, int frames) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const double tempo = 0.8 + 0.4 * u(g);
  std::string t = ":FULLY-SPECIFIED\n:DEGREES\n";
  std::vector<double> phase(64), amp(64);
  for (int i = 0; i < 64; ++i) {
    phase[i] = 2 * M_PI * u(g);
    amp[i] = 2 + 8 * u(g);
  }
  for (int f = 0; f < frames; ++f) {
    const double s = f / 120.0, w = 2 * M_PI * tempo * s;
    t += fmt::format("{}\nroot {:.6f} {:.6f} {:.6f} {:.6f} {:.6f} {:.6f}\n", f + 1, 2 * std::sin(0.3 * w), 17 + 0.3 * std::sin(2 * w),
                     25 * tempo * s, 3 * std::sin(w), 20 * std::sin(0.2 * w), 2 * std::sin(w + 1));
    int k = 0;
    for (const auto& b : CmuStyleBones()) {
      const std::string name = b.name, dofs = b.dofs;
      if (dofs.empty()) continue;
      const bool left = name[0] == 'l' && name != "lowerback" && name != "lowerneck";
      const double side = left ? 0 : M_PI;  // legs and arms alternate
      std::vector<double> v;
      const int n = static_cast<int>((dofs.size() + 1) / 3);
      for (int d = 0; d < n; ++d, ++k) v.push_back(amp[k % 64] * std::sin(w + phase[k % 64]) * 0.6);
      if (name == "lfemur" || name == "rfemur") v[0] = 25 * std::sin(w + side);
      if (name == "ltibia" || name == "rtibia") v[0] = 30 + 28 * std::sin(w + side + 1.2);
      if (name == "lhumerus" || name == "rhumerus") v[0] += 20 * std::sin(w + side + M_PI);
      if (name == "lradius" || name == "rradius") v[0] = 25 + 15 * std::sin(w + side);
      if (name == "lfoot" || name == "rfoot") v[0] = 15 * std::sin(w + side + 2);
      t += name;
      for (double x : v) t += fmt::format(" {:.6f}", x);
      t += "\n";
    }
  }
  return t;
}

inline Motion CmuStyleWalk(uint64_t seed, int frames) {
  auto sk = ParseAsf(CmuStyleAsf(), "cmu_style.asf");
  if (!sk.ok()) return {};
  auto m = ParseAmc(CmuStyleWalkAmc(seed, frames), "cmu_style.amc", *sk, 120.0);
  return m.ok() ? std::move(m).value() : Motion{};
}

}  // namespace natmo::testing
