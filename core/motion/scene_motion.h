// What the keyframed-scene readers (glTF, FBX, Collada) share: a skeleton as scene nodes
// with a rest transform and sampled per-frame local transforms, turned into natmo's
// motion record (internal to core/motion).
//
// Scene nodes compose as world = parent_world * T(t) * R(q) * S(s). natmo's record wants
// every rest rotation identity and offsets in the rest's world frame, so rotations become
// W_rest_parent * q * W_rest^-1 and translations W_rest_parent * (accumulated scale * t);
// a node's scale is folded into its children's positions (uniform; a non-uniform scale is
// taken as its mean, with a warning).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

struct SceneTransform {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
};

struct SceneJoint {
  std::string name;
  int parent = -1;  // index into the joints (parents first); -1 for the skeleton's root
  SceneTransform rest;
  // Per frame; empty = the rest transform every frame (a node no channel animates).
  std::vector<SceneTransform> frames;
};

struct SceneSkeleton {
  std::vector<SceneJoint> joints;
  // The static transform of the nodes above the skeleton's root (an armature object's,
  // a scene's unit scale), applied to the root.
  SceneTransform above_root;
  int num_frames = 0;
  double frame_rate = 30.0;
  double meters_per_unit = 1.0;
  std::vector<std::string> warnings;
};

// A file's scene graph as the readers see it: every node (parents need not come first).
struct SceneNode {
  std::string name;
  int parent = -1;
  std::vector<int> children;
  SceneTransform rest;
  bool has_mesh = false;
  std::vector<SceneTransform> frames;  // sampled by the reader; empty = not animated
};

// The skeleton in a scene graph: `joints` (the nodes an animation moves and a skin binds)
// under their common ancestor, with their mesh-less descendants (end effectors). Joints
// in other trees than the one holding most of them (a prop) are left out. The ancestors
// above the common one fold into SceneSkeleton::above_root. INVALID_ARGUMENT naming
// `source` for cycles or shared children.
Result<SceneSkeleton> SelectSkeleton(const std::vector<SceneNode>& nodes, const std::vector<int>& joints,
                                     const std::string& source);

// The motion record of `scene`: BVH-like channels (positions on the root, and on any joint
// whose translation is animated). INVALID_ARGUMENT naming `source` if a transform is not
// finite or the skeleton is empty.
Result<Motion> MotionFromScene(const SceneSkeleton& scene, const std::string& source);

// The times at which to sample an animation of `duration` seconds at `rate` (from 0) for
// `animated_nodes` nodes. RESOURCE_EXHAUSTED naming `what` when the duration is over
// `max_seconds` (0 = no limit) or the samples would not fit natmo's caps (kMaxSampledFrames
// frames, kMaxSampledTransforms frames x nodes); INVALID_ARGUMENT for a rate that is not
// one (not finite, <= 0 or over 1,000 Hz) or a duration that is not finite.
constexpr long long kMaxSampledFrames = 2'000'000;
constexpr long long kMaxSampledTransforms = 40'000'000;  // ~3 GB of sampled transforms
Result<std::vector<double>> SampleTimes(double duration, double rate, int animated_nodes, double max_seconds,
                                        const std::string& what);

// A sample rate for keys spaced `interval` seconds apart (the median spacing): the keys'
// own rate snapped to a whole number when within 1%, 30 when the keys are too sparse or
// too dense to be frames (under 10 or over 1,000 per second).
double RateOfKeys(double interval);

// Whether a key at `key` (in any time unit) is the sample at `sample`: within the rounding of
// a 32-bit float at that time, or a thousandth of `spacing` (the keys' spacing there). glTF
// keeps key times as floats and assimp parses Collada's as floats, so a frame sampled at
// f / rate lands a rounding step off its key and would otherwise interpolate (5e-4 rad
// across a real CMU thumb's one-frame flip at 37 s).
bool KeyIsSample(double sample, double key, double spacing);

}  // namespace natmo
