#include "core/features/burst.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/common/rotation.h"

namespace natmo {
namespace {
double Median(std::vector<float>& v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}
}  // namespace

void BurstAccumulator::Add(const FeatureRow& row) {
  std::array<Eigen::Vector3d, kNumCanonicalJoints> step;
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    const int at = kRotationOffset + 4 * j;
    const Eigen::Quaterniond q(row[at], row[at + 1], row[at + 2], row[at + 3]);
    // The step in the joint's own frame, in rad/s.
    if (seen_ >= 1) step[j] = RotationVector(previous_rotation_[j].conjugate() * q) * rate_;
    previous_rotation_[j] = q;
  }
  if (seen_ >= 2) {
    float* out = accelerations_.Append();
    const double per_frame3 = 1.0 / (rate_ * rate_ * rate_);  // rad/s^3 -> rad per frame
    for (int j = 0; j < kNumCanonicalJoints; ++j) {
      const Eigen::Vector3d a = (step[j] - previous_step_[j]) * rate_;
      out[j] = static_cast<float>(a.norm());
      if (seen_ >= 3) jerk_squares_[j] += ((a - previous_acceleration_[j]) * rate_ * per_frame3).squaredNorm();
      previous_acceleration_[j] = a;
    }
    if (seen_ >= 3) ++jerks_;
  }
  if (seen_ >= 1) previous_step_ = step;
  seen_ = std::min(seen_ + 1, 3);
}

void BurstAccumulator::Add(const FeatureSequence& seq) {
  ForEachRow(seq, [this](const FeatureRow& row) { Add(row); });
}

Burst BurstAccumulator::Get() const {
  Burst out;
  const size_t frames = accelerations_.rows();
  if (frames == 0) return out;
  std::array<double, kNumCanonicalJoints> level;
  std::vector<float> column(frames);
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    for (size_t r = 0; r < frames; ++r) column[r] = accelerations_.row(r)[j];
    level[j] = kRatio * (Median(column) + kFloor);
  }
  std::vector<float> share(frames);
  size_t best = 0;
  out.peak_ratio.assign(frames + 2, 0.0f);
  out.peak_joint.assign(frames + 2, -1);
  for (size_t r = 0; r < frames; ++r) {
    const float* a = accelerations_.row(r);
    int above = 0;
    for (int j = 0; j < kNumCanonicalJoints; ++j) {
      above += a[j] > level[j];
      const float ratio = static_cast<float>(a[j] / level[j]);
      if (ratio > out.peak_ratio[r + 1]) out.peak_ratio[r + 1] = ratio, out.peak_joint[r + 1] = static_cast<signed char>(j);
    }
    share[r] = static_cast<float>(above) / kNumCanonicalJoints;
    if (share[r] > share[best]) best = r;
  }
  const double top = share[best];
  out.statistic = top - Median(share);
  out.frame = static_cast<int>(best) + 1;
  out.joint = out.peak_joint[best + 1];
  if (jerks_ > 0) {
    const auto worst = std::max_element(jerk_squares_.begin(), jerk_squares_.end());
    out.jitter_deg = std::sqrt(*worst / (3.0 * jerks_) / 20.0) * kRadToDeg;
    out.jitter_joint = static_cast<int>(worst - jerk_squares_.begin());
    std::array<double, kNumCanonicalJoints> sorted = jerk_squares_;
    std::nth_element(sorted.begin(), sorted.begin() + kNumCanonicalJoints / 2, sorted.end());
    out.jitter_median_deg = std::sqrt(sorted[kNumCanonicalJoints / 2] / (3.0 * jerks_) / 20.0) * kRadToDeg;
  }
  return out;
}

int Burst::JointNear(int first, int last) const {
  int best = -1;
  float ratio = 1.0f;
  for (int t = std::max(first, 0); t <= last && t < static_cast<int>(peak_ratio.size()); ++t)
    if (peak_ratio[t] > ratio) ratio = peak_ratio[t], best = peak_joint[t];
  return best;
}

}  // namespace natmo
