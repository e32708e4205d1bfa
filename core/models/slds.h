// Switching linear dynamic system (§4.3, Pavlović et al. 2000) modelled directly in
// feature space: K switching states, each a second-order autoregression
//     x_t = A1_k x_{t-1} + A2_k x_{t-2} + b_k + e,   e ~ N(0, diag(q_k)),
// the first frame from a per-state Gaussian (a mixture over states with weights
// `initial`), the second frame with x_{t-2} := x_{t-1}. The score is the log-likelihood
// of the best switching path (Viterbi): switching costs plus one-step prediction errors.
// Per-frame scores are the increments of the best path's score, so they sum to it.
#pragma once

#include <vector>

#include "core/common/status.h"
#include "core/models/model.h"

namespace natmo {

struct SldsParams {
  Eigen::VectorXd initial;        // K
  Eigen::MatrixXd transition;     // K x K, rows sum to 1
  Eigen::MatrixXd init_means;     // K x d, first-frame Gaussian per state
  Eigen::MatrixXd init_variances; // K x d
  std::vector<Eigen::MatrixXd> dynamics;  // K of d x (2d + 1): [A1 A2 b]
  Eigen::MatrixXd noise_variances;        // K x d
  int num_states() const { return static_cast<int>(initial.size()); }
  int dims() const { return static_cast<int>(init_means.cols()); }
  Status Validate() const;
};

class SldsModel final : public SequenceModel {
 public:
  explicit SldsModel(SldsParams p);
  ModelFamily family() const override { return ModelFamily::kSlds; }
  int dims() const override { return p_.dims(); }
  int64_t num_parameters() const override;
  double LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const override;
  std::unique_ptr<StreamState> NewStream() const override;
  double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const override;
  const SldsParams& params() const { return p_; }

  // T x K log densities of each frame under each state (first frame: the initial
  // Gaussians; later frames: the AR prediction). Shared with training.
  void LogEmissions(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const;
  // Viterbi over precomputed emissions: best path score, the path, and per-frame increments.
  double Viterbi(const Eigen::MatrixXd& log_e, std::vector<int>* path, Eigen::VectorXd* per_frame) const;

  // Regressor [x_{t-1}; x_{t-2}; 1] of frame t >= 1 (x_{t-2} := x_{t-1} at t = 1).
  static void Regressor(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Index t, Eigen::Ref<Eigen::VectorXd> out);

 private:
  double Emission(int k, const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::VectorXd* regressor) const;
  SldsParams p_;
  Eigen::MatrixXd log_transition_;
  Eigen::VectorXd log_initial_;
  Eigen::VectorXd init_log_norm_, noise_log_norm_;
  Eigen::MatrixXd init_inv_var_, noise_inv_var_;
  Eigen::MatrixXd stacked_dynamics_;  // (K d) x (2d + 1): all states' predictions in one GEMM
};

}  // namespace natmo
