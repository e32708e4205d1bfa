// The same motion on other rigs: test fixtures for the retargeting stage, written from a
// CMU clip's motion record alone (its forward kinematics), never through natmo's readers
// or its retargeting. Every rig joint follows one CMU joint: its world position is that
// joint's, its world rotation that joint's times a constant (the rig's own rest frame), so
// the rig's world joint positions equal the clip's. Where a rig has fewer joints than CMU,
// its joint follows the top of the joints it spans, and the children it carries get
// position channels (the span bends, the rig's segment does not), which keeps their
// positions exact too.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

enum class ForeignRig {
  // Mixamo names ("mixamorig:LeftUpLeg"), centimetres, XYZ channels, CMU's rest pose.
  kMixamoCentimetres,
  // An A-pose (arms 40 degrees down about the forward axis) with knees bent 15 degrees
  // (thighs forward, shins back), 3ds Max Biped names, metres, YXZ channels.
  kAPoseBentKneesMetres,
  // One spine joint where CMU has three (at the chest) and one neck joint where it has two
  // (at the neck's base), plus fingers, a thumb, leaf twist joints on the arm segments,
  // Unity names, millimetres, YZX channels.
  kFewerJointsFingersTwists,
  // Unreal names (root, pelvis, spine_01..03, neck_01..02, thigh_l, calf_l, ball_l, IK
  // bones under the root), centimetres, ZYX channels, and a joint-oriented zero pose:
  // every bone along its joint's +X with an arbitrary roll, so the zero pose is no body
  // pose at all (as Bandai-Namco's is not).
  kUnrealJointOriented,
};
constexpr ForeignRig kForeignRigs[] = {ForeignRig::kMixamoCentimetres, ForeignRig::kAPoseBentKneesMetres,
                                       ForeignRig::kFewerJointsFingersTwists, ForeignRig::kUnrealJointOriented};
std::string_view ForeignRigName(ForeignRig rig);

// Which canonical joints the rig merges (their rotation is shared, not the clip's own),
// and the joints that hang from a merged run: a run's one bone lies along the chord of
// the segments it spans, so the joint below it is measured from that chord's frame, a
// constant rotation away from the clip's (the head below the neck run).
std::vector<int> MergedCanonicalJoints(ForeignRig rig);

struct ForeignClip {
  Motion motion;  // a BVH skeleton and frames (WriteBvh writes it)
  // For each rig joint, the source joint whose world position it has (-1: none: the static
  // "root" of the Unreal rig, at the origin, and joints placed between two source joints).
  std::vector<int> source_joint;
  // Length of one rig unit in meters.
  double meters_per_unit = 1.0;
};

// `source` must be a CMU ASF/AMC clip (its joint names); INVALID_ARGUMENT naming the joint
// it lacks otherwise.
Result<ForeignClip> ReexpressOnRig(const Motion& source, ForeignRig rig);

}  // namespace natmo
