#include "core/features/coordination.h"

#include <algorithm>
#include <bitset>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Cholesky>

#include "core/common/rotation.h"
#include "core/models/param_checks.h"

namespace natmo {

void CoordinationModel::Prepare(int clusters) {
  const int n = static_cast<int>(joints.size());
  predict_.setZero(4 * n, kZ * clusters);
  whiten_.resize(4, 4 * n * clusters);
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
      // Validate() checked the precision is positive definite.
      const Eigen::Matrix4d precision = j.inverse_covariance.middleRows<4>(4 * k);
      whiten_.block<4, 4>(0, 4 * (k * n + s)) = Eigen::LLT<Eigen::Matrix4d>(precision).matrixU();
    }
  }
}

void CoordinationModel::FrameResiduals(int k, const FeatureRow& row, float* out) const {
  const int n = static_cast<int>(joints.size());
  Eigen::Matrix<double, kZ, 1> z;
  z.head<TempoModel::kPoseDims>() = row.segment<TempoModel::kPoseDims>(kRotationOffset).transpose();
  z[kZ - 1] = 1.0;
  // Fixed capacity: no allocation per frame.
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4 * kNumCanonicalJoints, 1> r(4 * n);
  r.noalias() = -predict_.middleCols<kZ>(kZ * k) * z;
  for (int s = 0; s < n; ++s) {
    const Eigen::Vector4d rs = r.segment<4>(4 * s) + row.segment<4>(kRotationOffset + 4 * joints[s].canonical).transpose();
    const Eigen::Vector4d e = whiten_.block<4, 4>(0, 4 * (k * n + s)) * rs;  // U r with P = U'U: |e|^2 = r'Pr
    for (int d = 0; d < 4; ++d) out[4 * s + d] = static_cast<float>(e[d]);
  }
}

double CoordinationModel::ClipStatistic(const WorstWindows& worst, int* slot, int* start) const {
  double best = -std::numeric_limits<double>::infinity();
  *slot = *start = -1;
  const size_t n = std::min({joints.size(), worst.offset.size(), worst.energy.size()});
  const bool floored = visible_residual_deg > 0 && worst.offset_deg.size() >= n && worst.energy_deg.size() >= n;
  for (size_t s = 0; s < n; ++s) {
    double offset = (worst.offset[s] - joints[s].max_mean) / joints[s].max_stddev;
    double energy = (worst.energy[s] - joints[s].energy_mean) / joints[s].energy_stddev;
    if (floored) {  // a window no one sees is at most usual
      if (worst.offset_deg[s] < visible_residual_deg) offset = std::min(offset, 0.0);
      if (worst.energy_deg[s] < visible_residual_deg) energy = std::min(energy, 0.0);
    }
    if (offset > best) best = offset, *slot = static_cast<int>(s), *start = worst.offset_start[s];
    if (energy > best) best = energy, *slot = static_cast<int>(s), *start = worst.energy_start[s];
  }
  return best;
}

Status CoordinationModel::Validate(int clusters) const {
  if (empty()) return Status::Ok();
  if (window_frames < 1) return DataLoss("coordination model: window of " + std::to_string(window_frames) + " frames");
  if (!std::isfinite(visible_residual_deg) || visible_residual_deg < 0 || visible_residual_deg > 180)
    return DataLoss("coordination model: visible residual of " + std::to_string(visible_residual_deg) + " degrees");
  std::bitset<kNumCanonicalJoints> seen;
  for (const Joint& j : joints) {
    const std::string what = "coordination model, joint " + std::to_string(j.canonical);
    if (j.canonical < 0 || j.canonical >= kNumCanonicalJoints) return DataLoss(what + ": not a canonical joint");
    if (seen[j.canonical]) return DataLoss(what + ": listed twice");
    seen[j.canonical] = true;
    if (j.weights.rows() != 4 * clusters || j.weights.cols() != kInputs || j.inverse_covariance.rows() != 4 * clusters ||
        j.inverse_covariance.cols() != 4)
      return DataLoss(what + ": regression sizes do not match " + std::to_string(clusters) + " pose clusters");
    if (!j.weights.allFinite() || !j.inverse_covariance.allFinite() || !std::isfinite(j.max_mean) ||
        !(j.max_stddev > 0) || !std::isfinite(j.max_stddev) || !std::isfinite(j.energy_mean) ||
        !(j.energy_stddev > 0) || !std::isfinite(j.energy_stddev))
      return DataLoss(what + ": non-finite statistics or a spread that is not positive");
    NATMO_RETURN_IF_ERROR(CheckMagnitudes(j.weights, what + ": regression weight"));
    NATMO_RETURN_IF_ERROR(CheckMagnitudes(j.inverse_covariance, what + ": residual precision"));
    for (int k = 0; k < clusters; ++k)
      if (Eigen::LLT<Eigen::Matrix4d>(Eigen::Matrix4d(j.inverse_covariance.middleRows<4>(4 * k))).info() != Eigen::Success)
        return DataLoss(what + ": residual precision of pose cluster " + std::to_string(k) + " is not positive definite");
  }
  return Status::Ok();
}

Eigen::Vector4d CoordinationModel::Unwhiten(int k, int s, const Eigen::Vector4d& e) const {
  const int n = static_cast<int>(joints.size());
  return whiten_.block<4, 4>(0, 4 * (k * n + s)).triangularView<Eigen::Upper>().solve(e);
}

CoordinationAccumulator::CoordinationAccumulator(const CoordinationModel* model, const TempoModel* clusters) {
  if (!model || model->empty() || !clusters || clusters->empty()) return;
  model_ = model;
  clusters_ = clusters;
  residuals_ = ChunkedRows<float>(4 * model->joints.size());
  clusters_of_frames_ = ChunkedRows<unsigned char>(1);
}

