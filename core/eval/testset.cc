#include "core/eval/testset.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/features/groups.h"
#include "core/motion/resample.h"
#include "core/motion/transition.h"

namespace natmo {
namespace {

constexpr double kDeg = M_PI / 180.0;

class Random {
 public:
  explicit Random(uint64_t seed) : g_(seed) {}
  double U(double a, double b) { return a + (b - a) * static_cast<double>(g_() >> 11) * 0x1.0p-53; }
  int I(int a, int b) { return a + static_cast<int>(U(0, 1) * (b - a + 1)) % (b - a + 1); }
  Eigen::Vector3d Axis() {
    Eigen::Vector3d v(U(-1, 1), U(-1, 1), U(-1, 1));
    return v.norm() < 1e-6 ? Eigen::Vector3d::UnitX() : v.normalized();
  }

 private:
  std::mt19937_64 g_;
};

std::vector<int> Present(const ProfileMatch& m, std::vector<int> canonical) {
  std::vector<int> out;
  for (int c : canonical)
    if (m.present(c)) out.push_back(c);
  return out;
}

const std::vector<std::vector<int>>& Limbs() {
  static const std::vector<std::vector<int>> limbs = {{kLHumerus, kLRadius, kLWrist}, {kRHumerus, kRRadius, kRWrist},
                                                      {kLFemur, kLTibia, kLMetatarsal}, {kRFemur, kRTibia, kRMetatarsal},
                                                      {kHead, kUpperNeck, kLowerNeck}};
  return limbs;
}

void Rotate(Motion* m, int frame, int joint, const Eigen::Quaterniond& r) {
  m->rotation(frame, joint) = (m->rotation(frame, joint) * r).normalized();
}

// Rotation of canonical joint c relative to the profile's reference, in the joint's frame.
Eigen::Quaterniond Relative(const Motion& m, const ProfileMatch& match, int f, int c) {
  return match.reference[c].conjugate() * m.rotation(f, match.joints[c]);
}

std::string Join(const std::vector<int>& joints) {
  std::string s;
  for (int c : joints) {
    if (!s.empty()) s += '+';
    s += CanonicalJointName(c);
  }
  return s;
}

Motion Edited(const Motion& m, const ProfileMatch& match, Random* r, std::string* params) {
  Motion out = m;
  auto limb = Present(match, Limbs()[r->I(0, static_cast<int>(Limbs().size()) - 1)]);
  const int n = m.num_frames;
  const int len = std::min(n, static_cast<int>(m.frame_rate * r->U(0.8, 2.0)));
  const int start = r->I(0, std::max(0, n - len));
  const double amp = r->U(25, 45) * kDeg;
  const Eigen::Vector3d axis = r->Axis();
  const int joints_moved = r->I(1, static_cast<int>(limb.size()));
  for (int f = start; f < start + len; ++f) {
    const double env = 0.5 - 0.5 * std::cos(2 * M_PI * (f - start) / std::max(1, len - 1));
    for (int k = 0; k < joints_moved; ++k)
      Rotate(&out, f, match.joints[limb[k]], Eigen::Quaterniond(Eigen::AngleAxisd(amp * env * (k == 0 ? 1.0 : 0.6), axis)));
  }
  limb.resize(joints_moved);
  *params = fmt::format("joints={};start={};frames={};amplitude_deg={:.1f}", Join(limb), start, len, amp / kDeg);
  return out;
}

// Largest rotation change of any joint in any frame between a clip and its copy, in degrees.
double MaxChangeDeg(const Motion& a, const Motion& b) {
  double worst = 0.0;
  for (size_t i = 0; i < a.rotations.size(); ++i) worst = std::max(worst, a.rotations[i].angularDistance(b.rotations[i]));
  return worst / kDeg;
}

// A cleaning artifact smaller than this is not one: a knee that "swings out when bent" in a
// clip whose knees never bend leaves the capture as it was, and would label natural motion
// unnatural.
constexpr double kMinArtifactDeg = 15.0;

// Knees: 0 = never extend past a minimum flexion; 1 = swing out when bent.
Motion KneeArtifact(const Motion& m, const ProfileMatch& match, int kind, bool left, double min_flex, double swing) {
  Motion out = m;
  const int tibia = left ? kLTibia : kRTibia, femur = left ? kLFemur : kRFemur;
  for (int f = 0; f < m.num_frames; ++f) {
    const Eigen::AngleAxisd aa(Relative(m, match, f, tibia));
    const double angle = aa.angle();
    if (kind == 0 && angle < min_flex) {
      const Eigen::Vector3d axis = angle > 1e-3 ? aa.axis() : Eigen::Vector3d::UnitX();
      out.rotation(f, match.joints[tibia]) =
          (match.reference[tibia] * Eigen::Quaterniond(Eigen::AngleAxisd(min_flex, axis))).normalized();
    } else if (kind == 1) {
      Rotate(&out, f, match.joints[femur],
             Eigen::Quaterniond(Eigen::AngleAxisd((left ? 1 : -1) * swing * angle, Eigen::Vector3d::UnitZ())));
    }
  }
  return out;
}

Motion BadCleaning(const Motion& m, const ProfileMatch& match, Random* r, std::string* params) {
  int kind = r->I(0, 3);
  const int n = m.num_frames;
  if (kind == 0 || kind == 1) {
    const bool left = r->U(0, 1) < 0.5;
    const double min_flex = r->U(25, 40) * kDeg, swing = r->U(0.5, 0.9);
    const int tibia = left ? kLTibia : kRTibia, femur = left ? kLFemur : kRFemur;
    // The drawn knee artifact, else the other one (a clip standing straight cannot swing its
    // knee out; one always bent cannot fail to extend), else a joint flip below.
    for (const int k : {kind, 1 - kind}) {
      if (!match.present(tibia) || (k == 1 && !match.present(femur))) continue;
      Motion out = KneeArtifact(m, match, k, left, min_flex, swing);
      const double change = MaxChangeDeg(m, out);
      if (change < kMinArtifactDeg) continue;
      *params = fmt::format("kind={};side={};{};max_change_deg={:.1f}", k == 0 ? "knee_no_extend" : "knee_swing_out",
                            left ? "left" : "right",
                            k == 0 ? fmt::format("min_flexion_deg={:.1f}", min_flex / kDeg) : fmt::format("swing={:.2f}", swing),
                            change);
      return out;
    }
    kind = 2;
  }
  Motion out = m;
  if (kind == 2) {
    // A joint flips to a far orientation for a stretch (a solver jumping branches).
    auto joints = Present(match, {kLHumerus, kRHumerus, kLFemur, kRFemur, kLRadius, kRRadius});
    const int c = joints[r->I(0, static_cast<int>(joints.size()) - 1)];
    const int len = std::max(3, static_cast<int>(m.frame_rate * r->U(0.2, 0.6)));
    const int start = r->I(0, std::max(0, n - len));
    const Eigen::Quaterniond flip(Eigen::AngleAxisd(r->U(120, 180) * kDeg, r->Axis()));
    for (int f = start; f < std::min(n, start + len); ++f) Rotate(&out, f, match.joints[c], flip);
    *params = fmt::format("kind=joint_flip;joint={};start={};frames={}", CanonicalJointName(c), start, len);
    return out;
  }
  // Marker jitter: independent per-frame noise on several joints.
  auto all = Present(match, {kLHumerus, kRHumerus, kLRadius, kRRadius, kLWrist, kRWrist, kLFemur, kRFemur, kLTibia,
                             kRTibia, kHead, kLowerBack});
  std::vector<int> chosen;
  const int count = r->I(3, 5);
  for (int i = 0; i < count; ++i) chosen.push_back(all[r->I(0, static_cast<int>(all.size()) - 1)]);
  std::sort(chosen.begin(), chosen.end());
  chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
  const double amp = r->U(2.0, 4.0) * kDeg;
  for (int f = 0; f < n; ++f)
    for (int c : chosen) Rotate(&out, f, match.joints[c], Eigen::Quaterniond(Eigen::AngleAxisd(amp * r->U(-1, 1), r->Axis())));
  *params = fmt::format("kind=marker_jitter;joints={};amplitude_deg={:.1f}", Join(chosen), amp / kDeg);
  return out;
}

Motion Glitches(const Motion& m, const ProfileMatch& match, Random* r, std::string* params) {
  Motion out = m;
  auto joints = Present(match, {kLHumerus, kRHumerus, kLRadius, kRRadius, kLFemur, kRFemur, kLTibia, kRTibia, kHead,
                                kLWrist, kRWrist, kLowerBack});
  const int count = r->I(1, 3);
  std::string desc;
  for (int g = 0; g < count; ++g) {
    const int c = joints[r->I(0, static_cast<int>(joints.size()) - 1)];
    const int len = r->I(1, 3);
    const int start = r->I(1, std::max(1, m.num_frames - len - 1));
    const Eigen::Quaterniond pop(Eigen::AngleAxisd(r->U(25, 60) * kDeg, r->Axis()));
    for (int f = start; f < std::min(m.num_frames, start + len); ++f) Rotate(&out, f, match.joints[c], pop);
    desc += fmt::format("{}{}@{}x{}", desc.empty() ? "" : "+", CanonicalJointName(c), start, len);
  }
  *params = "pops=" + desc;
  return out;
}

// Pose distance between two frames over the canonical joints (radians, summed).
double PoseDistance(const Motion& a, int fa, const Motion& b, int fb, const ProfileMatch& ma, const ProfileMatch& mb) {
  double d = 0;
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    if (!ma.present(c) || !mb.present(c)) continue;
    d += Relative(a, ma, fa, c).angularDistance(Relative(b, mb, fb, c));
  }
  return d;
}

Result<Motion> Transition(const SourceClip& a, const SourceClip& b, bool good, const TestSetOptions& o, Random* r,
                          std::string* params) {
  const int blend = good ? static_cast<int>(a.motion.frame_rate / 3) : r->I(o.bad_blend_min, o.bad_blend_max);
  const int ctx = static_cast<int>(a.motion.frame_rate * 1.5);
  // Candidate cut points on a coarse grid; good = the closest poses, bad = the most distant.
  const int step = std::max(1, static_cast<int>(a.motion.frame_rate / 6));
  double best = good ? 1e300 : -1.0;
  int bf = -1, bt = -1;
  for (int fa = ctx / 2; fa + blend + 1 < a.motion.num_frames; fa += step)
    for (int fb = blend + 1; fb < b.motion.num_frames - ctx / 2; fb += step) {
      if (&a == &b && std::abs(fa - fb) < a.motion.frame_rate) continue;  // not a no-op
      const double d = PoseDistance(a.motion, fa + 1, b.motion, fb - blend, a.match, b.match);
      if (good ? d < best : d > best) {
        best = d;
        bf = fa;
        bt = fb;
      }
    }
  if (bf < 0) return InvalidArgument("clips too short for a transition");
  TransitionSpec spec{bf, bt, blend, ctx, a.match.root};
  *params = fmt::format("from={};to={};blend={};pose_distance={:.2f}", bf, bt, blend, best);
  return SpliceTransition(a.motion, b.motion, spec);
}

}  // namespace

