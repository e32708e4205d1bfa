// The burst statistic: a snap between poses makes most of the body accelerate at once.
// Per 30 Hz frame, each canonical joint's angular acceleration (the change of its
// frame-to-frame rotation step, rad/s^2) is compared with that joint's own typical level in
// the same clip (median + kFloor); the frame's share is the fraction of joints above
// kRatio times it. The clip statistic is the largest share less the median share. A
// splice blended over a few frames, a pop or a whole-body glitch lifts one frame's share
// towards 1; a performer or activity unlike the training data does not, because every
// joint is measured against the clip itself (no model). Natural motion has such frames
// too (a landing, a kick), so the ensemble does not judge on it alone: ClipScore::splice_z
// joins it with the dip test, which asks whether the models found the same clip unlikely
// somewhere (docs/DESIGN.md, "splice").
//
// Forward steps between successive rotations, not the features' central velocities: the
// central difference spreads a one-frame change over two frames and halves it (on the
// second judge's bad transitions, cross-generator AUC gain 0.008 against 0.018).
#pragma once

#include <array>
#include <vector>

#include "core/common/chunked_rows.h"
#include "core/features/features.h"

namespace natmo {

struct Burst {
  double statistic = 0.0;  // max share - median share; 0 before three frames
  int frame = -1;          // 30 Hz frame of the largest share (where the acceleration is centred)
  int joint = -1;          // canonical joint most above its own level there
  // Per 30 Hz frame (frame 0 and the last have none: 0), the joint most above its own
  // level and by how much (acceleration / level; over 1 is a burst): what names a joint
  // for a model whose members read only the whole body.
  std::vector<float> peak_ratio;
  std::vector<signed char> peak_joint;
  // The joint of the largest peak ratio over frames [first, last], if it is over 1; else -1.
  int JointNear(int first, int last) const;
  // The most jittery joint's white-noise amplitude, degrees: the RMS over frames of its
  // rotation's third difference (per axis), over sqrt(20), which is what white noise of
  // that standard deviation gives (fast motion adds to it: Bandai-Namco's natural clips read
  // a median 0.46 deg, CMU's 1.1). ClipScore::smoothness_z judges "too rough" only from
  // kVisibleJitterDeg.
  double jitter_deg = 0.0;
  int jitter_joint = -1;  // that joint (canonical), -1 before four frames
  double jitter_median_deg = 0.0;  // the same for the median joint
  // One joint at least kLocalJitterRatio times as jittery as the median joint: a limb's
  // noise (a marker, an edit), not the whole capture's. ClipScore::tempo_z judges "too fast"
  // from jitter that is visible (kVisibleJitterDeg) or local.
  static constexpr double kLocalJitterRatio = 3.0;
  bool JitterIsLocal() const { return jitter_deg > kLocalJitterRatio * jitter_median_deg; }
};

class BurstAccumulator {
 public:
  static constexpr double kRatio = 4.0;   // a joint bursts above 4x its typical acceleration
  static constexpr double kFloor = 3.0;   // rad/s^2 added to the median: still joints do not burst on noise
  // Jitter a person sees: about a degree (issue 29's perceptual floor). Below it the
  // smoothness test judges only "too smooth" (slowed, keyframed motion): sub-degree white
  // noise made natural clips "too rough" (testset2, natural 0.89 -> 0.95 at the EER threshold).
  static constexpr double kVisibleJitterDeg = 1.0;
  explicit BurstAccumulator(double frame_rate = kFeatureRate) : rate_(frame_rate), accelerations_(kNumCanonicalJoints) {}
  // Feature rows in frame order (pieces concatenated in time).
  void Add(const FeatureRow& row);
  void Add(const FeatureSequence& seq);
  // O(frames x joints) per call: the medians need every frame.
  Burst Get() const;
  // The acceleration history's memory (one float per joint and frame, a chunk at a time),
  // and what the next frame adds to it.
  size_t history_bytes() const { return accelerations_.allocated_bytes(); }
  size_t history_next_frame_bytes() const { return accelerations_.next_append_bytes(); }

 private:
  double rate_;
  int seen_ = 0;
  std::array<Eigen::Quaterniond, kNumCanonicalJoints> previous_rotation_;
  std::array<Eigen::Vector3d, kNumCanonicalJoints> previous_step_, previous_acceleration_;
  // Per joint, the sum of squared third differences (rad/frame) and how many.
  std::array<double, kNumCanonicalJoints> jerk_squares_{};
  int jerks_ = 0;
  // frames x joints |acceleration|, rad/s^2; row r is centred on frame r + 1.
  ChunkedRows<float> accelerations_;
};

}  // namespace natmo
