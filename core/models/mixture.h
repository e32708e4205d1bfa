// Mixture of spherical Gaussians (§4.1): p(x) = sum_k w_k N(x; mu_k, s_k^2 I). Frames are
// independent; dynamics enter only through the velocity features.
#pragma once

#include "core/common/status.h"
#include "core/models/model.h"

namespace natmo {

struct MixtureParams {
  Eigen::VectorXd weights;    // K, sums to 1
  Eigen::MatrixXd means;      // K x d
  Eigen::VectorXd variances;  // K, spherical
  Status Validate() const;
};

class MixtureModel final : public SequenceModel {
 public:
  explicit MixtureModel(MixtureParams p);
  ModelFamily family() const override { return ModelFamily::kMixture; }
  int dims() const override { return static_cast<int>(p_.means.cols()); }
  int64_t num_parameters() const override { return p_.means.size() + 2 * p_.weights.size() - 1; }
  double LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const override;
  std::unique_ptr<StreamState> NewStream() const override;
  double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const override;
  const MixtureParams& params() const { return p_; }

  // K x T matrix of log w_k + log N(x_t; k), a contiguous column per frame (so the
  // per-frame log-sum-exp reads memory in order): what EM's E-step and scoring share.
  void ComponentLogJoint(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const;

 private:
  MixtureParams p_;
  Eigen::VectorXd log_const_;       // log w_k - d/2 log(2 pi s_k^2) - |mu_k|^2 / (2 s_k^2)
  Eigen::VectorXd inv_var_;         // 1 / s_k^2
  Eigen::MatrixXd scaled_means_;    // mu_k / s_k^2, K x d
};

}  // namespace natmo
