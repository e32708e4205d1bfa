#include "core/retarget/retarget.h"

#include <fmt/format.h>


#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

namespace natmo {

std::string_view RestSourceName(RestSource source) {
  switch (source) {
    case RestSource::kZeroPose: return "zero pose";
    case RestSource::kProfile: return "profile rest rotations";
    case RestSource::kEstimated: return "estimated from the clip";
    case RestSource::kLegacy: return "layout-1 profile";
  }
  return "?";
}

namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;

// The rig's rest pose: world rotations and positions of every joint.
struct RestPose {
  std::vector<Quat> world;
  std::vector<Vec3> position;
};

RestPose ComputeRest(const Skeleton& sk, const SkeletonProfile* profile) {
  std::vector<Quat> local(sk.joints.size(), Quat::Identity());
  if (profile)
    for (const auto& [name, q] : profile->rest_rotations) {
      const int j = sk.FindJoint(name);
      if (j >= 0) local[j] = q;
    }
  RestPose r;
  r.world.resize(sk.joints.size());
  r.position.resize(sk.joints.size());
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const int p = sk.joints[j].parent;
    r.world[j] = p < 0 ? local[j] : (r.world[p] * local[j]).normalized();
    r.position[j] = p < 0 ? sk.joints[j].offset : Vec3(r.position[p] + r.world[p] * sk.joints[j].offset);
  }
  return r;
}

// Where a segment with no canonical child ends (a head, a hand, a foot): its end site, else
// the mean of its children (a hand's fingers), else its own origin (zero length). Under a
// built-in rest profile (`measured_on`), only what its rig's own files have counts: not the
// ends natmo guessed, nor joints an exporter added (Blender's FBX "Head_end" leaf bones),
// so the same rig scores the same from a BVH (whose leaves end nowhere) and from an FBX.
Vec3 SegmentEnd(const Skeleton& sk, const RestPose& rest, int j, const SkeletonProfile* measured_on) {
  if (sk.joints[j].end_offset && sk.joints[j].end_offset->norm() > 0 && !(measured_on && sk.joints[j].end_offset_guessed))
    return rest.position[j] + rest.world[j] * *sk.joints[j].end_offset;
  const auto in_rig = [&](int c) {
    if (!measured_on) return true;
    for (const auto& [name, q] : measured_on->rest_rotations)
      if (name == sk.joints[c].name) return true;
    return false;
  };
  Vec3 sum = Vec3::Zero();
  int n = 0;
  for (int c = j + 1; c < sk.num_joints(); ++c)
    if (sk.joints[c].parent == j && (rest.position[c] - rest.position[j]).norm() > 0 && in_rig(c)) sum += rest.position[c], ++n;
  return n > 0 ? Vec3(sum / n) : rest.position[j];
}

// The canonical joints after `c` along its chain (the limb's, or the axial chain's).
std::vector<int> Downstream(int c) {
  std::vector<int> out;
  const auto it = std::find(kAxialChain.begin(), kAxialChain.end(), c);
  if (it != kAxialChain.end()) return std::vector<int>(it + 1, kAxialChain.end());
  // Limbs: humerus, radius, wrist / femur, tibia, metatarsal are consecutive.
  const int first = c == kLHumerus || c == kLRadius || c == kLWrist     ? kLHumerus
                    : c == kRHumerus || c == kRRadius || c == kRWrist   ? kRHumerus
                    : c == kLFemur || c == kLTibia || c == kLMetatarsal ? kLFemur
                                                                         : kRFemur;
  for (int k = c + 1; k < first + 3; ++k) out.push_back(k);
  return out;
}

// A frame whose axes lie within 10 degrees of the rig's world axes is taken as exactly
// them: rigs are authored on their axes, and a capture's slight tilt of the hips is not
// the rig's orientation.
Eigen::Matrix3d SnapToAxes(const Eigen::Matrix3d& m) {
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (int c = 0; c < 3; ++c) {
    Eigen::Index k;
    const double v = m.col(c).cwiseAbs().maxCoeff(&k);
    if (v < std::cos(10.0 * kDegToRad)) return m;
    s(k, c) = m(k, c) > 0 ? 1.0 : -1.0;
  }
  return (s.transpose() * s).isIdentity(1e-12) && s.determinant() > 0 ? s : m;
}

// The roll angle of q about the unit axis d, in its swing-twist decomposition, in [-pi, pi].
double TwistAngle(const Quat& q, const Vec3& d) {
  const Quat h = ToUpperHemisphere(q);
  return 2.0 * std::atan2(h.vec().dot(d), h.w());
}

