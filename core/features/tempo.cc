#include "core/features/tempo.h"

#include <algorithm>
#include <cmath>
#include <string>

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

int TempoModel::Nearest(const FeatureRow& row) const {
  const auto pose = row.segment<kPoseDims>(kRotationOffset);
  Eigen::Index best = 0;
  (centroids.rowwise() - pose).rowwise().squaredNorm().minCoeff(&best);
  return static_cast<int>(best);
}

double TempoModel::FrameZ(const FeatureRow& row, double log_omega) const {
  const int k = Nearest(row);
  return std::clamp((log_omega - mean[k]) / stddev[k], -kMaxZ, kMaxZ);
}

Status TempoModel::Validate() const {
  if (empty()) return Status::Ok();
  if (centroids.cols() != kPoseDims)
    return DataLoss("tempo model: centroids are " + std::to_string(centroids.cols()) + "-D, want " +
                    std::to_string(kPoseDims));
  if (mean.size() != centroids.rows() || stddev.size() != centroids.rows())
    return DataLoss("tempo model: " + std::to_string(centroids.rows()) + " clusters but " +
                    std::to_string(mean.size()) + " means and " + std::to_string(stddev.size()) + " spreads");
  if (!centroids.allFinite() || !mean.allFinite() || !stddev.allFinite() || !(stddev.minCoeff() > 0))
    return DataLoss("tempo model: non-finite statistics or a spread that is not positive");
  return Status::Ok();
}

std::optional<double> LogOmegaTracker::Add(const FeatureRow& row) {
  // Angular velocities in rad/s: the velocity quaternions span two frames.
  Eigen::Matrix<double, 3, kNumCanonicalJoints> v;
  for (int c = 0; c < kNumCanonicalJoints; ++c) v.col(c) = RotationVector(row, kVelocityOffset + 4 * c) * (rate_ / 2.0);
  std::optional<double> out;
  if (have_previous_) {
    const double speed = v.norm();
    const double acc = (v - previous_).norm() * rate_;
    // The offsets keep still frames finite and make them neither fast nor slow.
    out = std::log(acc + 0.01) - std::log(speed + 0.001);
  }
  previous_ = v;
  have_previous_ = true;
  return out;
}

void TempoAccumulator::Add(const FeatureRow& row) {
  const std::optional<double> lo = omega_.Add(row);
  if (!lo || !model_) return;
  z_sum_ += model_->FrameZ(row, *lo);
  ++frames_;
}

void TempoAccumulator::Add(const FeatureSequence& seq) {
  for (const auto& piece : seq.pieces)
    for (Eigen::Index t = 0; t < piece.data.rows(); ++t) Add(FeatureRow(piece.data.row(t)));
}

}  // namespace natmo
