#include "core/models/slds.h"

#include <cmath>
#include <limits>
#include <string>

#include "core/models/gaussian.h"
#include "core/models/param_checks.h"

namespace natmo {

Status SldsParams::Validate() const {
  const auto k = initial.size();
  const auto d = init_means.cols();
  if (k == 0 || d == 0 || transition.rows() != k || transition.cols() != k || init_means.rows() != k ||
      init_variances.rows() != k || init_variances.cols() != d || noise_variances.rows() != k ||
      noise_variances.cols() != d || static_cast<Eigen::Index>(dynamics.size()) != k)
    return DataLoss("SLDS parameters have inconsistent sizes");
  for (const auto& a : dynamics)
    if (a.rows() != d || a.cols() != 2 * d + 1 || !a.allFinite()) return DataLoss("SLDS dynamics matrix is malformed");
  if (!initial.allFinite() || !transition.allFinite() || !init_means.allFinite() || !init_variances.allFinite() ||
      !noise_variances.allFinite())
    return DataLoss("SLDS parameters hold non-finite numbers");
  if ((initial.array() < 0).any() || std::abs(initial.sum() - 1.0) > 1e-6)
    return DataLoss("SLDS initial distribution does not sum to 1");
  if ((transition.array() < 0).any() || ((transition.rowwise().sum().array() - 1.0).abs() > 1e-6).any())
    return DataLoss("SLDS transition rows do not sum to 1");
  if ((init_variances.array() <= 0).any() || (noise_variances.array() <= 0).any())
    return DataLoss("SLDS variance is not positive");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(init_means, "SLDS initial mean"));
  for (size_t state = 0; state < dynamics.size(); ++state)
    NATMO_RETURN_IF_ERROR(CheckMagnitudes(dynamics[state], "SLDS dynamics of state " + std::to_string(state) + ":"));
  NATMO_RETURN_IF_ERROR(CheckVariances(init_variances, "SLDS initial variance"));
  return CheckVariances(noise_variances, "SLDS noise variance");
}

SldsModel::SldsModel(SldsParams p) : p_(std::move(p)) {
  const int k = p_.num_states(), d = p_.dims();
  log_transition_ = p_.transition.array().max(1e-300).log();
  log_initial_ = p_.initial.array().max(1e-300).log();
  init_inv_var_ = p_.init_variances.cwiseInverse();
  noise_inv_var_ = p_.noise_variances.cwiseInverse();
  init_log_norm_ = -0.5 * (p_.init_variances.array().log().rowwise().sum() + d * kLog2Pi);
  noise_log_norm_ = -0.5 * (p_.noise_variances.array().log().rowwise().sum() + d * kLog2Pi);
  stacked_dynamics_.resize(static_cast<Eigen::Index>(k) * d, 2 * d + 1);
  for (int s = 0; s < k; ++s) stacked_dynamics_.middleRows(static_cast<Eigen::Index>(s) * d, d) = p_.dynamics[s];
}

int64_t SldsModel::num_parameters() const {
  const int64_t k = p_.num_states(), d = dims();
  return (k - 1) + k * (k - 1) + k * 2 * d + k * (d * (2 * d + 1) + d);
}

void SldsModel::Regressor(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Index t, Eigen::Ref<Eigen::VectorXd> out) {
  const Eigen::Index d = x.cols();
  out.head(d) = x.row(t - 1).transpose();
  out.segment(d, d) = x.row(t >= 2 ? t - 2 : t - 1).transpose();
  out[2 * d] = 1.0;
}

