// The pop test: one segment thrown off its path for one to five frames and back (a glitch,
// a marker swap, a bad key), which a person sees at once and which a 0.1-s window of a
// model that knows many people's motion can average away. For every canonical joint and
// every span of 1..kMaxSpan frames, the segment's direction (its T-pose bone direction
// turned by the joint's local rotation: where the segment points, which is what a viewer
// sees; a twist about the bone is not, and CMU's wrists flip theirs) is compared with the
// chord between the frames either side of the span. A pop moves every frame of the span
// off the chord and away from both of those frames, so the span's *least* distance from
// the three is the pop's size (a plateau): a joint turning round leaves the chord
// gradually, least at the span's ends, and a knee locking straight or a foot striking the
// floor stop on the frame after. What smooth motion allows, the acceleration just outside
// the span times kCurvatureAllowance (span + 1)^2 / 8, is taken off; the excess, in
// degrees, is the pop's size. Measured against the segment's own path, it does not depend
// on who moves or how (no model).
//
// Each joint keeps its largest pop. Capture has pops of its own, and not on every joint
// alike (CMU's wrists flip their hands, a femur flips once in a take), so the clip
// statistic (PopModel) weighs each joint's against the same joint's on the calibration
// clips, on a log scale: pops are heavy-tailed (most natural clips' under 2 degrees, a
// few at 50), and a z-score of the degrees themselves made the calibration clips' own
// tail the verdict's (docs/RESULTS.md, session 19).
//
// The form was chosen among five (rotation or direction; the span's largest or least
// distance from the chord; with or without the anchors) and its calibration among three
// on natmo-testset's clips of Bandai-Namco and CMU (docs/RESULTS.md, session 19).
//
// Streaming: the last kMaxSpan + 6 directions and accelerations per joint and each
// joint's best span so far; O(joints x kMaxSpan^2) per frame at worst (a span stops
// reading frames once it cannot beat its joint's best), the spans that end at the last
// two frames finished in Get().
//
// At the clip's own rate too (SourceRatePopAccumulator), when it is faster than the
// features' 30 Hz: a glitch of one to three 120-Hz frames falls between the every-fourth
// frames the features sample more often than not, and no 30-Hz statistic sees it, where a
// person watching at the capture rate does (and so does any resampling at another phase).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/common/status.h"
#include "core/features/features.h"
#include "core/motion/motion.h"
#include "core/retarget/retarget.h"

namespace natmo {

struct PopSpan {
  double excess_deg = 0.0;  // 0: no span yet (before four frames), or none above the allowance
  int frame = -1;           // the span's first frame (30 Hz)
  int frames = 0;           // its length
};

struct Pop {
  std::array<PopSpan, kNumCanonicalJoints> joints;  // each joint's largest pop
  // The largest over joints, in degrees, and its joint (-1: none).
  int Largest() const;
  // Each joint keeps the larger span of this and `other` (the source rate's pops, in 30-Hz
  // frames, merged into the 30-Hz ones).
  void KeepLarger(const Pop& other);
};

class PopAccumulator {
 public:
  static constexpr int kMaxSpan = 5;  // the longest glitch both test-set generators make
  // Smooth motion's distance from the chord is at most acceleration x (span + 1)^2 / 8;
  // the acceleration is read a frame away from the span and changes in between.
  static constexpr double kCurvatureAllowance = 1.5;

  // Feature rows in frame order (pieces concatenated in time), at kFeatureRate.
  void Add(const FeatureRow& row);
  void Add(const FeatureSequence& seq);
  // Canonical frames in order, at any rate (spans and frames count these frames).
  void Add(const CanonicalFrame& frame);
  Pop Get() const;

 private:
  // Frame t's directions are in; evaluates the spans that now can be.
  void Advance(int t);
  static constexpr int kRing = kMaxSpan + 6;  // frames a-2 .. b+2 of the longest span
  const Eigen::Vector3f& direction(int frame, int joint) const { return directions_[frame % kRing][joint]; }
  // |second difference| of the direction ending at `frame` (frame >= 2): the acceleration
  // each span reads beside it, once per frame instead of once per span.
  float acceleration(int frame, int joint) const { return accelerations_[frame % kRing][joint]; }
  // The spans of every length whose after-anchor is frame b (the first frame after the
  // span), reading frames up to `last` only.
  void Evaluate(int b, int last, Pop* best) const;

