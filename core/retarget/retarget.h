// The retargeting stage: any mapped humanoid skeleton's motion re-expressed on the canonical
// body (core/retarget/canonical_body.h) before features are computed. A frame's way:
//   Motion (a rig's local rotations) -> world rotations of the mapped joints (FK)
//   -> each canonical segment's frame  A_c = W_joint * K_c   (K_c: constant, from the rest pose)
//   -> canonical local rotations       L_c = A_parent^-1 * A_c
// so the same world motion gives the same features on any rig, whatever its rest pose,
// joint axes, units, Euler orders, extra joints (ignored) or missing ones (shared or absent).
//
// K_c comes from the rig's rest pose: the zero pose, or the T-pose a profile gives
// (`rest_rotations`). Where that is a T- or A-pose, each segment's rest frame is its bone
// direction with the roll axis of TwistReference() kept (exact for rest poses that differ
// from the T-pose by rotations about those axes: A-pose arms, bent knees, pointed feet).
// Where it is not (a zero pose of joint-oriented rigs, as Bandai-Namco's), the bone
// direction is still known from the offsets and the roll is estimated from the clip: each
// segment's roll offset makes the clip's mean canonical rotation untwisted.
//
// Two rules make the limbs' roll the body's, not the rig's. The elbows and knees are
// hinges (CMU's are exactly): their twist about their own bone moves into the segment
// below (pronation into the wrist), so the forearm's and shin's roll never matters. And
// with a clip, the upper arm's and thigh's roll is turned so that the clip's elbow and
// knee flex about the canonical hinges (HingeAxis) — from the motion, whatever the rest
// pose says. DESIGN.md says what each recovers and what a rig must provide.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "core/retarget/canonical_body.h"
#include "core/retarget/joint_mapping.h"

namespace natmo {

struct RetargetOptions {
  // A user's profile: joint names, units, rest rotations. Without one, a built-in profile
  // that carries rest rotations for the skeleton (Bandai-Namco), else automatic mapping.
  const SkeletonProfile* profile = nullptr;
  // Frames read from the clips to estimate rolls (evenly spaced over all of them).
  int sample_frames = 1500;
};

enum class RestSource {
  kZeroPose,   // the rig's zero pose is a T- or A-pose
  kProfile,    // a profile's rest rotations
  kEstimated,  // rolls estimated from the clip's motion
  kLegacy,     // a layout-1 profile binding (no canonical body)
};
std::string_view RestSourceName(RestSource source);

class Retargeter {
 public:
  // Maps `skeleton` and derives every segment's rest frame. A rig whose rest pose is not a
  // T- or A-pose needs `motion` (the clip itself) to estimate rolls from; without it the
  // result is FAILED_PRECONDITION naming the segment that is off. Cost O(joints^2), plus
  // O(frames * joints) when estimating.
  static Result<Retargeter> Create(const Skeleton& skeleton, const RetargetOptions& options = {},
                                   const Motion* motion = nullptr);
  // The same from many clips of one rig (`natmo rig-profile`): rolls from all of them.
  static Result<Retargeter> CreateFromClips(const Skeleton& skeleton, const RetargetOptions& options,
                                            const std::vector<const Motion*>& clips);
  // The rig's T-pose as local rotations of every joint: the pose in which every canonical
  // segment is in its T-pose frame; joints that play no canonical role keep their mean
  // rotation over `clips` (a clavicle, a toe). What `natmo rig-profile` writes into a
  // profile's rest_rotations, so that later clips of the rig bind without estimating.
  std::vector<Eigen::Quaterniond> TPose(const Skeleton& skeleton, const std::vector<const Motion*>& clips) const;
  // A layout-1 binding (model files before the canonical body): each canonical joint is one
  // skeleton joint's own local rotation, measured from the profile's reference.
  static Retargeter Legacy(const ProfileMatch& match);

  // One frame on the canonical body. `motion` must have the skeleton this was created for.
  // Thread-safe; allocates nothing but the FK scratch it is given.
  CanonicalFrame Frame(const Motion& motion, int frame) const;
  // Every frame. A non-finite value that a reader recorded (Motion::nonfinite) is an
  // INVALID_ARGUMENT naming the joint, frame and line if the joint reaches a canonical
  // joint; otherwise a warning appended to `warnings`.
  Result<std::vector<CanonicalFrame>> Frames(const Motion& motion, std::vector<std::string>* warnings = nullptr) const;

