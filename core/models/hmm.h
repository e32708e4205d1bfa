// Hidden Markov model with one diagonal-covariance Gaussian per state (§4.2). Scoring is
// the scaled forward recursion: per-frame log p(x_t | x_1..t-1) = log c_t, summing to
// log p(x_1..T) exactly.
#pragma once

#include "core/common/status.h"
#include "core/models/model.h"

namespace natmo {

struct HmmParams {
  Eigen::VectorXd initial;     // K, sums to 1
  Eigen::MatrixXd transition;  // K x K, row j = p(next | j), rows sum to 1
  Eigen::MatrixXd means;       // K x d
  Eigen::MatrixXd variances;   // K x d, diagonal covariances
  int num_states() const { return static_cast<int>(initial.size()); }
  Status Validate() const;
};

class HmmModel final : public SequenceModel {
 public:
  explicit HmmModel(HmmParams p);
  ModelFamily family() const override { return ModelFamily::kHmm; }
  int dims() const override { return static_cast<int>(p_.means.cols()); }
  int64_t num_parameters() const override;
  double LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const override;
  std::unique_ptr<StreamState> NewStream() const override;
  double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const override;
  const HmmParams& params() const { return p_; }

  // K x T log emission densities (a column per frame: contiguous per time step).
  void LogEmissions(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const;
  // Scaled forward pass over precomputed K x T log emissions: alpha_hat (K x T, columns
  // sum to 1), per-frame log c_t, and the scaled emissions b~ = exp(log_b - max_k log_b)
  // it used (K x T; Baum-Welch needs them). Returns log p(x). Shared by scoring and training.
  double Forward(const Eigen::MatrixXd& log_b, Eigen::MatrixXd* alpha, Eigen::VectorXd* log_c,
                 Eigen::MatrixXd* scaled_b = nullptr, Eigen::VectorXd* log_scale = nullptr) const;

 private:
  // One forward step: alpha <- normalize((A^T alpha_prev) .* exp(log_b)), returns log c.
  double ForwardStep(const Eigen::VectorXd* alpha_prev, const Eigen::Ref<const Eigen::VectorXd>& log_b,
                     Eigen::Ref<Eigen::VectorXd> alpha, Eigen::VectorXd* scratch, double* max_log_b) const;
  HmmParams p_;
  Eigen::MatrixXd transition_t_;   // A^T, for column-major matrix-vector products
  Eigen::MatrixXd log_transition_;  // for the log-space fallback
  Eigen::VectorXd log_initial_;
  Eigen::MatrixXd inv_var_;
  Eigen::VectorXd log_norm_;
};

}  // namespace natmo
