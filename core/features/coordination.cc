#include "core/features/coordination.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace natmo {

void CoordinationModel::Prepare(int clusters) {
  const int n = static_cast<int>(joints.size());
  predict_.setZero(4 * n, kZ * clusters);
  precision_.resize(4, 4 * n * clusters);
  for (int s = 0; s < n; ++s) {
    const Joint& j = joints[s];
    for (int k = 0; k < clusters; ++k) {
      const auto w = j.weights.middleRows<4>(4 * k);  // 4 x kInputs over the other joints and 1
      int at = 0;
      for (int c = 0; c < kNumCanonicalJoints; ++c) {
        if (c == j.canonical) continue;
        predict_.block<4, 4>(4 * s, kZ * k + 4 * c) = w.middleCols<4>(at);
        at += 4;
      }
      predict_.block<4, 1>(4 * s, kZ * k + kZ - 1) = w.col(kInputs - 1);
      precision_.block<4, 4>(0, 4 * (k * n + s)) = j.inverse_covariance.middleRows<4>(4 * k);
    }
  }
}

void CoordinationModel::FrameResiduals(int k, const FeatureRow& row, double* out) const {
  const int n = static_cast<int>(joints.size());
  Eigen::Matrix<double, kZ, 1> z;
  z.head<TempoModel::kPoseDims>() = row.segment<TempoModel::kPoseDims>(kRotationOffset).transpose();
  z[kZ - 1] = 1.0;
  // Fixed capacity: no allocation per frame.
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4 * kNumCanonicalJoints, 1> r(4 * n);
  r.noalias() = -predict_.middleCols<kZ>(kZ * k) * z;
  for (int s = 0; s < n; ++s) {
    const Eigen::Vector4d rs = r.segment<4>(4 * s) + row.segment<4>(kRotationOffset + 4 * joints[s].canonical).transpose();
    out[s] = std::log1p(rs.dot(precision_.block<4, 4>(0, 4 * (k * n + s)) * rs));
  }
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
  frame_.assign(n, 0.0);
}

void CoordinationAccumulator::Add(const FeatureRow& row, int k) {
  if (!model_) return;
  model_->FrameResiduals(k, row, frame_.data());
  const int w = model_->window_frames;
  const size_t slot = static_cast<size_t>(frames_ % w);
  ++frames_;
  for (size_t s = 0; s < model_->joints.size(); ++s) {
    const double d = frame_[s];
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
