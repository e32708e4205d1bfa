// Skeleton profiles: a small JSON file maps a skeleton's joint names onto the paper's
// 18 canonical joints and the root. Profiles ship embedded (profiles/*.json) and can be
// loaded from files. A canonical joint may be absent (null) for skeletons that lack it.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

// The paper's 18 joints (§3.1), in natmo's fixed feature order. Never reorder: model
// files index features by this order.
enum CanonicalJoint : int {
  kLowerBack, kUpperBack, kThorax, kLowerNeck, kUpperNeck, kHead,
  kLHumerus, kLRadius, kLWrist, kRHumerus, kRRadius, kRWrist,
  kLFemur, kLTibia, kLMetatarsal, kRFemur, kRTibia, kRMetatarsal,
};
constexpr int kNumCanonicalJoints = 18;
std::string_view CanonicalJointName(int joint);
// -1 if `name` is not a canonical joint name.
int CanonicalJointFromName(std::string_view name);

struct SkeletonProfile {
  std::string name;
  std::string description;
  double meters_per_unit = 0.0;  // 0: take the skeleton's own (ASF units)
  std::vector<std::string> root_names;
  // Candidate source-joint names per canonical joint; empty = absent in this skeleton family.
  std::array<std::vector<std::string>, kNumCanonicalJoints> joint_names;
  // Rotation each canonical joint is measured from (identity unless the profile says):
  // features use reference^-1 * local, keeping rotations near identity, on one half-sphere.
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> reference;
  std::string json;  // the profile's own text, stored in model files
};

// A profile bound to one skeleton: which skeleton joint plays each canonical role.
struct ProfileMatch {
  std::string profile_name;
  int root = -1;
  std::array<int, kNumCanonicalJoints> joints{};  // skeleton joint index, or -1 when absent
  double meters_per_unit = 1.0;
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> reference;
  bool present(int canonical) const { return joints[canonical] >= 0; }
};

Result<SkeletonProfile> ParseProfile(std::string_view json_text, const std::string& source);
// The profiles compiled into natmo (cmu-asf, cmu-bvh, bandai-namco).
const std::vector<SkeletonProfile>& BuiltinProfiles();
// A built-in profile by name, or a profile file by path.
Result<SkeletonProfile> FindProfile(const std::string& name_or_path);

// Binds `profile` to `skeleton`; NOT_FOUND listing every joint it lacks.
Result<ProfileMatch> MatchProfile(const SkeletonProfile& profile, const Skeleton& skeleton);
// The first built-in profile that fits; error names the closest profile and its missing joints.
Result<ProfileMatch> MatchAnyProfile(const Skeleton& skeleton);

}  // namespace natmo
