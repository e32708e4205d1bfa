// Coordination: is each joint where the rest of the body says it should be? A careless
// edit pushes one limb 25-45 degrees off its capture for a second or two; a ball joint
// (shoulder, hip, neck) moved that far is still a plausible pose on its own, so the
// per-group models of the paper miss it (0.46 correct on the Bandai split). Here each
// joint's rotation is predicted from the other joints' rotations by a ridge regression
// local to the frame's pose cluster (the tempo model's k-means centres), and the residual
// is whitened by that cluster's residual precision.
//
// An edit is a *sustained* offset over a window; a performer the training data lacks
// shows a *static* one (another actor's marker placement moves a joint's rotations by a
// constant over the whole clip). So the clip's median whitened residual is removed first.
// Two channels per joint then look for the worst window: the offset, log(1 + w |window
// mean|^2) (chi-square with 4 dof for independent frames), for edits; and the energy,
// the window mean of log(1 + |residual|^2), for jitter and noise that a mean cancels.
// A clip's statistic is the largest z-score over joints and channels.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/common/chunked_rows.h"
#include "core/common/status.h"
#include "core/features/features.h"
#include "core/features/tempo.h"

namespace natmo {

struct CoordinationModel {
  // A joint's regressors: the other 17 joints' rotations and a constant.
  static constexpr int kInputs = TempoModel::kPoseDims - 4 + 1;
  // The clip statistic the joints' max_mean/max_stddev calibrate (1: sustained offset from
  // the median; 0 was session 3's window mean of log(1 + d)). Bundles with another value
  // are refused: their calibration describes a different number.
  static constexpr int kStatistic = 1;
  struct Joint {
    int canonical = -1;
    Eigen::MatrixXd weights;             // (K*4) x kInputs: rows 4k..4k+3 predict the quaternion in cluster k
    Eigen::MatrixXd inverse_covariance;  // (K*4) x 4: cluster k's residual precision
    // The worst windows' spread on calibration clips, per channel.
    double max_mean = 0.0, max_stddev = 1.0;        // offset
    double energy_mean = 0.0, energy_stddev = 1.0;  // energy
  };
  int window_frames = 30;
  std::vector<Joint> joints;
  // A joint's worst window counts (its z above 0) only from this residual in degrees; 0 =
  // always (files before it). The trainer writes kVisibleResidualDeg: sub-degree drift of
  // every joint, which capture has and no one sees, leaves residuals of 1-3 deg, a
  // careless edit (20-50 deg) far more. Chosen as the largest floor that costs neither
  // natmo-testset's HMM and mixed ensembles nor the CMU model any AUC (RESULTS, session 17).
  static constexpr double kVisibleResidualDeg = 3.0;
  double visible_residual_deg = 0.0;

  bool empty() const { return joints.empty(); }
  // `clusters`: the tempo model's cluster count.
  Status Validate(int clusters) const;
  // Builds the layout FrameResiduals reads (one GEMV per frame for all joints); call
  // after filling `joints`' weights and precisions.
  void Prepare(int clusters);
  // Whitened residuals L' r (P = L L') of every joint slot in cluster `k`: out[4s .. 4s+3].
  void FrameResiduals(int k, const FeatureRow& row, float* out) const;
  // The residual (quaternion components) whose whitened value in cluster `k`, slot `s`, is `e`.
  Eigen::Vector4d Unwhiten(int k, int s, const Eigen::Vector4d& e) const;
  // max over joint slots and both channels of the calibrated z; `slot` gets the joint slot
  // and `start` the first frame of its window.
  double ClipStatistic(const struct WorstWindows& worst, int* slot, int* start) const;

 private:
  static constexpr int kZ = TempoModel::kPoseDims + 1;  // all rotations and a constant
  // Cluster k: rows 4s..4s+3 of columns [kZ k, kZ k + kZ) predict joint slot s from the
  // whole pose, with zeros on the joint's own rotation.
  Eigen::MatrixXd predict_;
  Eigen::MatrixXd whiten_;  // 4 x (4 J K): L' of slot s, cluster k at columns 4 (k J + s)
};

// The windowed channels of whitened residuals, one joint slot of 4 dims at a time: the
// clip's median of each dimension removed, the largest offset and energy over windows of
// `window` frames (all frames when fewer) and where each starts. `residuals` is
// frames x (4 slots), row-major.
struct WorstWindows {
  std::vector<double> offset, energy;           // per slot
  std::vector<int> offset_start, energy_start;  // per slot
  // The clip's median whitened residual, 4 per slot (what the windows are measured from).
  std::vector<double> median;
  // The worst windows in degrees, unwhitened (CoordinationAccumulator fills them): the
  // offset window's mean residual rotation and the energy window's RMS one, per slot.
  std::vector<double> offset_deg, energy_deg;
};
WorstWindows CoordinationWindows(const std::vector<float>& residuals, int slots, int window);

class CoordinationAccumulator {
 public:
  // Off (statistic 0) without a model or clusters.
  CoordinationAccumulator(const CoordinationModel* model, const TempoModel* clusters);
  void Add(const FeatureRow& row) { Add(row, clusters_ ? clusters_->Nearest(row) : 0); }
  // With the row's pose cluster already found (ClipStatisticsAccumulator shares it).
  void Add(const FeatureRow& row, int cluster);
  void Add(const FeatureSequence& seq);
  using Worst = natmo::WorstWindows;
  // CoordinationWindows of the clip so far, per joint slot. O(frames) per call: the median
  // needs every frame.
  Worst WorstWindows() const;
  // max over joints of (worst window - max_mean) / max_stddev; `worst_joint` gets its
  // canonical joint and `worst_frame` the window's first frame (-1 when off).
  double Statistic(int* worst_joint = nullptr, int* worst_frame = nullptr) const;
  // The residual history's memory (it grows a chunk at a time; 0 when off), and what the
  // next frame adds to it.
  size_t history_bytes() const { return residuals_.allocated_bytes() + clusters_of_frames_.allocated_bytes(); }
  size_t history_next_frame_bytes() const {
    return residuals_.next_append_bytes() + clusters_of_frames_.next_append_bytes();
  }

 private:
  const CoordinationModel* model_ = nullptr;
  const TempoModel* clusters_ = nullptr;
  int frames_ = 0;
  // frames x (4 J) whitened residuals in float: the median is not streamable, and 288
  // bytes a frame is what the per-frame member scores already cost.
  ChunkedRows<float> residuals_;
  // Each frame's pose cluster, to unwhiten the worst windows into degrees.
  ChunkedRows<unsigned char> clusters_of_frames_;
};

}  // namespace natmo