// Mean of unit quaternions (signs aligned to the first): a good mean for rotations that
// cluster, as a joint's over a clip do.
Quat MeanRotation(const std::vector<Quat>& qs) {
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  for (const Quat& q : qs) sum += (q.coeffs().dot(qs.front().coeffs()) < 0 ? -1.0 : 1.0) * q.coeffs();
  Quat m;
  m.coeffs() = sum;
  return sum.norm() > 0 ? m.normalized() : Quat::Identity();
}

struct Unit {
  std::string_view name;
  double meters;
};
constexpr Unit kUnits[] = {{"meters", 1.0},        {"centimetres", 0.01},       {"millimetres", 0.001},
                           {"inches", 0.0254},     {"CMU ASF units (1/0.45 inch)", 0.0254 / 0.45},
                           {"feet", 0.3048},       {"decimetres", 0.1}};
// Hip to ankle of an adult, in meters: the scale that names a file's unit.
constexpr double kTypicalLegLength = 0.85;

}  // namespace

bool Retargeter::all_present() const {
  return std::all_of(present_.begin(), present_.end(), [](bool b) { return b; });
}

Result<Retargeter> Retargeter::Create(const Skeleton& sk, const RetargetOptions& options, const Motion* motion) {
  std::vector<const Motion*> clips;
  if (motion && motion->num_frames > 0) clips.push_back(motion);
  return CreateFromClips(sk, options, clips);
}

namespace {
// Evenly spaced (clip, frame) pairs over all clips' frames, at most `most`.
std::vector<std::pair<const Motion*, int>> SpreadFrames(const std::vector<const Motion*>& clips, int most) {
  long long total = 0;
  for (const Motion* m : clips) total += m->num_frames;
  std::vector<std::pair<const Motion*, int>> out;
  if (total == 0) return out;
  const long long n = std::min<long long>(total, most);
  for (long long i = 0; i < n; ++i) {
    long long at = i * total / n;
    for (const Motion* m : clips) {
      if (at < m->num_frames) {
        out.emplace_back(m, static_cast<int>(at));
        break;
      }
      at -= m->num_frames;
    }
  }
  return out;
}
}  // namespace

Result<Retargeter> Retargeter::CreateFromClips(const Skeleton& sk, const RetargetOptions& options,
                                               const std::vector<const Motion*>& clips) {
  if (!options.profile) {
    const SkeletonProfile* builtin = BuiltinRestProfile(sk);
    // A known rig behind an exporter's name prefix (Blender's Collada writes "a_Hips"): the
    // profile binds the names without it. Frames follow joint indices, not names, so the
    // renamed copy serves the file's skeleton.
    Skeleton unprefixed;
    const Skeleton* named = &sk;
    if (!builtin)
      if (const std::string_view prefix = SharedNamePrefix(sk); !prefix.empty()) {
        unprefixed = sk;
        for (auto& j : unprefixed.joints) j.name.erase(0, prefix.size());
        if ((builtin = BuiltinRestProfile(unprefixed))) named = &unprefixed;
      }
    if (builtin) {
      auto r = Build(*named, options, clips, builtin, /*builtin=*/true);
      if (r.ok()) return r;
      // The profile's joint names but another zero pose: the same rig through an exporter
      // that re-expresses its rest frames (Blender's FBX). The rig's own rest pose says.
    }
  }
  return Build(sk, options, clips, options.profile, /*builtin=*/false);
}

