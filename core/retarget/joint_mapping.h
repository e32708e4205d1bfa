// Which joint of a skeleton plays each canonical role (core/retarget/canonical_body.h).
//
// In order of precedence: a profile (a user's file, or a built-in one whose names all
// match) names joints outright; then joint names, normalized (namespaces such as
// "mixamorig:" dropped, case, separators and camelCase folded, "_l / .L / Left / left_ /
// gauche" read as a side) and matched against the conventions people use (CMU ASF and its
// BVH conversions, Bandai-Namco, Mixamo, Unreal, Unity / HumanIK / MotionBuilder, SMPL /
// SMPL-H / SMPL-X, Rokoko, Xsens MVN, LAFAN1, 3ds Max Biped, Blender); then topology and
// geometry for what names leave open: the chains from the root (two legs, the spine up to
// the head, two arms off the upper spine), a limb's segments by their order along the
// chain, left and right by position. Twist bones, fingers, toes, props, IK targets and
// end effectors reach no canonical joint and are listed as ignored.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "core/retarget/canonical_body.h"

namespace natmo {

enum class MappingRule {
  kAbsent,    // the rig has no joint for it: identity, its members go inactive
  kProfile,   // a profile named the joint
  kName,      // the joint's name, in a known convention
  kTopology,  // its place in the hierarchy (and its position, for the side)
  kShared,    // no joint of its own: it shares a neighbour's rotation (DESIGN.md)
};
std::string_view MappingRuleName(MappingRule rule);

struct JointAssignment {
  // Skeleton joint whose world frame is this canonical segment's frame; for kShared, the
  // joint whose rotation it shares; -1 when absent.
  int joint = -1;
  MappingRule rule = MappingRule::kAbsent;
  std::string why;  // for `natmo inspect`: "name 'LeftUpLeg' (mixamo)", "second segment of the left leg chain"
};

struct JointMapping {
  JointAssignment root;
  std::array<JointAssignment, kNumCanonicalJoints> joints;
  std::vector<int> ignored;  // skeleton joints that reach no canonical joint (by index)
  std::string convention;    // naming convention the names matched best ("mixamo", ...; "" if none)
  std::string profile;       // the profile that decided, if one did
  // The rig joint a canonical joint reads (its own or the one it shares), or -1.
  int source(int c) const { return joints[c].joint; }
  bool present(int c) const { return joints[c].joint >= 0; }
};

// A joint name read as a side and a core word: "mixamorig:LeftUpLeg" -> (left, "upleg"),
// "thigh_l" -> (left, "thigh"), "lfemur" -> (left, "femur"), "spine_01" -> (none, "spine1").
struct JointNameParts {
  enum Side { kNone, kLeft, kRight };
  Side side = kNone;
  std::string core;
  bool helper = false;  // twist, roll, IK, pole, nub, end, prop, ... : never a canonical joint
};
JointNameParts ParseJointName(std::string_view name);

// The part every joint's name starts with, up to a separator, when it is not the whole of
// any name: exporters prefix the armature's or the file's name ("walk20_hip",
// "Armature_Hips" from Blender's Collada). Empty when the names share none.
std::string_view SharedNamePrefix(const Skeleton& sk);

struct MappingOptions {
  // Overrides names and topology where it names a joint (null: absent; unlisted: automatic).
  const SkeletonProfile* profile = nullptr;
  // World positions of every joint in a frame where the body stands as a body, for the
  // geometric tests (left or right, clavicle or arm); empty = the skeleton's rest pose.
  std::vector<Eigen::Vector3d> pose_positions;
};

// Maps `skeleton` onto the canonical body. NOT_FOUND naming what is missing when the
// skeleton is not a humanoid (no root with two legs, a spine and two arms), or when a
// side or role is ambiguous. Cost O(joints^2); no allocation per frame follows from it.
Result<JointMapping> MapJoints(const Skeleton& skeleton, const MappingOptions& options = {});

}  // namespace natmo
