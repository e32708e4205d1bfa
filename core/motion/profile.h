// Skeleton profiles: a small JSON file that says, for one rig, what automatic mapping
// (core/retarget/joint_mapping.h) cannot: which joint plays a canonical role (a list of
// candidate names; null: the rig has none; unlisted: automatic), the length of a file unit,
// and the rig's T-pose where its zero pose is not one (`rest_rotations`: local rotations
// by joint name). Profiles ship embedded (profiles/*.json) and load from files.
//
// Model files of feature layout 1 (before the canonical body) also bind clips through the
// profile stored in them: its names and `reference_rotations` (ProfileMatch below).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/retarget/canonical_body.h"

namespace natmo {

struct SkeletonProfile {
  std::string name;
  std::string description;
  double meters_per_unit = 0.0;  // 0: take the skeleton's own (ASF units)
  std::vector<std::string> root_names;  // empty: automatic
  // Candidate joint names per canonical joint: nullopt = automatic, empty = the rig has none.
  std::array<std::optional<std::vector<std::string>>, kNumCanonicalJoints> joint_names;
  // Layout-1 models only: the rotation each canonical joint was measured from
  // (reference^-1 * local).
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> reference;
  // The rig's T-pose: local rotations by joint name, for rigs whose zero pose is not one.
  std::vector<std::pair<std::string, Eigen::Quaterniond>> rest_rotations;
  // True when the profile lists every canonical joint (or null): a layout-1 binding.
  bool complete() const;
  std::string json;  // the profile's own text, stored in model files
};

// A layout-1 binding: which skeleton joint plays each canonical role, by the profile's
// names alone; features read each joint's own local rotation (reference^-1 * local).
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

// Binds a complete `profile` to `skeleton` (layout-1 models, test-set recipes); NOT_FOUND
// listing every joint it lacks.
Result<ProfileMatch> MatchProfile(const SkeletonProfile& profile, const Skeleton& skeleton);
// The first built-in profile that fits; error names the closest profile and its missing joints.
Result<ProfileMatch> MatchAnyProfile(const Skeleton& skeleton);
// The built-in profile that carries rest rotations for this skeleton (every joint it names
// exists), or null: rigs whose zero pose is not a T-pose and whose T-pose natmo ships.
const SkeletonProfile* BuiltinRestProfile(const Skeleton& skeleton);

}  // namespace natmo