  int frames_ = 0;
  std::array<std::array<Eigen::Vector3f, kNumCanonicalJoints>, kRing> directions_;
  std::array<std::array<float, kNumCanonicalJoints>, kRing> accelerations_{};
  Pop best_;
};

// The pop test over the frames of a clip at its own rate, reported in 30-Hz frames (a
// span's first frame is the 30-Hz frame it falls in, its length at least one), so that it
// merges with the 30-Hz test's (Pop::KeepLarger). Models calibrated with it only
// (PopModel::source_rate): the calibration clips' own pops at their rate set its scale.
class SourceRatePopAccumulator {
 public:
  explicit SourceRatePopAccumulator(double rate) : rate_(rate) {}
  // Whether a clip at `rate` has frames the 30-Hz features do not sample.
  static bool Applies(double rate) { return rate > kFeatureRate * (1.0 + 1e-6); }
  void Add(const CanonicalFrame& frame) { pops_.Add(frame); }
  Pop Get() const;

 private:
  double rate_;
  PopAccumulator pops_;
};
// SourceRatePopAccumulator over `frames` at `rate`; no spans (every frame -1) when the rate
// is 30 Hz or slower.
Pop SourceRatePop(const std::vector<CanonicalFrame>& frames, double rate);

// A clip's canonical frames at the features' 30 Hz, and with `source_pop` its pops at its
// own rate (SourceRatePop) when it is faster. Then the retargeter runs once, over the
// clip's own frames, and those are resampled (ResampleCanonicalFrames, as streams are):
// the same frames as resampling the motion first wherever the rate is a multiple of 30 Hz,
// and what a stream of the clip gets at any other. Without `source_pop`, or at 30 Hz or
// slower: the motion resampled (Resample), then retargeted. Errors and warnings are
// Retargeter::Frames's.
Result<std::vector<CanonicalFrame>> CanonicalFramesAtFeatureRate(const Motion& motion, const Retargeter& rig,
                                                                 std::vector<std::string>* warnings, Pop* source_pop);

// The calibration of the clip statistic: each joint's largest pop on the calibration
// clips (trimmed mean and spread of Scale(degrees)), then the clip statistic's (the
// largest joint z). Empty: no pop test (files before it).
struct PopModel {
  // A pop a person sees: under 5 degrees of a segment's direction, a joint's pop counts as
  // no worse than the calibration clips' (its z capped at 0), however clean they are.
  // Chosen before any measurement: the test-set generators' glitches are 20-60 degrees.
  static constexpr double kVisiblePopDeg = 5.0;
  // Floors of the spreads: a clean database would otherwise make a pop just over the
  // visible floor a verdict (Scale units: 0.2 is ~1 degree near 0; then joint z units,
  // as coordination's).
  static constexpr double kMinJointSpread = 0.2;
  static constexpr double kMinClipSpread = 0.5;

  std::vector<double> joint_mean, joint_stddev;  // per canonical joint
  double clip_mean = 0.0, clip_stddev = 1.0;
  // Whether the pops of a clip faster than 30 Hz include its source rate's
  // (SourceRatePopAccumulator), as the calibration clips' did. False: files before it.
  bool source_rate = false;
  bool empty() const { return joint_mean.empty(); }
  // What the joint statistics are of: log(1 + pop / kVisiblePopDeg).
  static double Scale(double deg) { return std::log1p(std::max(deg, 0.0) / kVisiblePopDeg); }
  // The largest over joints of (Scale(pop) - joint mean) / joint spread, each capped at 0
  // under kVisiblePopDeg, and that joint (-1 when no joint has a span).
  double JointStatistic(const Pop& pop, int* joint) const;
};

}  // namespace natmo