Result<Retargeter> Retargeter::Build(const Skeleton& sk, const RetargetOptions& options,
                                     const std::vector<const Motion*>& clips, const SkeletonProfile* profile,
                                     bool builtin) {
  const Motion* motion = clips.empty() ? nullptr : clips.front();
  const auto frames = SpreadFrames(clips, options.sample_frames);
  Retargeter rt;
  const RestPose rest = ComputeRest(sk, profile);
  MappingOptions mo;
  mo.profile = profile;
  mo.pose_positions = rest.position;
  auto mapped = MapJoints(sk, mo);
  if (!mapped.ok() && motion && motion->num_frames > 0) {
    // A zero pose that is no body pose confuses topology; a frame of the clip does not.
    std::vector<Quat> world;
    ForwardKinematics(*motion, 0, &mo.pose_positions, &world);
    mapped = MapJoints(sk, mo);
  }
  if (!mapped.ok()) return mapped.status();
  rt.mapping_ = std::move(mapped).value();
  const JointMapping& m = rt.mapping_;
  for (int c = 0; c < kNumCanonicalJoints; ++c) rt.present_[c] = m.present(c);
  rt.Plan(sk);

  // Units: a profile's, the file's (ASF), else named from the legs' length.
  double leg = 0;
  int legs = 0;
  for (const auto [f, t, a] : {std::array{kLFemur, kLTibia, kLMetatarsal}, std::array{kRFemur, kRTibia, kRMetatarsal}}) {
    if (!m.present(f) || !m.present(a)) continue;
    // Hip to ankle through the knee; straight for a game rig whose legs are one bone.
    leg += m.present(t) ? (rest.position[m.source(t)] - rest.position[m.source(f)]).norm() +
                              (rest.position[m.source(a)] - rest.position[m.source(t)]).norm()
                        : (rest.position[m.source(a)] - rest.position[m.source(f)]).norm();
    ++legs;
  }
  // The unit the legs' length names (a leg is ~0.85 m): snapped to a common unit when one
  // is within a factor 1.6.
  struct Estimate {
    double meters = 0;
    std::string source;
  };
  std::optional<Estimate> from_legs;
  if (legs > 0 && leg > 0) {
    const double estimate = kTypicalLegLength / (leg / legs);
    const Unit* best = &kUnits[0];
    for (const Unit& u : kUnits)
      if (std::abs(std::log(u.meters / estimate)) < std::abs(std::log(best->meters / estimate))) best = &u;
    const bool snapped = std::abs(std::log(best->meters / estimate)) < std::log(1.6);
    from_legs = Estimate{snapped ? best->meters : estimate,
                         snapped ? fmt::format("{}, from the legs' length ({:.3g} units)", best->name, leg / legs)
                                 : fmt::format("{:.4g} m per unit, from the legs' length ({:.3g} units)", estimate, leg / legs)};
  }
  // A profile natmo found by the joints' names describes files of its rig (Bandai-Namco's
  // BVH in centimetres); a file that states its unit (an FBX of that rig) is believed first.
  std::optional<Estimate> stated;
  if (profile && profile->meters_per_unit > 0 && !(builtin && sk.meters_per_unit > 0)) {
    stated = Estimate{profile->meters_per_unit, fmt::format("profile '{}'", profile->name)};
  } else if (sk.meters_per_unit > 0) {
    stated = Estimate{sk.meters_per_unit, "the file"};
  }
  // ... unless it makes a giant or a doll (ten times off: a unit confused, not a child):
  // exporters write a unit they did not scale to
  // (assimp's glTF of a centimetre BVH says metres, as glTF always does: legs 85 m long).
  if (stated && from_legs) {
    const double leg_m = leg / legs * stated->meters;
    if ((leg_m > kTypicalLegLength * 10 || leg_m < kTypicalLegLength / 10) &&
        std::abs(std::log(from_legs->meters * (leg / legs) / kTypicalLegLength)) < std::log(1.6)) {
      stated->source = fmt::format("{}; not {}'s {:.4g} m per unit, which would make the legs {:.3g} m long",
                                   from_legs->source, stated->source, stated->meters, leg_m);
      stated->meters = from_legs->meters;
    }
  }
  if (stated) {
    rt.meters_per_unit_ = stated->meters;
    rt.units_source_ = stated->source;
  } else if (from_legs) {
    rt.meters_per_unit_ = from_legs->meters;
    rt.units_source_ = from_legs->source;
  } else {
    rt.meters_per_unit_ = 1.0;
    rt.units_source_ = "unknown (no leg to measure): meters assumed";
  }

  // The body frame at rest: left from the right hip (or shoulder) to the left, up from
  // the hips to the shoulders (or the root to the head).
  const auto pos = [&](int c) { return rest.position[m.source(c)]; };
  const Vec3 root_pos = rest.position[m.root.joint];
  Vec3 lateral = m.present(kLFemur) && m.present(kRFemur) ? Vec3(pos(kLFemur) - pos(kRFemur)) : Vec3(pos(kLHumerus) - pos(kRHumerus));
  Vec3 up = m.present(kLHumerus) && m.present(kRHumerus) && m.present(kLFemur) && m.present(kRFemur)
                ? Vec3(0.5 * (pos(kLHumerus) + pos(kRHumerus)) - 0.5 * (pos(kLFemur) + pos(kRFemur)))
                : Vec3(pos(kHead) - root_pos);

  // Each present segment's rest direction (rig world): from its joint to the next
  // canonical joint down its chain that another rig joint plays, else to its own end.
  std::array<Vec3, kNumCanonicalJoints> rest_dir;
  std::array<bool, kNumCanonicalJoints> direct{};
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    direct[c] = rt.share_count_[c] > 0;
    if (!direct[c]) continue;
    const int s = m.source(c);
    Vec3 end = SegmentEnd(sk, rest, s, builtin ? profile : nullptr);
    for (int d : Downstream(c))
      if (m.present(d) && m.source(d) != s) {
        end = rest.position[m.source(d)];
        break;
      }
    rest_dir[c] = end - rest.position[s];
  }
  // Zero-length segments (Bandai-Namco's head ends where it starts) take their parent's direction.
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (direct[c] && rest_dir[c].norm() < 1e-9) {
      int p = CanonicalParent(c);
      while (p >= 0 && !(direct[p] && rest_dir[p].norm() >= 1e-9)) p = CanonicalParent(p);
      rest_dir[c] = p >= 0 ? rest_dir[p] : up;
    }

  Eigen::Matrix3d body_axes;  // columns: the rig's left, up, forward in rig world
  {
    const Vec3 u = up.normalized();
    const Vec3 l = (lateral - lateral.dot(u) * u).normalized();
    body_axes.col(0) = l;
    body_axes.col(1) = u;
    body_axes.col(2) = l.cross(u);
    body_axes = SnapToAxes(body_axes);
  }
  const Quat body = Quat(body_axes).normalized().conjugate();  // canonical <- rig world

  // Is the rest pose a T- or A-pose? Every segment must point within ~70 degrees of its
  // T-pose direction (feet: anywhere but backward).
  std::string off;
  if (!body_axes.allFinite()) off = "the hips and shoulders are not apart at rest";
  for (int c = 0; c < kNumCanonicalJoints && off.empty(); ++c) {
    if (!direct[c]) continue;
    const double cos = (body * rest_dir[c]).normalized().dot(TPoseDirection(c));
    const bool foot = c == kLMetatarsal || c == kRMetatarsal;
    if (!(cos > (foot ? 0.0 : 0.3)))
      off = fmt::format("its {} ('{}') points {:.0f} degrees from its T-pose direction", CanonicalJointName(c),
                        sk.joints[m.source(c)].name, std::acos(std::clamp(cos, -1.0, 1.0)) * kRadToDeg);
  }
  const bool has_profile_rest = profile && !profile->rest_rotations.empty();
  // Up to 1,500 frames of the clip, evenly spaced, as the FK slots' world rotations.
  const auto sample_clip = [&] {
    std::vector<std::vector<Quat>> samples(frames.size());
    for (size_t i = 0; i < samples.size(); ++i) rt.WorldRotations(*frames[i].first, frames[i].second, &samples[i], nullptr);
    return samples;
  };
  if (off.empty()) {
    rt.rest_source_ = has_profile_rest ? RestSource::kProfile : RestSource::kZeroPose;
    rt.rest_detail_ = has_profile_rest ? fmt::format("the T-pose of profile '{}'", profile->name)
                                       : "the rig's zero pose (a T- or A-pose)";
    rt.body_ = body;
    rt.root_offset_ = rest.world[m.root.joint].conjugate() * body.conjugate();
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      rt.offset_[c] = Quat::Identity();
      if (!direct[c]) continue;
      // The segment's rest frame: its bone, with the part of its roll axis across the bone.
      // (For the spine and neck too: frames "upright by definition" would carry each CMU
      // subject's calibrated spine curve into the rotations, and the full-body member then
      // scored its own training clips at -3.7.)
      const Vec3 r = (body * rest_dir[c]).normalized(), d = TPoseDirection(c);
      Vec3 ref = TwistReference(c);
      if ((ref - ref.dot(r) * r).norm() < 0.3) ref = c >= kLHumerus && c <= kRWrist ? Vec3::UnitY() : Vec3::UnitZ();
      const Eigen::Matrix3d f = FrameFromAxes(r, ref) * FrameFromAxes(d, ref).transpose();
      rt.offset_[c] = (rest.world[m.source(c)].conjugate() * body.conjugate() * Quat(f)).normalized();
    }
    // The hinges are the body's, not the rest pose's: a clip tells where they are (a
    // profile's T-pose is taken as it stands).
    if (frames.size() >= 2 && !has_profile_rest) {
      const std::string notes = rt.RefineRolls(sample_clip(), /*untwist=*/false);
      if (!notes.empty()) rt.rest_detail_ += "; " + notes;
    }
    return rt;
  }
  if (has_profile_rest)
    return FailedPrecondition(fmt::format("the rest rotations of profile '{}' do not give a T- or A-pose: {}",
                                          profile->name, off));
  if (frames.size() < 2)
    return FailedPrecondition(fmt::format(
        "the rig's zero pose is not a T- or A-pose ({}), so natmo needs the clip's motion to find each segment's roll; "
        "score it as a file, or give a profile with rest_rotations",
        off));

  // Estimated rest frames. The bone directions are the rig's own (from its offsets); the
  // rolls come from the clip (RefineRolls): each segment untwisted on average, the hinges
  // flexing about their canonical axes.
  rt.rest_source_ = RestSource::kEstimated;
  const std::vector<std::vector<Quat>> samples = sample_clip();
  const int root = m.root.joint;
  const Vec3 lat_root = rest.world[root].conjugate() * lateral;
  Vec3 up_root = Vec3::Zero();
  {
    std::vector<Vec3> place;
    std::vector<Quat> world;
    for (const auto& [clip, f] : SpreadFrames(clips, 400)) {
      ForwardKinematics(*clip, f, &place, &world);
      const auto mid = [&](int a, int b, int fallback) {
        return m.present(a) && m.present(b) ? Vec3(0.5 * (place[m.source(a)] + place[m.source(b)])) : place[fallback];
      };
      up_root += world[root].conjugate() * (mid(kLHumerus, kRHumerus, m.source(kHead)) - mid(kLFemur, kRFemur, root)).normalized();
    }
  }
  rt.root_offset_ = Quat(FrameFromAxes(up_root, lat_root) * FrameFromAxes(Vec3::UnitY(), Vec3::UnitX()).transpose()).normalized();
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    rt.offset_[c] = Quat::Identity();
    if (!direct[c]) continue;
    const Vec3 bone = rest.world[m.source(c)].conjugate() * rest_dir[c];
    rt.offset_[c] = Quat::FromTwoVectors(TPoseDirection(c), bone.normalized());
  }
  const std::string notes = rt.RefineRolls(samples, /*untwist=*/true);
  // Canonical world: the rig's mean up (snapped to its axes), facing along a rig axis.
  Vec3 mean_up = Vec3::Zero();
  for (const auto& w : samples) mean_up += w[rt.slot_of_[root]] * rt.root_offset_ * Vec3::UnitY();
  Eigen::Matrix3d axes;
  axes.col(1) = mean_up.normalized();
  const Vec3 side = std::abs(axes.col(1).x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitZ();
  axes.col(0) = (side - side.dot(axes.col(1)) * axes.col(1)).normalized();
  axes.col(2) = axes.col(0).cross(axes.col(1));
  rt.body_ = Quat(SnapToAxes(axes)).normalized().conjugate();
  rt.rest_detail_ = fmt::format(
      "estimated from {} frames of the clip(s), because the zero pose is not a T- or A-pose ({}); bones from the rig's "
      "offsets, rolls from the motion ({}): give a profile with rest_rotations for scores that do not depend on the clip",
      samples.size(), off, notes);
  return rt;
}

