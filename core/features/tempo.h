// A timing statistic that HMM self-loops cannot absorb (the paper's §6 admits slow motion
// passes): per frame the ratio of angular acceleration to angular velocity over all
// joints, omega_t = sqrt(sum |a_j|^2 / sum |v_j|^2) in 1/s, which a time stretch by a
// factor k scales by k while natural slow movement (pendular limbs, gravity) does not.
// The clip statistic is the median of log omega_t over moving frames.
#pragma once

#include <vector>

#include "core/features/features.h"

namespace natmo {

class TempoAccumulator {
 public:
  explicit TempoAccumulator(double frame_rate = kFeatureRate) : rate_(frame_rate) {}
  // Feed feature rows in frame order (pieces concatenated in time).
  void Add(const FeatureRow& row);
  void Add(const FeatureSequence& seq);
  // Median of log omega over moving frames; 0 when fewer than 3 moving frames.
  double Statistic() const;
  int frames() const { return static_cast<int>(log_omega_.size()); }

 private:
  double rate_;
  bool have_prev_ = false;
  Eigen::Matrix<double, 3, kNumCanonicalJoints + 1> prev_;
  std::vector<double> log_omega_;
};

}  // namespace natmo
