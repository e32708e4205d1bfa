// The 26 feature groups of §4 and Figure 2, defined once: 18 joints (rotation +
// velocity, 8-D), the root (linear + angular velocity, 7-D), six limbs (two arms, two
// legs, head-neck: 24-D each; torso + root: 31-D) and the full-body pose (72-D, no
// velocities). Group ids index ensemble members; never reorder.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include <array>

#include "core/retarget/canonical_body.h"

namespace natmo {

enum class GroupKind { kJoint, kRoot, kLimb, kFullBody };
std::string_view GroupKindName(GroupKind kind);

struct FeatureGroup {
  int id;
  std::string name;       // "lhumerus", "root", "left_arm", "full_body", ...
  GroupKind kind;
  std::vector<int> joints;  // canonical joints it covers (empty for the root group)
  bool has_root = false;
  std::vector<int> columns;  // indices into the 151-D feature row
};

constexpr int kNumGroups = 26;
const std::vector<FeatureGroup>& FeatureGroups();
// -1 when `name` is not a group name.
int FindGroup(std::string_view name);

// rows x group.columns.size() slice of a T x 151 feature matrix.
Eigen::MatrixXd SelectColumns(const Eigen::MatrixXd& features, const std::vector<int>& columns);

// A group that reads a joint the rig lacks (its identity rotation is no motion of the
// body) has its ensemble member off for that rig; the root group is always on.
bool GroupIsActive(const FeatureGroup& group, const std::array<bool, kNumCanonicalJoints>& present);

}  // namespace natmo