std::string Retargeter::RefineRolls(const std::vector<std::vector<Quat>>& samples, bool untwist) {
  std::vector<std::string> notes;
  CanonicalFrame cf;
  std::array<Quat, kNumCanonicalJoints> seg;
  std::vector<Quat> rel(samples.size());
  double worst_untwist = 0;
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    if (share_count_[c] == 0) continue;
    const Vec3 d = TPoseDirection(c);
    // A hinge whose twist moves on has no roll of its own to find.
    if (untwist && !move_twist_[c]) {
      for (size_t i = 0; i < samples.size(); ++i) {
        Compose(samples[i], &cf, &seg);
        rel[i] = cf.local[c];
      }
      const double roll = TwistAngle(MeanRotation(rel), d) * share_count_[c];
      worst_untwist = std::max(worst_untwist, std::abs(roll));
      offset_[c] = (offset_[c] * Quat(Eigen::AngleAxisd(-roll, d))).normalized();
    }
    // The thigh and upper arm: turn their roll so that the hinge below flexes about its
    // canonical axis. The flexion's mean axis-angle vector says where the rig's hinge is.
    const int hinge = c + 1;
    if ((c == kLHumerus || c == kRHumerus || c == kLFemur || c == kRFemur) && share_count_[hinge] > 0) {
      Vec3 sum = Vec3::Zero();
      double flexion = 0;
      for (size_t i = 0; i < samples.size(); ++i) {
        Compose(samples[i], &cf, &seg);
        const Eigen::AngleAxisd aa(ToUpperHemisphere(cf.local[hinge]));
        sum += aa.angle() * aa.axis();
        flexion += aa.angle();
      }
      const Vec3 across = sum - sum.dot(d) * d;
      const double mean_deg = flexion / std::max<size_t>(1, samples.size()) * kRadToDeg;
      // How much the clip says: a real hinge bends one way, about one axis, so its mean
      // axis-angle vector keeps the flexion's size (concentration near 1); a joint that
      // swings both ways or about any axis cancels out. The correction fades in with both
      // (no threshold, so that a clip's rounding never flips it).
      const double concentration = flexion > 0 ? across.norm() / flexion : 0.0;
      const double weight = std::clamp((mean_deg - 4.0) / 8.0, 0.0, 1.0) * std::clamp((concentration - 0.4) / 0.3, 0.0, 1.0);
      if (weight <= 0) {
        notes.push_back(fmt::format("{} kept (mean flexion {:.0f} deg, concentration {:.2f})", CanonicalJointName(hinge),
                                    mean_deg, concentration));
        continue;
      }
      const Vec3 want = HingeAxis(hinge);
      const double angle = weight * std::atan2(d.dot(across.cross(want)), across.dot(want));
      offset_[c] = (offset_[c] * Quat(Eigen::AngleAxisd(-angle, d))).normalized();
      if (std::abs(angle) * kRadToDeg >= 0.5)
        notes.push_back(fmt::format("{} rolled {:.1f} deg to its hinge", CanonicalJointName(c), angle * kRadToDeg));
    }
  }
  if (untwist) notes.insert(notes.begin(), fmt::format("largest untwist {:.0f} deg", worst_untwist * kRadToDeg));
  std::string out;
  for (const auto& n : notes) out += (out.empty() ? "" : "; ") + n;
  return out;
}