const std::vector<std::string>& TestCategories() {
  static const std::vector<std::string> c = {"natural",      "natural_noise", "good_transition", "edited",
                                             "keyframed",    "noise",         "bad_transition",  "bad_cleaning",
                                             "glitch",       "slow"};
  return c;
}

bool CategoryIsNatural(const std::string& c) { return c == "natural" || c == "natural_noise" || c == "good_transition"; }

Motion Keyframe(const Motion& m, int key_every) {
  Motion out = m;
  const int nj = m.skeleton.num_joints();
  const int k = std::max(2, key_every);
  for (int f = 0; f < m.num_frames; ++f) {
    const int k0 = (f / k) * k;
    const int k1 = std::min(k0 + k, m.num_frames - 1);
    if (f == k0 || k1 == k0) continue;
    const double t = static_cast<double>(f - k0) / (k1 - k0);
    for (int j = 0; j < nj; ++j) {
      out.rotation(f, j) = m.rotation(k0, j).slerp(t, m.rotation(k1, j)).normalized();
      out.translation(f, j) = (1 - t) * m.translation(k0, j) + t * m.translation(k1, j);
    }
  }
  return out;
}

Motion AddSinusoidalNoise(const Motion& m, const ProfileMatch& match, const std::vector<int>& joints, double amp_deg,
                          double min_hz, double max_hz, uint64_t seed) {
  Random r(seed);
  Motion out = m;
  for (int c : joints) {
    if (!match.present(c)) continue;
    // Perlin-style: a few sines of random frequency and phase about random axes.
    struct Wave {
      double hz, phase, weight;
      Eigen::Vector3d axis;
    };
    std::vector<Wave> waves;
    for (int w = 0; w < 3; ++w) waves.push_back({r.U(min_hz, max_hz), r.U(0, 2 * M_PI), 1.0 / (w + 1), r.Axis()});
    for (int f = 0; f < m.num_frames; ++f) {
      const double t = f / m.frame_rate;
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      for (const auto& w : waves) v += w.axis * (w.weight * std::sin(2 * M_PI * w.hz * t + w.phase));
      v *= amp_deg * kDeg / 1.5;
      if (v.norm() > 1e-12) Rotate(&out, f, match.joints[c], Eigen::Quaterniond(Eigen::AngleAxisd(v.norm(), v.normalized())));
    }
  }
  return out;
}

