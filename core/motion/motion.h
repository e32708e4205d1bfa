// The one representation of a clip in natmo: a skeleton and, per frame, every joint's
// local rotation (unit quaternion) and local translation. Parsers produce it, features
// consume it; nothing downstream sees a parser type (STYLE.md: raw -> validated -> runtime).
//
// Conventions (shared by ASF/AMC and BVH after reading):
//   W_j = W_parent(j) * rotation_j              world rotation of joint j
//   p_j = p_parent(j) + W_parent(j) * translation_j   world position of joint j's origin
// At rest every rotation is identity and translation_j = offset_j. For ASF skeletons the
// rotation is the bone's C*M*C^-1 (its axis frame C folded in), so offsets and rotations
// are in the rest-world frame exactly like BVH.
#pragma once

#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/common/rotation.h"
#include "core/common/status.h"

namespace natmo {

enum class SourceFormat { kUnknown, kBvh, kAsfAmc };
// "bvh", "asf/amc", ... for messages and `natmo inspect`.
std::string_view SourceFormatName(SourceFormat format);

// One degree of freedom as listed in the source file.
struct Channel {
  enum class Kind { kTranslation, kRotation };
  Kind kind;
  Axis axis;
  bool operator==(const Channel&) const = default;
};

struct Joint {
  std::string name;
  int parent = -1;  // index into Skeleton::joints; -1 only for the root (index 0)
  // Rest translation from the parent's origin, in the parent's frame.
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  // The segment this joint drives, from its origin to its end (BVH "End Site"; the ASF
  // bone vector direction*length). Present on leaves, and on every ASF bone.
  std::optional<Eigen::Vector3d> end_offset;
  // end_offset is natmo's guess (a scene file's leaf bone, along its rig's bone axis), not
  // the file's: a rest profile measured on the rig's own files does without it.
  bool end_offset_guessed = false;
  // Channels in file order. BVH rotation channels compose in this order; AMC dofs compose
  // in reverse order (Acclaim convention), see `source_format`.
  std::vector<Channel> channels;
  // ASF only: the bone's axis frame C (identity for BVH) and per-dof limits (file units).
  Eigen::Quaterniond axis_frame = Eigen::Quaterniond::Identity();
  std::vector<std::pair<double, double>> limits;
};

struct Skeleton {
  std::string name;
  SourceFormat source_format = SourceFormat::kUnknown;
  std::vector<Joint> joints;  // parents precede children; joints[0] is the root
  // Length of one file unit in meters, when the format says (ASF) or a profile does; 0 = unknown.
  double meters_per_unit = 0.0;
  // ASF header values kept so that a written ASF reproduces the original units.
  double asf_mass = 1.0;
  double asf_length = 1.0;
  bool asf_degrees = true;
  Eigen::Vector3d asf_root_position = Eigen::Vector3d::Zero();
  std::vector<Axis> asf_root_axis_order = {Axis::kX, Axis::kY, Axis::kZ};

  // Index of the joint called `name`, or -1.
  int FindJoint(std::string_view joint_name) const;
  // Children of joint j, in order.
  std::vector<int> Children(int j) const;
  int num_joints() const { return static_cast<int>(joints.size()); }
};

struct Motion {
  Skeleton skeleton;
  double frame_rate = 0.0;  // frames per second
  int num_frames = 0;
  // Frame-major: element [f * num_joints + j].
  std::vector<Eigen::Quaterniond> rotations;
  std::vector<Eigen::Vector3d> translations;
  // 1-based source line of each frame's first value, for error messages downstream; may be empty.
  std::vector<int> frame_lines;
  // What a reader tolerated and repaired (e.g. a truncated final frame), for the user to see.
  std::vector<std::string> warnings;
  // Values a reader found non-finite (NaN, infinity: keyframe tools write them when they
  // SLERP two identical keys), read as 0 and recorded where they stood. Whether one
  // matters depends on the joint: the retargeting stage refuses those that reach a
  // canonical joint and warns about the rest (core/retarget/retarget.h).
  struct NonFiniteValue {
    int frame = 0;
    int joint = 0;
    int line = 0;  // 1-based source line, 0 if unknown
  };
  std::vector<NonFiniteValue> nonfinite;

  const Eigen::Quaterniond& rotation(int frame, int joint) const {
    return rotations[static_cast<size_t>(frame) * skeleton.joints.size() + joint];
  }
  const Eigen::Vector3d& translation(int frame, int joint) const {
    return translations[static_cast<size_t>(frame) * skeleton.joints.size() + joint];
  }
  Eigen::Quaterniond& rotation(int frame, int joint) {
    return rotations[static_cast<size_t>(frame) * skeleton.joints.size() + joint];
  }
  Eigen::Vector3d& translation(int frame, int joint) {
    return translations[static_cast<size_t>(frame) * skeleton.joints.size() + joint];
  }
  double duration_seconds() const { return frame_rate > 0 ? num_frames / frame_rate : 0.0; }

  // Checks every invariant above (sizes, parents before children, unique names, finite
  // unit quaternions, finite translations, positive rate). Cost O(frames * joints).
  Status Validate() const;
};

// Empty frames sized for `skeleton`: identity rotations, translations = offsets.
Motion MakeRestMotion(const Skeleton& skeleton, double frame_rate, int num_frames);

// World positions of every joint's origin and world rotations at one frame.
void ForwardKinematics(const Motion& motion, int frame, std::vector<Eigen::Vector3d>* world_positions,
                       std::vector<Eigen::Quaterniond>* world_rotations);

// End of each joint's segment (origin + W * end_offset) where the joint has one, else its origin.
std::vector<Eigen::Vector3d> SegmentEnds(const Motion& motion, int frame);

}  // namespace natmo