std::vector<int> Retargeter::CarriedSegments(int joints) const {
  std::vector<int> carries(joints, -1);
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (share_count_[c] > 0) carries[mapping_.source(c)] = c;
  return carries;
}

std::vector<Quat> Retargeter::TPose(const Skeleton& sk, const std::vector<const Motion*>& clips) const {
  const int n = sk.num_joints();
  const std::vector<int> carries = CarriedSegments(n);
  std::vector<std::vector<Quat>> locals(n);
  for (const auto& [clip, f] : SpreadFrames(clips, 2000))
    for (int j = 0; j < n; ++j) locals[j].push_back(clip->rotation(f, j));
  std::vector<Quat> world(n), local(n);
  for (int j = 0; j < n; ++j) {
    const Quat parent = sk.joints[j].parent < 0 ? Quat::Identity() : world[sk.joints[j].parent];
    if (j == mapping_.root.joint) world[j] = body_.conjugate() * root_offset_.conjugate();
    else if (carries[j] >= 0) world[j] = body_.conjugate() * offset_[carries[j]].conjugate();
    else world[j] = parent * (locals[j].empty() ? Quat::Identity() : MeanRotation(locals[j]));
    world[j].normalize();
    local[j] = (parent.conjugate() * world[j]).normalized();
  }
  return local;
}