void SldsModel::LogEmissions(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const {
  const Eigen::Index t_len = x.rows(), d = x.cols(), k = p_.num_states();
  out->resize(t_len, k);
  if (t_len == 0) return;
  for (Eigen::Index s = 0; s < k; ++s)
    (*out)(0, s) = init_log_norm_[s] - 0.5 * ((x.row(0) - p_.init_means.row(s)).array().square() *
                                             init_inv_var_.row(s).array()).sum();
  if (t_len == 1) return;
  // Regressors for t = 1..T-1 as columns, then every state's prediction in one GEMM.
  Eigen::MatrixXd reg(2 * d + 1, t_len - 1);
  for (Eigen::Index t = 1; t < t_len; ++t) Regressor(x, t, reg.col(t - 1));
  const Eigen::MatrixXd pred = stacked_dynamics_ * reg;  // (K d) x (T-1)
  for (Eigen::Index s = 0; s < k; ++s) {
    const Eigen::MatrixXd err = x.bottomRows(t_len - 1).transpose() - pred.middleRows(s * d, d);  // d x (T-1)
    const Eigen::RowVectorXd maha = noise_inv_var_.row(s) * err.array().square().matrix();
    out->col(s).tail(t_len - 1) = (noise_log_norm_[s] - 0.5 * maha.array()).transpose();
  }
}

double SldsModel::Viterbi(const Eigen::MatrixXd& log_e, std::vector<int>* path, Eigen::VectorXd* per_frame) const {
  const Eigen::Index t_len = log_e.rows(), k = log_e.cols();
  per_frame->resize(t_len);
  if (path) path->assign(t_len, 0);
  if (t_len == 0) return 0.0;
  std::vector<int> back(path ? static_cast<size_t>(t_len * k) : 0);
  Eigen::VectorXd delta = log_initial_ + log_e.row(0).transpose(), next(k);
  double prev_best = 0.0;
  for (Eigen::Index t = 0; t < t_len; ++t) {
    if (t > 0) {
      for (Eigen::Index s = 0; s < k; ++s) {
        Eigen::Index arg;
        const double best = (delta + log_transition_.col(s)).maxCoeff(&arg);
        next[s] = best + log_e(t, s);
        if (path) back[t * k + s] = static_cast<int>(arg);
      }
      std::swap(delta, next);
    }
    const double best = delta.maxCoeff();
    (*per_frame)[t] = best - prev_best;
    prev_best = best;
  }
  if (path) {
    Eigen::Index s;
    delta.maxCoeff(&s);
    for (Eigen::Index t = t_len - 1; t >= 0; --t) {
      (*path)[t] = static_cast<int>(s);
      if (t > 0) s = back[t * k + s];
    }
  }
  return prev_best;
}

double SldsModel::LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const {
  Eigen::MatrixXd log_e;
  LogEmissions(x, &log_e);
  return Viterbi(log_e, nullptr, per_frame);
}

namespace {
struct SldsStream final : StreamState {
  Eigen::MatrixXd history;  // 2 x d: rows t-1 and t-2 (row 0 is the latest)
  Eigen::VectorXd delta, next, regressor, pred;
  long long t = 0;
  double best = 0.0;
};
}  // namespace

std::unique_ptr<StreamState> SldsModel::NewStream() const {
  auto s = std::make_unique<SldsStream>();
  const int k = p_.num_states(), d = dims();
  s->history.resize(2, d);
  s->delta.resize(k);
  s->next.resize(k);
  s->regressor.resize(2 * d + 1);
  s->pred.resize(static_cast<Eigen::Index>(k) * d);
  return s;
}

double SldsModel::Emission(int k, const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::VectorXd* pred) const {
  const Eigen::Index d = dims();
  if (!pred)
    return init_log_norm_[k] - 0.5 * ((x.transpose() - p_.init_means.row(k)).array().square() *
                                      init_inv_var_.row(k).array()).sum();
  return noise_log_norm_[k] -
         0.5 * ((x - pred->segment(static_cast<Eigen::Index>(k) * d, d)).array().square() *
                noise_inv_var_.row(k).transpose().array()).sum();
}

double SldsModel::Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  auto* s = static_cast<SldsStream*>(state);
  const int k = p_.num_states();
  const Eigen::Index d = dims();
  if (s->t == 0) {
    for (int j = 0; j < k; ++j) s->delta[j] = log_initial_[j] + Emission(j, x, nullptr);
  } else {
    s->regressor.head(d) = s->history.row(0).transpose();
    s->regressor.segment(d, d) = (s->t >= 2 ? s->history.row(1) : s->history.row(0)).transpose();
    s->regressor[2 * d] = 1.0;
    s->pred.noalias() = stacked_dynamics_ * s->regressor;
    for (int j = 0; j < k; ++j) s->next[j] = (s->delta + log_transition_.col(j)).maxCoeff() + Emission(j, x, &s->pred);
    std::swap(s->delta, s->next);
  }
  s->history.row(1) = s->history.row(0);
  s->history.row(0) = x.transpose();
  ++s->t;
  const double best = s->delta.maxCoeff();
  const double inc = best - s->best;
  s->best = best;
  return inc;
}

}  // namespace natmo
