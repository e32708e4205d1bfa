#include <algorithm>

#include <Eigen/Cholesky>

#include "core/train/fit.h"

namespace natmo {

Result<CoordinationModel> FitCoordinationModel(const std::vector<const FeatureSequence*>& clips,
                                               const TempoModel& clusters, const std::vector<int>& joints,
                                               int window_frames) {
  constexpr int kZ = TempoModel::kPoseDims + 1;  // rotations and a constant
  constexpr int kBias = kZ - 1;
  constexpr double kRidge = 0.3;               // on the summed squared residuals
  constexpr double kMinVariance = 0.003 * 0.003;  // ~0.3 degrees, the trainer's feature noise
  constexpr int kMinClusterFrames = 200;       // fewer: the pooled regression
  if (clusters.empty()) return InvalidArgument("the coordination model needs the tempo model's pose clusters");
  if (joints.empty()) return InvalidArgument("the coordination model needs at least one joint");
  const int k_count = static_cast<int>(clusters.centroids.rows());
  // One Gram matrix of [rotations, 1] per pose cluster: every joint's regression reads it.
  std::vector<Eigen::MatrixXd> gram(k_count, Eigen::MatrixXd::Zero(kZ, kZ));
  std::vector<int64_t> count(k_count, 0);
  for (const FeatureSequence* seq : clips)
    for (const auto& piece : seq->pieces) {
      const Eigen::Index t_len = piece.data.rows();
      Eigen::MatrixXd z(t_len, kZ);
      z.leftCols(TempoModel::kPoseDims) = piece.data.middleCols(kRotationOffset, TempoModel::kPoseDims);
      z.col(kBias).setOnes();
      std::vector<std::vector<Eigen::Index>> rows(k_count);
      for (Eigen::Index t = 0; t < t_len; ++t) rows[clusters.Nearest(FeatureRow(piece.data.row(t)))].push_back(t);
      for (int k = 0; k < k_count; ++k) {
        if (rows[k].empty()) continue;
        const Eigen::MatrixXd zk = z(rows[k], Eigen::all);
        gram[k].noalias() += zk.transpose() * zk;
        count[k] += static_cast<int64_t>(rows[k].size());
      }
    }
  Eigen::MatrixXd pooled = Eigen::MatrixXd::Zero(kZ, kZ);
  int64_t pooled_count = 0;
  for (int k = 0; k < k_count; ++k) pooled += gram[k], pooled_count += count[k];
  if (pooled_count < kMinClusterFrames)
    return InvalidArgument("the coordination model needs at least " + std::to_string(kMinClusterFrames) + " frames");

  CoordinationModel model;
  model.window_frames = window_frames;
  for (int c : joints) {
    std::vector<Eigen::Index> x_idx, y_idx;
    for (int d = 0; d < TempoModel::kPoseDims; ++d) (d / 4 == c ? y_idx : x_idx).push_back(d);
    x_idx.push_back(kBias);
    CoordinationModel::Joint j;
    j.canonical = c;
    j.weights.resize(4 * k_count, CoordinationModel::kInputs);
    j.inverse_covariance.resize(4 * k_count, 4);
    for (int k = 0; k < k_count; ++k) {
      const bool own = count[k] >= kMinClusterFrames;
      const Eigen::MatrixXd& g = own ? gram[k] : pooled;
      const double n = static_cast<double>(own ? count[k] : pooled_count);
      const Eigen::MatrixXd gxx = g(x_idx, x_idx), gxy = g(x_idx, y_idx), gyy = g(y_idx, y_idx);
      Eigen::MatrixXd a = gxx;
      a.diagonal().head(a.rows() - 1).array() += kRidge;  // the constant is not penalized
      const Eigen::MatrixXd w = a.ldlt().solve(gxy);      // inputs x 4
      // Residual covariance from the Gram blocks: (Y - XW)'(Y - XW) / n.
      Eigen::Matrix4d cov = (gyy - w.transpose() * gxy - gxy.transpose() * w + w.transpose() * gxx * w) / n;
      cov = 0.5 * (cov + cov.transpose()).eval();
      cov.diagonal().array() += kMinVariance;
      j.weights.middleRows<4>(4 * k) = w.transpose();
      j.inverse_covariance.middleRows<4>(4 * k) = cov.ldlt().solve(Eigen::Matrix4d::Identity());
    }
    model.joints.push_back(std::move(j));
  }
  NATMO_RETURN_IF_ERROR(model.Validate(k_count));
  model.Prepare(k_count);
  return model;
}

}  // namespace natmo
