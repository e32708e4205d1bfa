#include "core/features/groups.h"

#include "core/features/features.h"

namespace natmo {

std::string_view GroupKindName(GroupKind kind) {
  switch (kind) {
    case GroupKind::kJoint: return "joint";
    case GroupKind::kRoot: return "root";
    case GroupKind::kLimb: return "limb";
    case GroupKind::kFullBody: return "full_body";
  }
  return "?";
}

namespace {

void AddJoint(int c, bool with_velocity, std::vector<int>* cols) {
  for (int k = 0; k < 4; ++k) cols->push_back(kRotationOffset + 4 * c + k);
  if (with_velocity)
    for (int k = 0; k < 4; ++k) cols->push_back(kVelocityOffset + 4 * c + k);
}

void AddRoot(std::vector<int>* cols) {
  for (int k = 0; k < 3; ++k) cols->push_back(kRootLinearOffset + k);
  for (int k = 0; k < 4; ++k) cols->push_back(kRootAngularOffset + k);
}

std::vector<FeatureGroup> BuildGroups() {
  std::vector<FeatureGroup> g;
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    FeatureGroup fg{static_cast<int>(g.size()), std::string(CanonicalJointName(c)), GroupKind::kJoint, {c}, false, {}};
    AddJoint(c, true, &fg.columns);
    g.push_back(fg);
  }
  {
    FeatureGroup root{static_cast<int>(g.size()), "root", GroupKind::kRoot, {}, true, {}};
    AddRoot(&root.columns);
    g.push_back(root);
  }
  auto limb = [&](std::string name, std::vector<int> joints, bool root) {
    FeatureGroup fg{static_cast<int>(g.size()), std::move(name), GroupKind::kLimb, joints, root, {}};
    for (int c : joints) AddJoint(c, true, &fg.columns);
    if (root) AddRoot(&fg.columns);
    g.push_back(fg);
  };
  limb("left_arm", {kLHumerus, kLRadius, kLWrist}, false);
  limb("right_arm", {kRHumerus, kRRadius, kRWrist}, false);
  limb("left_leg", {kLFemur, kLTibia, kLMetatarsal}, false);
  limb("right_leg", {kRFemur, kRTibia, kRMetatarsal}, false);
  limb("head_neck", {kHead, kUpperNeck, kLowerNeck}, false);
  limb("torso_root", {kThorax, kUpperBack, kLowerBack}, true);
  FeatureGroup full{static_cast<int>(g.size()), "full_body", GroupKind::kFullBody, {}, false, {}};
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    full.joints.push_back(c);
    AddJoint(c, false, &full.columns);
  }
  g.push_back(full);
  return g;
}

}  // namespace

const std::vector<FeatureGroup>& FeatureGroups() {
  static const std::vector<FeatureGroup> groups = BuildGroups();
  return groups;
}

int FindGroup(std::string_view name) {
  for (const auto& g : FeatureGroups())
    if (g.name == name) return g.id;
  return -1;
}

Eigen::MatrixXd SelectColumns(const Eigen::MatrixXd& features, const std::vector<int>& columns) {
  Eigen::MatrixXd out(features.rows(), static_cast<Eigen::Index>(columns.size()));
  for (size_t k = 0; k < columns.size(); ++k) out.col(static_cast<Eigen::Index>(k)) = features.col(columns[k]);
  return out;
}

bool GroupIsActive(const FeatureGroup& group, const std::array<bool, kNumCanonicalJoints>& present) {
  for (int c : group.joints)
    if (!present[c]) return false;
  return true;
}

}  // namespace natmo
