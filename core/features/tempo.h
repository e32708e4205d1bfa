// A timing statistic that HMM self-loops cannot absorb (the paper's §6 admits slow motion
// passes). Per frame, log omega_t = log(|a_t| + 0.01) - log(|v_t| + 0.001): angular
// acceleration over angular velocity of all 18 joints, in 1/s. A time stretch by k scales
// omega by k (a frequency), but natural motion's omega depends on what the body is doing:
// a relaxed arm swing and a punch differ by far more than half speed's log 2. So the
// model conditions it on the pose: k-means clusters of the rotation features, each with
// the mean and spread of log omega its training frames had. The clip statistic is the
// mean over frames of the per-cluster z-score; slowed motion sits about log 2 / spread
// below zero, sped-up and jittery motion above.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "core/common/status.h"
#include "core/features/features.h"

namespace natmo {

// Pose-conditioned log-omega statistics. Immutable once built; validated on load.
struct TempoModel {
  static constexpr int kPoseDims = kVelocityOffset - kRotationOffset;  // 72 rotation features
  Eigen::MatrixXd centroids;  // K x 72, rows are cluster centres of the rotation features
  Eigen::VectorXd mean;       // K: mean log omega of the cluster's training frames
  Eigen::VectorXd stddev;     // K: their spread (floored)

  bool empty() const { return centroids.rows() == 0; }
  int Nearest(const FeatureRow& row) const;
  // (log_omega - mean) / stddev of the cluster nearest to the row's pose, clamped to
  // +-kMaxZ so that one frame cannot outweigh the clip.
  double FrameZ(const FeatureRow& row, double log_omega) const;
  Status Validate() const;
  static constexpr double kMaxZ = 10.0;
};

// log omega of successive feature rows; the acceleration is the backward difference of
// the (central) velocities, so the first row has none. A backward difference smooths
// less than a central one: on the Bandai split it separated half-speed clips better
// (0.81 vs 0.70 correct at the EER threshold), slowed motion being smoother at high
// frequencies as well as slower.
class LogOmegaTracker {
 public:
  explicit LogOmegaTracker(double frame_rate = kFeatureRate) : rate_(frame_rate) {}
  std::optional<double> Add(const FeatureRow& row);

 private:
  double rate_;
  bool have_previous_ = false;
  Eigen::Matrix<double, 3, kNumCanonicalJoints> previous_;
};

class TempoAccumulator {
 public:
  // Without a model (or an empty one) the statistic is 0: the tempo test is off.
  explicit TempoAccumulator(const TempoModel* model = nullptr, double frame_rate = kFeatureRate)
      : model_(model && !model->empty() ? model : nullptr), omega_(frame_rate) {}
  // Feed feature rows in frame order (pieces concatenated in time).
  void Add(const FeatureRow& row);
  void Add(const FeatureSequence& seq);
  // Mean per-frame z over the frames that have an acceleration; 0 before two frames.
  double Statistic() const { return frames_ ? z_sum_ / frames_ : 0.0; }
  int frames() const { return frames_; }

 private:
  const TempoModel* model_;
  LogOmegaTracker omega_;
  double z_sum_ = 0.0;
  int frames_ = 0;
};

}  // namespace natmo