void CoordinationAccumulator::Add(const FeatureRow& row, int k) {
  if (!model_) return;
  model_->FrameResiduals(k, row, residuals_.Append());
  *clusters_of_frames_.Append() = static_cast<unsigned char>(k);  // k < TempoModel::kMaxClusters = 256
  ++frames_;
}

void CoordinationAccumulator::Add(const FeatureSequence& seq) {
  ForEachRow(seq, [this](const FeatureRow& row) { Add(row); });
}

WorstWindows CoordinationWindows(const std::vector<float>& residuals, int slots, int window) {
  WorstWindows out;
  const size_t n = static_cast<size_t>(std::max(slots, 0)), width = 4 * n;
  if (n == 0 || residuals.size() < width) return out;
  const size_t t_len = residuals.size() / width;
  const size_t w = std::min(t_len, static_cast<size_t>(std::max(window, 1)));
  out.offset.assign(n, 0.0);
  out.energy.assign(n, 0.0);
  out.offset_start.assign(n, 0);
  out.energy_start.assign(n, 0);
  out.median.assign(4 * n, 0.0);
  std::vector<float> column(t_len);
  std::vector<double> centred(4 * t_len), prefix(4 * (t_len + 1)), energy(t_len + 1);
  for (size_t s = 0; s < n; ++s) {
    for (size_t d = 0; d < 4; ++d) {
      for (size_t t = 0; t < t_len; ++t) column[t] = residuals[t * width + 4 * s + d];
      // The clip's median: the performer's static offset, not an edit (which covers less
      // than half of any clip the window fits in twice).
      auto mid = column.begin() + static_cast<std::ptrdiff_t>(t_len / 2);
      std::nth_element(column.begin(), mid, column.end());
      const double median = *mid;
      out.median[4 * s + d] = median;
      for (size_t t = 0; t < t_len; ++t) centred[4 * t + d] = residuals[t * width + 4 * s + d] - median;
    }
    for (size_t t = 0; t < t_len; ++t) {
      double sq = 0.0;
      for (size_t d = 0; d < 4; ++d) {
        prefix[4 * (t + 1) + d] = prefix[4 * t + d] + centred[4 * t + d];
        sq += centred[4 * t + d] * centred[4 * t + d];
      }
      energy[t + 1] = energy[t] + std::log1p(sq);
    }
    double best_offset = -1.0, best_energy = -1.0;
    for (size_t t = 0; t + w <= t_len; ++t) {
      double sq = 0.0;
      for (size_t d = 0; d < 4; ++d) {
        const double sum = prefix[4 * (t + w) + d] - prefix[4 * t + d];
        sq += sum * sum;
      }
      if (sq > best_offset) best_offset = sq, out.offset_start[s] = static_cast<int>(t);
      const double e = energy[t + w] - energy[t];
      if (e > best_energy) best_energy = e, out.energy_start[s] = static_cast<int>(t);
    }
    out.offset[s] = std::log1p(best_offset / static_cast<double>(w));  // w |window mean|^2
    out.energy[s] = best_energy / static_cast<double>(w);
  }
  return out;
}

CoordinationAccumulator::Worst CoordinationAccumulator::WorstWindows() const {
  if (!model_) return {};
  const int n = static_cast<int>(model_->joints.size());
  Worst out = CoordinationWindows(residuals_.Contiguous(), n, model_->window_frames);
  if (out.offset.empty()) return out;
  // Each slot's worst windows back in rotation: a residual of quaternion components d is a
  // rotation of about 2 |d| radians.
  const size_t frames = residuals_.rows(), w = std::min(frames, static_cast<size_t>(std::max(model_->window_frames, 1)));
  out.offset_deg.assign(static_cast<size_t>(n), 0.0);
  out.energy_deg.assign(static_cast<size_t>(n), 0.0);
  constexpr double kQuaternionToDeg = 2.0 * kRadToDeg;
  for (int s = 0; s < n; ++s) {
    const Eigen::Vector4d median(out.median[4 * s], out.median[4 * s + 1], out.median[4 * s + 2], out.median[4 * s + 3]);
    const auto raw = [&](size_t t) {
      const float* r = residuals_.row(t) + 4 * s;
      return model_->Unwhiten(*clusters_of_frames_.row(t), s, Eigen::Vector4d(r[0], r[1], r[2], r[3]) - median);
    };
    Eigen::Vector4d sum = Eigen::Vector4d::Zero();
    for (size_t t = static_cast<size_t>(out.offset_start[s]); t < out.offset_start[s] + w; ++t) sum += raw(t);
    out.offset_deg[s] = kQuaternionToDeg * sum.norm() / static_cast<double>(w);
    double squares = 0.0;
    for (size_t t = static_cast<size_t>(out.energy_start[s]); t < out.energy_start[s] + w; ++t) squares += raw(t).squaredNorm();
    out.energy_deg[s] = kQuaternionToDeg * std::sqrt(squares / static_cast<double>(w));
  }
  return out;
}

double CoordinationAccumulator::Statistic(int* worst_joint, int* worst_frame) const {
  if (worst_joint) *worst_joint = -1;
  if (worst_frame) *worst_frame = -1;
  if (!model_ || frames_ == 0) return 0.0;
  int slot = -1, start = -1;
  const double z = model_->ClipStatistic(WorstWindows(), &slot, &start);
  if (slot >= 0) {
    if (worst_joint) *worst_joint = model_->joints[slot].canonical;
    if (worst_frame) *worst_frame = start;
  }
  return z;
}

}  // namespace natmo
