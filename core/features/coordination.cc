#include "core/features/coordination.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace natmo {

double CoordinationModel::FrameResidual(size_t s, int k, const FeatureRow& row) const {
  const Joint& j = joints[s];
  Eigen::Matrix<double, kInputs, 1> x;
  int at = 0;
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    if (c == j.canonical) continue;
    x.segment<4>(at) = row.segment<4>(kRotationOffset + 4 * c).transpose();
    at += 4;
  }
  x[kInputs - 1] = 1.0;
  const Eigen::Vector4d r =
      row.segment<4>(kRotationOffset + 4 * j.canonical).transpose() - j.weights.middleRows<4>(4 * k) * x;
  return std::log1p(r.dot(j.inverse_covariance.middleRows<4>(4 * k) * r));
}

Status CoordinationModel::Validate(int clusters) const {
  if (empty()) return Status::Ok();
  if (window_frames < 1) return DataLoss("coordination model: window of " + std::to_string(window_frames) + " frames");
  for (const Joint& j : joints) {
    const std::string what = "coordination model, joint " + std::to_string(j.canonical);
    if (j.canonical < 0 || j.canonical >= kNumCanonicalJoints) return DataLoss(what + ": not a canonical joint");
    if (j.weights.rows() != 4 * clusters || j.weights.cols() != kInputs || j.inverse_covariance.rows() != 4 * clusters ||
        j.inverse_covariance.cols() != 4)
      return DataLoss(what + ": regression sizes do not match " + std::to_string(clusters) + " pose clusters");
    if (!j.weights.allFinite() || !j.inverse_covariance.allFinite() || !std::isfinite(j.max_mean) ||
        !(j.max_stddev > 0) || !std::isfinite(j.max_stddev))
      return DataLoss(what + ": non-finite statistics or a spread that is not positive");
  }
  return Status::Ok();
}

CoordinationAccumulator::CoordinationAccumulator(const CoordinationModel* model, const TempoModel* clusters) {
  if (!model || model->empty() || !clusters || clusters->empty()) return;
  model_ = model;
  clusters_ = clusters;
  const size_t n = model->joints.size();
  ring_.assign(n * static_cast<size_t>(model->window_frames), 0.0);
  window_sum_.assign(n, 0.0);
  worst_.assign(n, -std::numeric_limits<double>::infinity());
  total_.assign(n, 0.0);
}

void CoordinationAccumulator::Add(const FeatureRow& row) {
  if (!model_) return;
  const int k = clusters_->Nearest(row);
  const int w = model_->window_frames;
  const size_t slot = static_cast<size_t>(frames_ % w);
  ++frames_;
  for (size_t s = 0; s < model_->joints.size(); ++s) {
    const double d = model_->FrameResidual(s, k, row);
    total_[s] += d;
    double& oldest = ring_[s * static_cast<size_t>(w) + slot];
    window_sum_[s] += d - oldest;  // oldest is 0 until the window has filled
    oldest = d;
    if (frames_ >= w) worst_[s] = std::max(worst_[s], window_sum_[s] / w);
  }
}

void CoordinationAccumulator::Add(const FeatureSequence& seq) {
  for (const auto& piece : seq.pieces)
    for (Eigen::Index t = 0; t < piece.data.rows(); ++t) Add(FeatureRow(piece.data.row(t)));
}

std::vector<double> CoordinationAccumulator::WorstWindows() const {
  std::vector<double> out = worst_;
  if (frames_ > 0 && frames_ < model_->window_frames)
    for (size_t s = 0; s < out.size(); ++s) out[s] = total_[s] / frames_;
  return out;
}

double CoordinationAccumulator::Statistic(int* worst_joint) const {
  if (worst_joint) *worst_joint = -1;
  if (!model_ || frames_ == 0) return 0.0;
  const std::vector<double> worst = WorstWindows();
  double best = -std::numeric_limits<double>::infinity();
  for (size_t s = 0; s < worst.size(); ++s) {
    const auto& j = model_->joints[s];
    const double z = (worst[s] - j.max_mean) / j.max_stddev;
    if (z > best) {
      best = z;
      if (worst_joint) *worst_joint = j.canonical;
    }
  }
  return best;
}

}  // namespace natmo