  // The inverse: the motion on this rig that puts the canonical body in `frames`, for
  // `skeleton` (the one this was created for) at `frame_rate`. Joints that carry a canonical
  // segment (and the root) get the rotation that gives it; every other joint keeps its zero
  // rotation (a clavicle, a toe, fingers), and translations their offsets, the root's
  // excepted. A joint that carries a run of shared canonical joints takes the run's
  // composite, so Frames() of the result splits it again in equal parts. INVALID_ARGUMENT
  // for a skeleton of another joint count or a layout-1 binding.
  Result<Motion> ToRig(const std::vector<CanonicalFrame>& frames, const Skeleton& skeleton, double frame_rate) const;

  const JointMapping& mapping() const { return mapping_; }
  // Canonical joints the rig has (its own or shared); members reading another go inactive.
  const std::array<bool, kNumCanonicalJoints>& present() const { return present_; }
  bool all_present() const;
  double meters_per_unit() const { return meters_per_unit_; }
  const std::string& units_source() const { return units_source_; }
  RestSource rest_source() const { return rest_source_; }
  const std::string& rest_detail() const { return rest_detail_; }
  // Skeleton joints whose values reach a canonical joint or the root (ancestors included).
  const std::vector<bool>& used_joints() const { return used_; }
  // K_c: the rig joint's frame <- the canonical segment frame (identity where absent).
  const Eigen::Quaterniond& segment_offset(int c) const { return offset_[c]; }

 private:
  // CreateFromClips with `profile` (the caller's, a built-in one found by the joints' names
  // (`builtin`), or none).
  static Result<Retargeter> Build(const Skeleton& skeleton, const RetargetOptions& options,
                                  const std::vector<const Motion*>& clips, const SkeletonProfile* profile, bool builtin);
  Retargeter() = default;
  void Plan(const Skeleton& skeleton);
  CanonicalFrame LegacyFrame(const Motion& motion, int frame) const;
  // World rotations of the FK slots for one frame (rig world).
  void WorldRotations(const Motion& motion, int frame, std::vector<Eigen::Quaterniond>* w,
                      std::vector<Eigen::Vector3d>* p) const;
  // The canonical locals and each segment's frame (rig world) from the slots' world
  // rotations: the one place the shares and the hinges' twist rule are applied.
  void Compose(const std::vector<Eigen::Quaterniond>& w, CanonicalFrame* out,
               std::array<Eigen::Quaterniond, kNumCanonicalJoints>* segments) const;
  // Rolls from the clip (sampled frames' slot rotations): every present segment untwisted
  // on average (`untwist`, for estimated rest poses), then the upper arms' and thighs'
  // rolls turned so the elbows and knees flex about the canonical hinges. Returns notes.
  std::string RefineRolls(const std::vector<std::vector<Eigen::Quaterniond>>& samples, bool untwist);
  // For each of `joints` rig joints, the canonical joint whose segment offset it carries: a
  // shared run's first joint (where Compose keeps the run's offset); -1 for none.
  std::vector<int> CarriedSegments(int joints) const;

  JointMapping mapping_;
  std::array<bool, kNumCanonicalJoints> present_{};
  double meters_per_unit_ = 1.0;
  std::string units_source_;
  RestSource rest_source_ = RestSource::kZeroPose;
  std::string rest_detail_;
  // Canonical world <- rig world (columns: the rig's left, up and forward).
  Eigen::Quaterniond body_ = Eigen::Quaterniond::Identity();
  Eigen::Quaterniond root_offset_ = Eigen::Quaterniond::Identity();
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> offset_;
  // How many canonical joints (this one and those after it on the axial chain) read one rig
  // joint and share its rotation; 0 for the others of such a run and for absent joints.
  std::array<int, kNumCanonicalJoints> share_count_{};
  // Segments that keep only their swing: hinges whose twist moves into their (present)
  // child, and the feet, whose roll is dropped.
  std::array<bool, kNumCanonicalJoints> move_twist_{};
  // FK plan: the joints frames need, parents first, with their parent's slot (-1: none).
  std::vector<int> fk_joints_, fk_parent_slot_;
  std::vector<int> slot_of_;  // skeleton joint -> slot in fk_joints_, or -1
  std::vector<bool> used_;
  std::vector<std::string> joint_names_;
  bool legacy_ = false;
  ProfileMatch legacy_match_;
};

}  // namespace natmo
