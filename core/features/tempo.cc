#include "core/features/tempo.h"

#include <algorithm>
#include <cmath>

namespace natmo {
namespace {
// Rotation vector (axis * angle) of a unit quaternion stored at row[at..at+3] as (w, x, y, z).
Eigen::Vector3d RotationVector(const FeatureRow& row, int at) {
  const Eigen::Vector3d xyz(row[at + 1], row[at + 2], row[at + 3]);
  const double s = xyz.norm();
  if (s < 1e-12) return Eigen::Vector3d::Zero();
  return xyz / s * (2.0 * std::atan2(s, row[at]));
}
}  // namespace

void TempoAccumulator::Add(const FeatureRow& row) {
  // Angular velocities in rad/s: the velocity quaternions span two frames.
  Eigen::Matrix<double, 3, kNumCanonicalJoints + 1> v;
  for (int c = 0; c < kNumCanonicalJoints; ++c) v.col(c) = RotationVector(row, kVelocityOffset + 4 * c) * (rate_ / 2.0);
  v.col(kNumCanonicalJoints) = RotationVector(row, kRootAngularOffset) * (rate_ / 2.0);
  if (have_prev_) {
    const double vel = v.squaredNorm();
    const double acc = ((v - prev_) * rate_).squaredNorm();
    // Frames where almost nothing moves carry no timing information.
    if (vel > 1e-4 && acc > 0) log_omega_.push_back(0.5 * std::log(acc / vel));
  }
  prev_ = v;
  have_prev_ = true;
}

void TempoAccumulator::Add(const FeatureSequence& seq) {
  for (const auto& piece : seq.pieces)
    for (Eigen::Index t = 0; t < piece.data.rows(); ++t) Add(FeatureRow(piece.data.row(t)));
}

double TempoAccumulator::Statistic() const {
  if (log_omega_.size() < 3) return 0.0;
  std::vector<double> v = log_omega_;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace natmo
