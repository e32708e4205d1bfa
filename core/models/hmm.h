// Hidden Markov model with one diagonal-covariance Gaussian per state (§4.2). Scoring is
// the scaled forward recursion: per-frame log p(x_t | x_1..t-1) = log c_t, summing to
// log p(x_1..T) exactly.
//
// Precision: training (Forward, Baum-Welch) runs in double. Scoring (LogLikelihood, Step)
// runs the recursion in float - the transition product is the ensemble's hot loop and
// float halves its memory traffic and doubles its SIMD width - with emissions, their
// maximum and every log c_t in double, so a frame's log-likelihood carries a relative
// error of ~1e-6, far below the spread of training scores it is normalized by. Offline
// scoring computes a block's relative emissions in one pass, lane for lane as ScoreStep
// does, and then runs ScoreStep's recursion (FilterRelative): it and streaming scoring
// agree to rounding.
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
  // The gain's pbar: the stationary distribution of the transitions (`stationary()`) over
  // the states' Gaussians. Scoring adds one K-vector dot product a frame.
  bool has_dynamics_gain() const override { return true; }
  double LogLikelihoodAndGain(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame,
                              Eigen::VectorXd* gain) const override;
  double LastGain(const StreamState& state) const override;
  const Eigen::VectorXd& stationary() const { return stationary_; }
  std::unique_ptr<StreamState> NewStream() const override;
  double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const override;
  // Emissions of every row in one product (as LogLikelihood computes them), the started
  // streams' transitions in another, then each stream's filter step.
  void StepBatch(StreamState* const* states, const Eigen::Ref<const Eigen::MatrixXd>& x, double* ll) const override;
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
  // The scoring step (float recursion, see above). `alpha_prev` null at t = 0; `b` and
  // `scratch` are caller-owned K-vectors so that no step allocates. `gain`, if given, gets
  // the frame's dynamics gain.
  double ScoreStep(const Eigen::VectorXf* alpha_prev, const Eigen::Ref<const Eigen::VectorXd>& log_b,
                   Eigen::VectorXf* alpha, Eigen::VectorXf* b, Eigen::VectorXd* scratch, double* gain = nullptr) const;
  // ScoreStep after its relative emissions: `b` (padded, 0 past K) = exp(log_b - m) with m =
  // max log_b finite; alpha <- normalize((A^T alpha_prev or the initial distribution) .* b),
  // in double (then log space) where float underflows. Returns log c.
  double FilterRelative(const Eigen::VectorXf* alpha_prev, const float* b, double m,
                        const Eigen::Ref<const Eigen::VectorXd>& log_b, Eigen::VectorXf* alpha,
                        Eigen::VectorXd* scratch) const;
  // Log emission densities of one frame into `out` (K), the same expansion as LogEmissions;
  // `terms` is a caller-owned (2d+1)-vector.
  void LogEmissionsRow(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* terms, Eigen::VectorXd* out) const;
  // When the transitions' sparse part replaces the dense product (BuildSparseTransition
  // says why these): one stream's step when a gathered slot of 8 costs less than this many
  // dense packet multiply-adds; a batch's below this density.
  static constexpr double kGatherSlotCost = 20.0, kSparseBatchDensity = 0.3;
  void BuildSparseTransition();
  // Scoring's transition product A^T alpha, dense or as a floor plus a sparse part.
  void Predict(const Eigen::VectorXf& alpha_prev, Eigen::VectorXf* out) const;
  // A frame's dynamics gain from its log-likelihood `ll`, m = max log_b, and
  // stationary . exp(log_b - m) (`stationary_dot`): ll - log pbar(x), pbar in log space
  // where that dot underflows; 0 where no emission is finite.
  double GainOf(double ll, double m, double stationary_dot, const Eigen::Ref<const Eigen::VectorXd>& log_b) const;
  HmmParams p_;
  Eigen::VectorXd stationary_;      // K: pi = pi A, sums to 1
  Eigen::VectorXf stationary_f_;    // padded (0 past K), for scoring
  Eigen::VectorXd log_stationary_;  // for the log-space fallback
  Eigen::MatrixXf transition_t_f_;  // A^T in float, for scoring
  Eigen::MatrixXf transition_f_;    // A in float: a batch's product, streams as rows
  // Baum-Welch leaves most transitions at the trainer's floor (85% of a 60-state member's,
  // 98% of the 180-state full-body one's): A[j][i] = floor_j + S[j][i] with S sparse, so
  // (A^T alpha)_i = sum_j S[j][i] alpha_j + floor . alpha, exactly. S in CSR by next
  // state i: sparse_from_[sparse_start_[i] .. sparse_start_[i+1]) are the j, with values.
  std::vector<int> sparse_start_, sparse_from_;
  std::vector<float> sparse_value_;
  // The same S for one stream's step, in slices of 8 next states (SELL-8): slice s holds
  // next states sell_state_[8s .. 8s+8) (by decreasing number of entries, so that a
  // slice's lanes are about as long as each other) and its entries are
  // sell_from_/sell_value_[sell_start_[s] .. sell_start_[s+1]), 8 at a time, lane l of
  // each 8 being its state's next entry in CSR order (value 0 past the end), so that
  // Predict gathers 8 products per instruction. States >= K are the padding.
  std::vector<int> sell_start_, sell_state_;
  std::vector<int, Eigen::aligned_allocator<int>> sell_from_;
  std::vector<float, Eigen::aligned_allocator<float>> sell_value_;
  Eigen::VectorXf floor_f_;          // K: each row's floor
  bool sparse_step_ = false;         // one stream's product gathers (when that costs less)
  bool sparse_batch_ = false;        // a batch's product adds columns (sparse enough)
  Eigen::VectorXf initial_f_;
  // log N(x; mu_k, diag var_k) = [quad_k lin_k const_k] . [x^2 x 1]: the rows of emit_k_
  // (K x 2d+1, one frame's product); emit_t_ is its transpose (a batch's product, and
  // transposed back, the offline one's: LogEmissions says why not emit_k_).
  Eigen::MatrixXd emit_k_, emit_t_;
  Eigen::MatrixXd transition_t_;   // A^T, for column-major matrix-vector products
  Eigen::MatrixXd log_transition_;  // for the log-space fallback
  Eigen::VectorXd log_initial_;
};

}  // namespace natmo
