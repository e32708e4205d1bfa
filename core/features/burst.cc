#include "core/features/burst.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/common/rotation.h"

namespace natmo {
namespace {
// Rotation vector of a unit quaternion, the short way round (q and -q are one rotation).
Eigen::Vector3d ShortRotationVector(const Eigen::Quaterniond& q) {
  const Eigen::Quaterniond h = ToUpperHemisphere(q);
  const double s = h.vec().norm();
  if (s < 1e-12) return Eigen::Vector3d::Zero();
  return h.vec() / s * (2.0 * std::atan2(s, h.w()));
}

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
    if (seen_ >= 1) step[j] = ShortRotationVector(previous_rotation_[j].conjugate() * q) * rate_;
    previous_rotation_[j] = q;
  }
  if (seen_ >= 2) {
    float* out = accelerations_.Append();
    for (int j = 0; j < kNumCanonicalJoints; ++j) out[j] = static_cast<float>((step[j] - previous_step_[j]).norm() * rate_);
  }
  if (seen_ >= 1) previous_step_ = step;
  seen_ = std::min(seen_ + 1, 2);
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
  for (size_t r = 0; r < frames; ++r) {
    const float* a = accelerations_.row(r);
    int above = 0;
    for (int j = 0; j < kNumCanonicalJoints; ++j) above += a[j] > level[j];
    share[r] = static_cast<float>(above) / kNumCanonicalJoints;
    if (share[r] > share[best]) best = r;
  }
  const double top = share[best];
  out.statistic = top - Median(share);
  out.frame = static_cast<int>(best) + 1;
  double ratio = -1.0;
  const float* a = accelerations_.row(best);
  for (int j = 0; j < kNumCanonicalJoints; ++j)
    if (a[j] / level[j] > ratio) ratio = a[j] / level[j], out.joint = j;
  return out;
}

}  // namespace natmo
