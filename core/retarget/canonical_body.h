// The canonical body: the one skeleton every model is trained and scored on, whatever rig
// a clip came from. Its 18 joints are the paper's (§3.1), plus the root; a retargeter
// (core/retarget/retarget.h) re-expresses any mapped humanoid skeleton's motion as local
// rotations of these joints before features are computed.
//
// The T-pose. Canonical world axes: X = the body's left, Y = up, Z = forward (right-handed,
// the CMU ASF rest's axes). In the T-pose every canonical segment's frame equals the world
// axes, and its bone points along TPoseDirection(): spine, neck and head up; arms out to
// their side (+X left, -X right); thighs and shins straight down; feet forward. A joint's
// canonical local rotation is its segment's frame relative to its canonical parent's, so the
// T-pose is all identities. What fixes the roll (twist) of each segment in the T-pose is
// TwistReference(): the axis, perpendicular to the bone, that keeps its direction through a
// rig's rest pose (DESIGN.md, "Canonical body").
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <string_view>

namespace natmo {

// The paper's 18 joints, in natmo's fixed feature order. Never reorder: model files index
// features by it.
enum CanonicalJoint : int {
  kLowerBack, kUpperBack, kThorax, kLowerNeck, kUpperNeck, kHead,
  kLHumerus, kLRadius, kLWrist, kRHumerus, kRRadius, kRWrist,
  kLFemur, kLTibia, kLMetatarsal, kRFemur, kRTibia, kRMetatarsal,
};
constexpr int kNumCanonicalJoints = 18;
// The parent of every canonical joint that hangs off the root (lowerback, the femurs).
constexpr int kCanonicalRoot = -1;

std::string_view CanonicalJointName(int joint);
// -1 if `name` is not a canonical joint name.
int CanonicalJointFromName(std::string_view name);

// Canonical parent (kCanonicalRoot for lowerback and the femurs). The arms hang off the
// thorax and the legs off the root: clavicles and hip bones, where a rig has them, fold
// into the humerus's and femur's rotations.
int CanonicalParent(int joint);

// Unit bone direction of `joint`'s segment in the T-pose (canonical world axes).
Eigen::Vector3d TPoseDirection(int joint);
// Unit axis perpendicular to TPoseDirection(joint) that sets the segment's roll: the
// lateral axis X for the spine, neck, head, legs and feet (they bend forward and back
// about it), the forward axis Z for the arms (an A-pose lowers them about it).
Eigen::Vector3d TwistReference(int joint);

// The hinge of the elbows (radius) and knees (tibia) in the T-pose, flexion positive about
// it: the knees' is X; the elbows' is the CMU ASF skeletons' (`axis 180 -30 -90`, `dof
// rx` for lradius), tilted 30 degrees from vertical, so that the canonical body's arms
// roll as CMU's do in their rest pose. Zero for every other joint.
Eigen::Vector3d HingeAxis(int joint);
// True for the hinges (radius, tibia): their twist about their own bone is no rotation of
// the hinge, and the retargeting stage moves it into the segment below (wrist, foot), as
// CMU's skeletons have it (forearm pronation is lwrist's; the knee has no twist).
inline bool IsHinge(int joint) {
  return joint == kLRadius || joint == kRRadius || joint == kLTibia || joint == kRTibia;
}
// True for the feet: their roll about their own bone (inversion, eversion) is dropped.
// CMU's skeletons give the ankle two degrees of freedom (`dof rx rz`) and no such roll, so a
// model trained on them finds every 3-DOF ankle unlikely: on Bandai-Namco, Meredith (PyMO)
// and ProAnimationBank walks the foot members scored -6 to -11 with it, -1 to -4 without.
// The cost: an ankle rolled over by a glitch is not seen.
inline bool DropsRoll(int joint) { return joint == kLMetatarsal || joint == kRMetatarsal; }

// The chain of joints from the root up the spine to the head, in order.
constexpr std::array<int, 6> kAxialChain = {kLowerBack, kUpperBack, kThorax, kLowerNeck, kUpperNeck, kHead};

// One frame on the canonical body: local rotations of the 18 joints (identity where the
// rig lacks a joint) and the root's pose in canonical world axes, in meters.
struct CanonicalFrame {
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> local;
  Eigen::Quaterniond root_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();  // meters
};

// The rotation whose columns are `primary` (normalized) and the part of `reference`
// perpendicular to it, then their cross product: a segment frame from its bone and a roll
// axis. `reference` must not be parallel to `primary` (callers choose a fallback).
Eigen::Matrix3d FrameFromAxes(const Eigen::Vector3d& primary, const Eigen::Vector3d& reference);

}  // namespace natmo
