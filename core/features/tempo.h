// A timing statistic that HMM self-loops cannot absorb (the paper's §6 admits slow motion
// passes). Per frame, log omega_t = log(|a_t| + 0.01) - log(|v_t| + 0.001): angular
// acceleration over angular velocity of all 18 joints, in 1/s. A time stretch by k scales
// omega by k (a frequency), but natural motion's omega depends on what the body is doing:
// a relaxed arm swing and a punch differ by far more than half speed's log 2. So the
// model conditions it on the pose: k-means clusters of the rotation features, each with
// the mean and spread of log omega its training frames had. The clip statistic is the
// mean over frames of the per-cluster z-score; slowed motion sits about log 2 / spread
// below zero, sped-up and jittery motion above. Frames count by how fast the body moves.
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
  static constexpr int kMaxClusters = 256;  // Nearest's scratch lives on the stack
  Eigen::MatrixXd centroids;  // K x 72, rows are cluster centres of the rotation features
  Eigen::VectorXd mean;       // K: mean log omega of the cluster's training frames
  Eigen::VectorXd stddev;     // K: their spread (floored)

  bool empty() const { return centroids.rows() == 0; }
  // Builds the search layout Nearest reads; call after filling `centroids` (Nearest works
  // without it, recomputing the layout per call).
  void Prepare();
  // Nearest centre to the row's rotation features: argmin |c|^2 - 2 c.p, one GEMV.
  int Nearest(const FeatureRow& row) const;
  // (log_omega - mean) / stddev of cluster k, clamped to +-kMaxZ so that one frame cannot
  // outweigh the clip.
  double FrameZ(int k, double log_omega) const;
  Status Validate() const;
  static constexpr double kMaxZ = 10.0;

 private:
  Eigen::VectorXd half_norms_;  // |c|^2 / 2 per centre
};

// log omega of successive feature rows; the acceleration is the backward difference of
// the (central) velocities, so the first row has none. A backward difference smooths
// less than a central one: on the Bandai split it separated half-speed clips better
// (0.81 vs 0.70 correct at the EER threshold), slowed motion being smoother at high
// frequencies as well as slower.
struct TempoSample {
  double log_omega = 0.0;
  double speed = 0.0;  // |v| over all joints, rad/s
  // log(|jerk| + 0.1) - log(|a| + 0.01), from the third frame on: how much of the motion
  // sits in the top octave (7.5-15 Hz at 30 Hz). Captured motion always has some (tremor,
  // marker noise); motion slowed by interpolation has almost none, its spectrum squeezed
  // below 7.5 Hz, and keyframed motion little; jitter has too much.
  std::optional<double> log_roughness;
};
class LogOmegaTracker {
 public:
  explicit LogOmegaTracker(double frame_rate = kFeatureRate) : rate_(frame_rate) {}
  std::optional<TempoSample> Add(const FeatureRow& row);

 private:
  double rate_;
  int seen_ = 0;
  Eigen::Matrix<double, 3, kNumCanonicalJoints> previous_, previous_acceleration_;
};

class TempoAccumulator {
 public:
  // Without a model (or an empty one) the statistic is 0: the tempo test is off.
  explicit TempoAccumulator(const TempoModel* model = nullptr, double frame_rate = kFeatureRate)
      : model_(model && !model->empty() ? model : nullptr), omega_(frame_rate) {}
  // Feed feature rows in frame order (pieces concatenated in time).
  void Add(const FeatureRow& row) { Add(row, model_ ? model_->Nearest(row) : 0); }
  // With the row's pose cluster already found (ClipStatisticsAccumulator shares it).
  void Add(const FeatureRow& row, int cluster);
  void Add(const FeatureSequence& seq);
  // Mean per-frame z over the frames that have an acceleration, each weighted by
  // speed / (speed + kHalfWeightSpeed): still frames carry noise, not timing (on the
  // Bandai split the weighting took half-speed vs natural AUC 0.94 -> 0.96). 0 before two
  // frames.
  double Statistic() const { return weight_sum_ > 0 ? z_sum_ / weight_sum_ : 0.0; }
  // Mean log roughness (TempoSample), weighted the same way; needs no model, 0 before
  // three frames. On the Bandai split's test set half-speed clips score a median z of
  // -20 (all below -15) against natural clips' 5% quantile of -2.1; the pose-conditioned
  // tempo reaches about -4.
  double Smoothness() const { return rough_weight_sum_ > 0 ? rough_sum_ / rough_weight_sum_ : 0.0; }
  int frames() const { return frames_; }

 private:
  static constexpr double kHalfWeightSpeed = 0.5;  // rad/s
  const TempoModel* model_;
  LogOmegaTracker omega_;
  double z_sum_ = 0.0, weight_sum_ = 0.0;
  double rough_sum_ = 0.0, rough_weight_sum_ = 0.0;
  int frames_ = 0;
};

}  // namespace natmo
