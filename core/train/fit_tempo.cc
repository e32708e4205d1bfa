#include <cmath>

#include "core/train/fit.h"

namespace natmo {

Result<TempoModel> FitTempoModel(const std::vector<const FeatureSequence*>& clips, int clusters, uint64_t seed) {
  constexpr int kMinClusterFrames = 20;
  constexpr int kMaxKMeansRows = 50000;
  constexpr double kMinSpread = 0.05;
  Eigen::Index total = 0;
  for (const FeatureSequence* seq : clips)
    for (const auto& piece : seq->pieces) total += piece.data.rows();
  // Rotation features and log omega of every frame that has an acceleration.
  Eigen::MatrixXd pose(total, TempoModel::kPoseDims);
  std::vector<double> log_omega;
  log_omega.reserve(static_cast<size_t>(total));
  for (const FeatureSequence* seq : clips) {
    LogOmegaTracker tracker(seq->frame_rate);
    ForEachRow(*seq, [&](const FeatureRow& row) {
      if (const auto sample = tracker.Add(row)) {
        pose.row(static_cast<Eigen::Index>(log_omega.size())) = row.segment<TempoModel::kPoseDims>(kRotationOffset);
        log_omega.push_back(sample->log_omega);
      }
    });
  }
  const Eigen::Index n = static_cast<Eigen::Index>(log_omega.size());
  if (n < 2) return InvalidArgument("the tempo model needs at least 3 training frames");
  pose.conservativeResize(n, Eigen::NoChange);
  const int k = static_cast<int>(std::clamp<Eigen::Index>(n / kMinClusterFrames, 1, clusters));
  Rng rng(seed);
  TempoModel m;
  m.centroids = KMeans(SampleRows(pose, kMaxKMeansRows, &rng), k, 20, &rng);
  const std::vector<int> label = NearestCentroid(pose, m.centroids);
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(k), sq = Eigen::VectorXd::Zero(k), count = Eigen::VectorXd::Zero(k);
  double all_sum = 0, all_sq = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    sum[label[i]] += log_omega[i];
    sq[label[i]] += log_omega[i] * log_omega[i];
    count[label[i]] += 1;
    all_sum += log_omega[i];
    all_sq += log_omega[i] * log_omega[i];
  }
  const double pooled_mean = all_sum / static_cast<double>(n);
  const double pooled_sd = std::sqrt(std::max(0.0, all_sq / static_cast<double>(n) - pooled_mean * pooled_mean));
  m.mean.resize(k);
  m.stddev.resize(k);
  for (int j = 0; j < k; ++j) {
    // A cluster too small to estimate a spread takes the pooled statistics.
    if (count[j] < kMinClusterFrames) {
      m.mean[j] = pooled_mean;
      m.stddev[j] = std::max(pooled_sd, kMinSpread);
      continue;
    }
    m.mean[j] = sum[j] / count[j];
    m.stddev[j] = std::max(std::sqrt(std::max(0.0, sq[j] / count[j] - m.mean[j] * m.mean[j])), kMinSpread);
  }
  NATMO_RETURN_IF_ERROR(m.Validate());
  m.Prepare();
  return m;
}

}  // namespace natmo