void Retargeter::Plan(const Skeleton& sk) {
  const int n = sk.num_joints();
  used_.assign(n, false);
  joint_names_.clear();
  for (const auto& j : sk.joints) joint_names_.push_back(j.name);
  const auto mark = [&](int j) {
    for (; j >= 0 && !used_[j]; j = sk.joints[j].parent) used_[j] = true;
  };
  mark(mapping_.root.joint);
  for (int c = 0; c < kNumCanonicalJoints; ++c) mark(mapping_.source(c));
  slot_of_.assign(n, -1);
  fk_joints_.clear();
  fk_parent_slot_.clear();
  for (int j = 0; j < n; ++j) {
    if (!used_[j]) continue;
    slot_of_[j] = static_cast<int>(fk_joints_.size());
    fk_joints_.push_back(j);
    fk_parent_slot_.push_back(sk.joints[j].parent >= 0 ? slot_of_[sk.joints[j].parent] : -1);
  }
  // Shares: a run of canonical joints on the axial chain that read one rig joint (a
  // present joint and those that share it, before or after it) is one group, counted at
  // its first joint.
  share_count_.fill(0);
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (mapping_.present(c)) share_count_[c] = 1;
  for (size_t i = 0; i < kAxialChain.size();) {
    const int c = kAxialChain[i];
    size_t k = i + 1;
    if (mapping_.present(c))
      while (k < kAxialChain.size() && mapping_.present(kAxialChain[k]) &&
             mapping_.source(kAxialChain[k]) == mapping_.source(c))
        share_count_[kAxialChain[k++]] = 0;
    share_count_[c] = mapping_.present(c) ? static_cast<int>(k - i) : 0;
    i = k;
  }
  // The hinges' twist moves into a child that is there to take it.
  move_twist_.fill(false);
  // Feet drop theirs (DropsRoll).
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    move_twist_[c] = mapping_.present(c) && ((IsHinge(c) && mapping_.present(c + 1)) || DropsRoll(c));
}

