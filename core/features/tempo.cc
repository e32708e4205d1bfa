#include "core/features/tempo.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/common/rotation.h"
#include "core/models/param_checks.h"

namespace natmo {
namespace {
// Rotation vector of the unit quaternion stored at row[at..at+3] as (w, x, y, z).
Eigen::Vector3d RotationVector(const FeatureRow& row, int at) {
  return natmo::RotationVector(Eigen::Quaterniond(row[at], row[at + 1], row[at + 2], row[at + 3]));
}
}  // namespace

void TempoModel::Prepare() {
  half_norms_ = 0.5 * centroids.rowwise().squaredNorm();
}

int TempoModel::Nearest(const FeatureRow& row) const {
  const Eigen::Matrix<double, kPoseDims, 1> pose = row.segment<kPoseDims>(kRotationOffset).transpose();
  // Fixed capacity: no allocation per frame on the streaming path.
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxClusters, 1> distance(centroids.rows());
  distance.noalias() = centroids * pose;
  Eigen::Index best = 0;
  if (half_norms_.size() == centroids.rows())
    (half_norms_ - distance).minCoeff(&best);
  else  // Prepare() was not called (a model built by hand): the same answer, slower
    (0.5 * centroids.rowwise().squaredNorm() - distance).minCoeff(&best);
  return static_cast<int>(best);
}

double TempoModel::FrameZ(int k, double log_omega) const {
  return std::clamp((log_omega - mean[k]) / stddev[k], -kMaxZ, kMaxZ);
}

Status TempoModel::Validate() const {
  if (empty()) return Status::Ok();
  if (centroids.rows() > kMaxClusters)
    return DataLoss("tempo model: " + std::to_string(centroids.rows()) + " clusters, at most " +
                    std::to_string(kMaxClusters));
  if (centroids.cols() != kPoseDims)
    return DataLoss("tempo model: centroids are " + std::to_string(centroids.cols()) + "-D, want " +
                    std::to_string(kPoseDims));
  if (mean.size() != centroids.rows() || stddev.size() != centroids.rows())
    return DataLoss("tempo model: " + std::to_string(centroids.rows()) + " clusters but " +
                    std::to_string(mean.size()) + " means and " + std::to_string(stddev.size()) + " spreads");
  if (!centroids.allFinite() || !mean.allFinite() || !stddev.allFinite() || !(stddev.minCoeff() > 0))
    return DataLoss("tempo model: non-finite statistics or a spread that is not positive");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(centroids, "tempo model: centroid"));
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(mean, "tempo model: mean"));
  return CheckVariances(stddev, "tempo model: spread");
}

std::optional<TempoSample> LogOmegaTracker::Add(const FeatureRow& row) {
  // Angular velocities in rad/s: the velocity quaternions span two frames.
  Eigen::Matrix<double, 3, kNumCanonicalJoints> v;
  for (int c = 0; c < kNumCanonicalJoints; ++c) v.col(c) = RotationVector(row, kVelocityOffset + 4 * c) * (rate_ / 2.0);
  std::optional<TempoSample> out;
  if (seen_ >= 1) {
    const double speed = v.norm();
    const Eigen::Matrix<double, 3, kNumCanonicalJoints> a = (v - previous_) * rate_;
    const double acc = a.norm();
    // The offsets keep still frames finite and make them neither fast nor slow.
    out = TempoSample{std::log(acc + 0.01) - std::log(speed + 0.001), speed, std::nullopt};
    if (seen_ >= 2) out->log_roughness = std::log((a - previous_acceleration_).norm() * rate_ + 0.1) - std::log(acc + 0.01);
    previous_acceleration_ = a;
  }
  previous_ = v;
  seen_ = std::min(seen_ + 1, 2);
  return out;
}

void TempoAccumulator::Add(const FeatureRow& row, int cluster) {
  const std::optional<TempoSample> sample = omega_.Add(row);
  if (!sample) return;
  const double weight = sample->speed / (sample->speed + kHalfWeightSpeed);
  if (sample->log_roughness) {
    rough_sum_ += weight * *sample->log_roughness;
    rough_weight_sum_ += weight;
  }
  if (!model_) return;
  z_sum_ += weight * model_->FrameZ(cluster, sample->log_omega);
  weight_sum_ += weight;
  ++frames_;
}

void TempoAccumulator::Add(const FeatureSequence& seq) {
  ForEachRow(seq, [this](const FeatureRow& row) { Add(row); });
}

}  // namespace natmo
