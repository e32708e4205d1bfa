#include "core/retarget/canonical_body.h"

#include <cassert>
#include <cmath>

namespace natmo {
namespace {

constexpr std::array<std::string_view, kNumCanonicalJoints> kNames = {
    "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head",
    "lhumerus",  "lradius",   "lwrist", "rhumerus",  "rradius",   "rwrist",
    "lfemur",    "ltibia",    "lmetatarsal", "rfemur", "rtibia",  "rmetatarsal"};

constexpr std::array<int, kNumCanonicalJoints> kParents = {
    kCanonicalRoot, kLowerBack, kUpperBack, kThorax, kLowerNeck, kUpperNeck,
    kThorax,        kLHumerus,  kLRadius,   kThorax, kRHumerus,  kRRadius,
    kCanonicalRoot, kLFemur,    kLTibia,    kCanonicalRoot, kRFemur, kRTibia};

bool IsLeftArm(int j) { return j == kLHumerus || j == kLRadius || j == kLWrist; }
bool IsRightArm(int j) { return j == kRHumerus || j == kRRadius || j == kRWrist; }
bool IsFoot(int j) { return j == kLMetatarsal || j == kRMetatarsal; }
bool IsLeg(int j) { return j == kLFemur || j == kLTibia || j == kRFemur || j == kRTibia; }

}  // namespace

std::string_view CanonicalJointName(int joint) {
  return joint >= 0 && joint < kNumCanonicalJoints ? kNames[joint] : std::string_view("?");
}

int CanonicalJointFromName(std::string_view name) {
  for (int i = 0; i < kNumCanonicalJoints; ++i)
    if (kNames[i] == name) return i;
  return -1;
}

int CanonicalParent(int joint) {
  assert(joint >= 0 && joint < kNumCanonicalJoints);
  return kParents[joint];
}

Eigen::Vector3d TPoseDirection(int joint) {
  if (IsLeftArm(joint)) return Eigen::Vector3d::UnitX();
  if (IsRightArm(joint)) return -Eigen::Vector3d::UnitX();
  if (IsLeg(joint)) return -Eigen::Vector3d::UnitY();
  if (IsFoot(joint)) return Eigen::Vector3d::UnitZ();
  return Eigen::Vector3d::UnitY();  // spine, neck, head
}

Eigen::Vector3d TwistReference(int joint) {
  if (IsLeftArm(joint) || IsRightArm(joint)) return Eigen::Vector3d::UnitZ();
  return Eigen::Vector3d::UnitX();
}

Eigen::Vector3d HingeAxis(int joint) {
  const auto asf_axis = [](double ax, double ay, double az) {  // C = Rz(az) Ry(ay) Rx(ax)
    const Eigen::Matrix3d c = (Eigen::AngleAxisd(az * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(ay * M_PI / 180, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(ax * M_PI / 180, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    return Eigen::Vector3d(c.col(0));
  };
  switch (joint) {
    case kLRadius: return asf_axis(180, -30, -90);
    case kRRadius: return asf_axis(180, 30, 90);
    case kLTibia:
    case kRTibia: return Eigen::Vector3d::UnitX();
    default: return Eigen::Vector3d::Zero();
  }
}

Eigen::Matrix3d FrameFromAxes(const Eigen::Vector3d& primary, const Eigen::Vector3d& reference) {
  const Eigen::Vector3d e1 = primary.normalized();
  const Eigen::Vector3d e2 = (reference - reference.dot(e1) * e1).normalized();
  Eigen::Matrix3d m;
  m.col(0) = e1;
  m.col(1) = e2;
  m.col(2) = e1.cross(e2);
  return m;
}

}  // namespace natmo