Retargeter Retargeter::Legacy(const ProfileMatch& match) {
  Retargeter rt;
  rt.legacy_ = true;
  rt.legacy_match_ = match;
  rt.rest_source_ = RestSource::kLegacy;
  rt.rest_detail_ = fmt::format("profile '{}' (layout 1: each joint's own rotation)", match.profile_name);
  rt.meters_per_unit_ = match.meters_per_unit;
  rt.units_source_ = fmt::format("profile '{}'", match.profile_name);
  rt.mapping_.profile = match.profile_name;
  rt.mapping_.root = {match.root, MappingRule::kProfile, "profile"};
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    rt.mapping_.joints[c] = {match.joints[c], match.present(c) ? MappingRule::kProfile : MappingRule::kAbsent, "profile"};
    rt.present_[c] = match.present(c);
  }
  return rt;
}

CanonicalFrame Retargeter::LegacyFrame(const Motion& motion, int frame) const {
  const ProfileMatch& match = legacy_match_;
  CanonicalFrame cf;
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    cf.local[c] = match.joints[c] >= 0 ? (match.reference[c].conjugate() * motion.rotation(frame, match.joints[c]))
                                       : Quat::Identity();
  // World pose of the root: walk its ancestor chain (usually just itself).
  const Skeleton& sk = motion.skeleton;
  std::vector<int> chain;
  for (int j = match.root; j >= 0; j = sk.joints[j].parent) chain.push_back(j);
  Quat r = Quat::Identity();
  Vec3 p = Vec3::Zero();
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    p = p + r * motion.translation(frame, *it);
    r = r * motion.rotation(frame, *it);
  }
  cf.root_rotation = r.normalized();
  cf.root_position = p * match.meters_per_unit;
  return cf;
}

void Retargeter::WorldRotations(const Motion& motion, int frame, std::vector<Quat>* w, std::vector<Vec3>* p) const {
  const size_t n = fk_joints_.size();
  w->resize(n);
  if (p) p->resize(n);
  for (size_t k = 0; k < n; ++k) {
    const int j = fk_joints_[k], ps = fk_parent_slot_[k];
    if (ps < 0) {
      (*w)[k] = motion.rotation(frame, j);
      if (p) (*p)[k] = motion.translation(frame, j);
    } else {
      if (p) (*p)[k] = (*p)[ps] + (*w)[ps] * motion.translation(frame, j);
      (*w)[k] = (*w)[ps] * motion.rotation(frame, j);
    }
  }
}

void Retargeter::Compose(const std::vector<Quat>& w, CanonicalFrame* cf, std::array<Quat, kNumCanonicalJoints>* seg) const {
  const Quat root = w[slot_of_[mapping_.root.joint]] * root_offset_;
  cf->root_rotation = (body_ * root).normalized();
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    const int pc = CanonicalParent(c);
    const Quat& parent = pc < 0 ? root : (*seg)[pc];
    const int k = share_count_[c];
    if (k == 0) {
      if (!present_[c]) {  // absent: identity, the frame stays the parent's
        cf->local[c] = Quat::Identity();
        (*seg)[c] = parent;
      }
      continue;  // a later joint of a shared run: filled with its run
    }
    const Quat full = w[slot_of_[mapping_.source(c)]] * offset_[c];
    Quat rel = (parent.conjugate() * full).normalized();
    if (k == 1) {
      if (move_twist_[c]) {
        // Swing-twist about the segment's own bone: a hinge's twist goes on to the child,
        // whose frame is taken relative to this one's swing alone; a foot's is dropped.
        const Vec3 d = TPoseDirection(c);
        const Quat h = ToUpperHemisphere(rel);
        Quat twist(h.w(), 0, 0, 0);
        twist.vec() = h.vec().dot(d) * d;
        if (twist.norm() > 1e-12) rel = (h * twist.normalized().conjugate()).normalized();
        cf->local[c] = rel;
        (*seg)[c] = parent * rel;
        continue;
      }
      cf->local[c] = rel;
      (*seg)[c] = full;
      continue;
    }
    // Equal parts of the rotation for the joints the rig joint spans.
    const Quat part = Quat::Identity().slerp(1.0 / k, ToUpperHemisphere(rel)).normalized();
    const auto at = std::find(kAxialChain.begin(), kAxialChain.end(), c);
    Quat a = parent;
    for (int i = 0; i < k; ++i) {
      const int ci = *(at + i);
      cf->local[ci] = part;
      (*seg)[ci] = a = (i + 1 == k) ? full : Quat(a * part);
    }
  }
}

CanonicalFrame Retargeter::Frame(const Motion& motion, int frame) const {
  if (legacy_) return LegacyFrame(motion, frame);
  thread_local std::vector<Quat> w;
  thread_local std::vector<Vec3> p;
  WorldRotations(motion, frame, &w, &p);
  CanonicalFrame cf;
  std::array<Quat, kNumCanonicalJoints> seg;
  Compose(w, &cf, &seg);
  cf.root_position = body_ * p[slot_of_[mapping_.root.joint]] * meters_per_unit_;
  return cf;
}

