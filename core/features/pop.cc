#include "core/features/pop.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "core/common/rotation.h"
#include "core/motion/resample.h"
#include "core/retarget/canonical_body.h"

namespace natmo {
namespace {
const std::array<Eigen::Vector3d, kNumCanonicalJoints>& BoneDirections() {
  static const auto* directions = [] {
    auto* d = new std::array<Eigen::Vector3d, kNumCanonicalJoints>;
    for (int j = 0; j < kNumCanonicalJoints; ++j) (*d)[j] = TPoseDirection(j);
    return d;
  }();
  return *directions;
}
}  // namespace

void PopAccumulator::Add(const FeatureRow& row) {
  const int t = frames_++;
  const auto& bones = BoneDirections();
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    const int at = kRotationOffset + 4 * j;
    const Eigen::Quaterniond q(row[at], row[at + 1], row[at + 2], row[at + 3]);
    directions_[t % kRing][j] = (q * bones[j]).cast<float>();
  }
  Advance(t);
}

void PopAccumulator::Add(const CanonicalFrame& frame) {
  const int t = frames_++;
  const auto& bones = BoneDirections();
  // The feature row's rotation up to sign, which a direction does not see.
  for (int j = 0; j < kNumCanonicalJoints; ++j) directions_[t % kRing][j] = (frame.local[j].normalized() * bones[j]).cast<float>();
  Advance(t);
}

void PopAccumulator::Advance(int t) {
  if (t >= 2)
    for (int j = 0; j < kNumCanonicalJoints; ++j)
      accelerations_[t % kRing][j] = (direction(t, j) - 2 * direction(t - 1, j) + direction(t - 2, j)).norm();
  // The spans whose after-anchor is frame t - 2 now have the acceleration after it.
  if (t >= 2) Evaluate(t - 2, t, &best_);
}

void PopAccumulator::Add(const FeatureSequence& seq) {
  ForEachRow(seq, [this](const FeatureRow& row) { Add(row); });
}

void PopAccumulator::Evaluate(int b, int last, Pop* best) const {
  for (int n = 1; n <= kMaxSpan; ++n) {
    const int a = b - n - 1;  // the anchor before the span; the span is frames a+1 .. b-1
    if (a < 0) break;
    const bool before = a >= 2;        // frames a-2 .. a
    const bool after = b + 2 <= last;  // frames b .. b+2
    if (!before && !after) continue;
    const float allowance = static_cast<float>(kCurvatureAllowance * (n + 1) * (n + 1) / 8.0);
    for (int j = 0; j < kNumCanonicalJoints; ++j) {
      const Eigen::Vector3f& ua = direction(a, j);
      const Eigen::Vector3f& ub = direction(b, j);
      float acceleration = 0.0f;
      if (before) acceleration = this->acceleration(a, j);
      if (after) acceleration = std::max(acceleration, this->acceleration(b + 2, j));
      const auto excess = [&](float least) { return (std::sqrt(least) - allowance * acceleration) * kRadToDeg; };
      // The least distance only falls frame by frame: once the span cannot beat the joint's
      // best, its other frames are not read (most spans of smooth motion stop at the first;
      // the result is the same).
      const double to_beat = best->joints[j].excess_deg;
      const Eigen::Vector3f chord = ub - ua;
      float least = std::numeric_limits<float>::infinity();
      for (int k = 1; k <= n && excess(least) > to_beat; ++k) {
        // Off the chord, and away from both anchors: a pop leaves and comes back; a knee
        // that locks straight leaves the chord but sits on its after-anchor.
        const Eigen::Vector3f& u = direction(a + k, j);
        least = std::min({least, (u - ua - chord * (static_cast<float>(k) / (n + 1))).squaredNorm(),
                          (u - ua).squaredNorm(), (u - ub).squaredNorm()});
      }
      if (excess(least) > to_beat) best->joints[j] = PopSpan{excess(least), a + 1, n};
    }
  }
}

Pop PopAccumulator::Get() const {
  Pop out = best_;
  // The spans whose after-anchor is one of the last two frames, with the acceleration
  // before them only.
  for (int b = std::max(frames_ - 2, 0); b < frames_; ++b) Evaluate(b, frames_ - 1, &out);
  return out;
}

int Pop::Largest() const {
  int best = -1;
  for (int j = 0; j < kNumCanonicalJoints; ++j)
    if (joints[j].frame >= 0 && (best < 0 || joints[j].excess_deg > joints[best].excess_deg)) best = j;
  return best;
}

void Pop::KeepLarger(const Pop& other) {
  for (int j = 0; j < kNumCanonicalJoints; ++j)
    if (other.joints[j].frame >= 0 && (joints[j].frame < 0 || other.joints[j].excess_deg > joints[j].excess_deg))
      joints[j] = other.joints[j];
}

Pop SourceRatePopAccumulator::Get() const {
  Pop out = pops_.Get();
  const double to_30hz = kFeatureRate / rate_;
  for (PopSpan& span : out.joints) {
    if (span.frame < 0) continue;
    const int first = static_cast<int>(std::floor(span.frame * to_30hz + 1e-9));
    const int end = static_cast<int>(std::ceil((span.frame + span.frames) * to_30hz - 1e-9));
    span.frame = first;
    span.frames = std::max(1, end - first);
  }
  return out;
}

Pop SourceRatePop(const std::vector<CanonicalFrame>& frames, double rate) {
  if (!SourceRatePopAccumulator::Applies(rate)) return Pop();
  SourceRatePopAccumulator pops(rate);
  for (const CanonicalFrame& f : frames) pops.Add(f);
  return pops.Get();
}

Result<std::vector<CanonicalFrame>> CanonicalFramesAtFeatureRate(const Motion& motion, const Retargeter& rig,
                                                                 std::vector<std::string>* warnings, Pop* source_pop) {
  if (source_pop == nullptr || !SourceRatePopAccumulator::Applies(motion.frame_rate)) {
    NATMO_ASSIGN_OR_RETURN(const Motion at_rate, Resample(motion, kFeatureRate));
    return rig.Frames(at_rate, warnings);
  }
  NATMO_ASSIGN_OR_RETURN(const std::vector<CanonicalFrame> frames, rig.Frames(motion, warnings));
  *source_pop = SourceRatePop(frames, motion.frame_rate);
  return ResampleCanonicalFrames(frames, motion.frame_rate);
}

double PopModel::JointStatistic(const Pop& pop, int* joint) const {
  double worst = -std::numeric_limits<double>::infinity();
  *joint = -1;
  for (int j = 0; j < kNumCanonicalJoints && j < static_cast<int>(joint_mean.size()); ++j) {
    const PopSpan& span = pop.joints[j];
    if (span.frame < 0) continue;
    double z = (Scale(span.excess_deg) - joint_mean[j]) / joint_stddev[j];
    if (span.excess_deg < kVisiblePopDeg) z = std::min(z, 0.0);
    if (z > worst) worst = z, *joint = j;
  }
  return *joint < 0 ? 0.0 : worst;
}

}  // namespace natmo
