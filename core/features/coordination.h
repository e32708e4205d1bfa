// Coordination: is each joint where the rest of the body says it should be? A careless
// edit pushes one limb 25-45 degrees off its capture for a second or two; a ball joint
// (shoulder, hip, neck) moved that far is still a plausible pose on its own, so the
// per-group models of the paper miss it (0.46 correct on the Bandai split). Here each
// joint's rotation is predicted from the other joints' rotations by a ridge regression
// local to the frame's pose cluster (the tempo model's k-means centres), and the
// residual's Mahalanobis distance d, as log(1 + d), is averaged over a window. A clip's
// statistic is, over joints, the largest z-score of that joint's worst window.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/common/status.h"
#include "core/features/features.h"
#include "core/features/tempo.h"

namespace natmo {

struct CoordinationModel {
  // A joint's regressors: the other 17 joints' rotations and a constant.
  static constexpr int kInputs = TempoModel::kPoseDims - 4 + 1;
  struct Joint {
    int canonical = -1;
    Eigen::MatrixXd weights;             // (K*4) x kInputs: rows 4k..4k+3 predict the quaternion in cluster k
    Eigen::MatrixXd inverse_covariance;  // (K*4) x 4: cluster k's residual precision
    double max_mean = 0.0, max_stddev = 1.0;  // of the worst-window residual on calibration clips
  };
  int window_frames = 30;
  std::vector<Joint> joints;

  bool empty() const { return joints.empty(); }
  // `clusters`: the tempo model's cluster count.
  Status Validate(int clusters) const;
  // Builds the layout FrameResiduals reads (one GEMV per frame for all joints); call
  // after filling `joints`' weights and precisions.
  void Prepare(int clusters);
  // log(1 + r' P r) of every joint slot, in cluster `k`, into out[0 .. joints.size()).
  void FrameResiduals(int k, const FeatureRow& row, double* out) const;

 private:
  static constexpr int kZ = TempoModel::kPoseDims + 1;  // all rotations and a constant
  // Cluster k: rows 4s..4s+3 of columns [kZ k, kZ k + kZ) predict joint slot s from the
  // whole pose, with zeros on the joint's own rotation.
  Eigen::MatrixXd predict_;
  Eigen::MatrixXd precision_;  // 4 x (4 J K): slot s, cluster k at columns 4 (k J + s)
};

class CoordinationAccumulator {
 public:
  // Off (statistic 0) without a model or clusters.
  CoordinationAccumulator(const CoordinationModel* model, const TempoModel* clusters);
  void Add(const FeatureRow& row) { Add(row, clusters_ ? clusters_->Nearest(row) : 0); }
  // With the row's pose cluster already found (ClipStatisticsAccumulator shares it).
  void Add(const FeatureRow& row, int cluster);
  void Add(const FeatureSequence& seq);
  // Per joint slot: the largest window mean of the frame residuals (the clip's mean when
  // it is shorter than the window).
  std::vector<double> WorstWindows() const;
  // max over joints of (worst window - max_mean) / max_stddev; `worst_joint` gets its
  // canonical joint (-1 when off).
  double Statistic(int* worst_joint = nullptr) const;

 private:
  const CoordinationModel* model_ = nullptr;
  const TempoModel* clusters_ = nullptr;
  int frames_ = 0;
  // Per joint slot s: the last window_frames residuals at ring_[s * window + (frame % window)].
  std::vector<double> ring_;
  std::vector<double> window_sum_, worst_, total_, frame_;
};

}  // namespace natmo