Result<std::vector<CanonicalFrame>> Retargeter::Frames(const Motion& motion, std::vector<std::string>* warnings) const {
  // Non-finite values: an error where they reach a canonical joint, a warning elsewhere.
  std::map<int, std::pair<int, Motion::NonFiniteValue>> ignored;  // joint -> count, first
  for (const auto& v : motion.nonfinite) {
    const bool used = v.joint >= 0 && v.joint < static_cast<int>(used_.size()) && used_[v.joint];
    const std::string name = v.joint >= 0 && v.joint < motion.skeleton.num_joints() ? motion.skeleton.joints[v.joint].name : "?";
    if (used || legacy_)
      return InvalidArgument(fmt::format("{}frame {}, joint '{}': a value is not finite, and the joint moves the "
                                         "canonical body",
                                         v.line > 0 ? fmt::format("line {}: ", v.line) : "", v.frame, name));
    auto& e = ignored[v.joint];
    if (e.first++ == 0) e.second = v;
  }
  if (warnings)
    for (const auto& [joint, e] : ignored)
      warnings->push_back(fmt::format(
          "joint '{}': {} non-finite value(s) (the first at frame {}{}), read as 0: the joint reaches no canonical "
          "joint, so scores do not depend on it",
          motion.skeleton.joints[joint].name, e.first, e.second.frame,
          e.second.line > 0 ? fmt::format(", line {}", e.second.line) : ""));
  std::vector<CanonicalFrame> out(motion.num_frames);
  for (int f = 0; f < motion.num_frames; ++f) out[f] = Frame(motion, f);
  return out;
}

Result<Motion> Retargeter::ToRig(const std::vector<CanonicalFrame>& frames, const Skeleton& sk, double frame_rate) const {
  if (legacy_) return InvalidArgument("a layout-1 profile binding has no inverse: it reads joints' own rotations");
  if (sk.num_joints() != static_cast<int>(slot_of_.size()))
    return InvalidArgument(fmt::format("skeleton has {} joints; this retargeter was made for one of {}", sk.num_joints(),
                                       slot_of_.size()));
  const int n = sk.num_joints(), root = mapping_.root.joint;
  // Each rig joint's segment offset is its run's first joint's; the frame it must give is
  // the run's last joint's (Compose gives that one the rig joint's full frame).
  const std::vector<int> offset_of = CarriedSegments(n);
  std::vector<int> frame_of(offset_of);
  for (int& c : frame_of)
    if (c >= 0 && share_count_[c] > 1) c = *(std::find(kAxialChain.begin(), kAxialChain.end(), c) + share_count_[c] - 1);
  Motion m;
  m.skeleton = sk;
  m.frame_rate = frame_rate;
  m.num_frames = static_cast<int>(frames.size());
  m.rotations.assign(frames.size() * n, Quat::Identity());
  m.translations.resize(frames.size() * n);
  std::array<Quat, kNumCanonicalJoints> seg;
  std::vector<Quat> world(n);
  std::vector<Vec3> place(n);
  for (size_t f = 0; f < frames.size(); ++f) {
    const CanonicalFrame& cf = frames[f];
    // Canonical segment frames, canonical world; then the rig joints' world rotations.
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      const int pc = CanonicalParent(c);
      seg[c] = ((pc < 0 ? cf.root_rotation : seg[pc]) * cf.local[c]).normalized();
    }
    for (int j = 0; j < n; ++j) {
      const int p = sk.joints[j].parent;
      const Quat parent = p < 0 ? Quat::Identity() : world[p];
      if (j == root) world[j] = body_.conjugate() * cf.root_rotation * root_offset_.conjugate();
      else if (frame_of[j] >= 0) world[j] = body_.conjugate() * seg[frame_of[j]] * offset_[offset_of[j]].conjugate();
      else world[j] = parent;
      world[j].normalize();
      m.rotation(static_cast<int>(f), j) = (parent.conjugate() * world[j]).normalized();
      m.translation(static_cast<int>(f), j) = sk.joints[j].offset;
      place[j] = p < 0 ? sk.joints[j].offset : Vec3(place[p] + world[p] * sk.joints[j].offset);
    }
    // The root's translation puts it where the canonical root is, whatever hangs above it.
    const int p = sk.joints[root].parent;
    const Vec3 target = body_.conjugate() * cf.root_position / meters_per_unit_;
    m.translation(static_cast<int>(f), root) = p < 0 ? target : Vec3(world[p].conjugate() * (target - place[p]));
  }
  return m;
}

}  // namespace natmo