Result<std::vector<TestClip>> BuildTestSet(const std::vector<SourceClip>& sources, const TestSetOptions& o) {
  if (sources.empty()) return InvalidArgument("the test set needs held-out clips");
  auto wanted = [&](const std::string& c) {
    return o.categories.empty() || std::find(o.categories.begin(), o.categories.end(), c) != o.categories.end();
  };
  std::vector<TestClip> out;
  const auto all_joints = [&](const ProfileMatch& m) {
    std::vector<int> v;
    for (int c = 0; c < kNumCanonicalJoints; ++c) v.push_back(c);
    return Present(m, v);
  };
  for (size_t i = 0; i < sources.size(); ++i) {
    const SourceClip& s = sources[i];
    const SourceClip& other = sources[(i + 1 + (o.seed % std::max<size_t>(1, sources.size() - 1))) % sources.size()];
    Random r(o.seed * 7919 + i);
    auto add = [&](const std::string& cat, Motion m, std::string params, std::string src = "") {
      TestClip t;
      t.category = cat;
      t.natural = CategoryIsNatural(cat);
      t.source = src.empty() ? s.name : src;
      t.name = fmt::format("{}__{}", cat, s.name);
      t.parameters = std::move(params);
      t.motion = std::move(m);
      out.push_back(std::move(t));
    };
    if (wanted("natural")) add("natural", s.motion, "");
    if (wanted("natural_noise")) {
      const double amp = r.U(0.3, 0.8);
      add("natural_noise", AddSinusoidalNoise(s.motion, s.match, all_joints(s.match), amp, 0.3, 1.5, r.I(0, 1 << 30)),
          fmt::format("amplitude_deg={:.2f}", amp));
    }
    if (wanted("good_transition")) {
      std::string p;
      auto m = Transition(s, s, true, o, &r, &p);
      if (m.ok()) add("good_transition", std::move(m).value(), p);
    }
    if (wanted("edited")) {
      std::string p;
      Motion m = Edited(s.motion, s.match, &r, &p);
      add("edited", std::move(m), p);
    }
    if (wanted("keyframed")) {
      const int k = static_cast<int>(s.motion.frame_rate * r.U(0.3, 0.6));
      add("keyframed", Keyframe(s.motion, k), fmt::format("key_every={}", k));
    }
    if (wanted("noise")) {
      auto joints = all_joints(s.match);
      std::vector<int> chosen;
      const int count = r.I(3, 6);
      for (int k = 0; k < count; ++k) chosen.push_back(joints[r.I(0, static_cast<int>(joints.size()) - 1)]);
      std::sort(chosen.begin(), chosen.end());
      chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
      const double amp = r.U(6, 15);
      add("noise", AddSinusoidalNoise(s.motion, s.match, chosen, amp, 1.0, 6.0, r.I(0, 1 << 30)),
          fmt::format("joints={};amplitude_deg={:.1f}", Join(chosen), amp));
    }
    if (wanted("bad_transition") && &other != &s) {
      std::string p;
      auto m = Transition(s, other, false, o, &r, &p);
      if (m.ok()) add("bad_transition", std::move(m).value(), p + ";into=" + other.name, s.name + "+" + other.name);
    }
    if (wanted("bad_cleaning")) {
      std::string p;
      Motion m = BadCleaning(s.motion, s.match, &r, &p);
      add("bad_cleaning", std::move(m), p);
    }
    if (wanted("glitch")) {
      std::string p;
      Motion m = Glitches(s.motion, s.match, &r, &p);
      add("glitch", std::move(m), p);
    }
    if (wanted("slow")) {
      NATMO_ASSIGN_OR_RETURN(Motion m, TimeScale(s.motion, 0.5));
      add("slow", std::move(m), "speed=0.5");
    }
  }
  return out;
}

}  // namespace natmo
