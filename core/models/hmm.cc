#include "core/models/hmm.h"

#include <cmath>
#include <limits>

#include "core/models/gaussian.h"

namespace natmo {

Status HmmParams::Validate() const {
  const auto k = initial.size();
  if (k == 0 || transition.rows() != k || transition.cols() != k || means.rows() != k || variances.rows() != k ||
      variances.cols() != means.cols() || means.cols() == 0)
    return DataLoss("HMM parameters have inconsistent sizes");
  if (!initial.allFinite() || !transition.allFinite() || !means.allFinite() || !variances.allFinite())
    return DataLoss("HMM parameters hold non-finite numbers");
  if ((initial.array() < 0).any() || std::abs(initial.sum() - 1.0) > 1e-6)
    return DataLoss("HMM initial distribution does not sum to 1");
  if ((transition.array() < 0).any() || ((transition.rowwise().sum().array() - 1.0).abs() > 1e-6).any())
    return DataLoss("HMM transition rows do not sum to 1");
  if ((variances.array() <= 0).any()) return DataLoss("HMM variance is not positive");
  return Status::Ok();
}

HmmModel::HmmModel(HmmParams p) : p_(std::move(p)) {
  transition_t_ = p_.transition.transpose();
  log_transition_ = p_.transition.array().max(1e-300).log();
  log_initial_ = p_.initial.array().max(1e-300).log();
  inv_var_ = p_.variances.cwiseInverse();
  log_norm_ = -0.5 * (p_.variances.array().log().rowwise().sum() + static_cast<double>(dims()) * kLog2Pi);
}

int64_t HmmModel::num_parameters() const {
  const int64_t k = p_.num_states(), d = dims();
  return (k - 1) + k * (k - 1) + 2 * k * d;
}

void HmmModel::LogEmissions(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const {
  // K x T = -0.5 * inv_var (x^2)^T + (mu .* inv_var) x^T + log_norm - 0.5 sum mu^2 inv_var
  out->noalias() = -0.5 * inv_var_ * x.cwiseAbs2().transpose();
  out->noalias() += p_.means.cwiseProduct(inv_var_) * x.transpose();
  out->colwise() += log_norm_ - 0.5 * p_.means.cwiseAbs2().cwiseProduct(inv_var_).rowwise().sum();
}

double HmmModel::ForwardStep(const Eigen::VectorXd* alpha_prev, const Eigen::Ref<const Eigen::VectorXd>& log_b,
                             Eigen::Ref<Eigen::VectorXd> alpha, Eigen::VectorXd* scratch, double* max_log_b) const {
  const double m = log_b.maxCoeff();
  *max_log_b = m;
  if (!std::isfinite(m)) return -std::numeric_limits<double>::infinity();
  if (alpha_prev) alpha.noalias() = transition_t_ * *alpha_prev;
  else alpha = p_.initial;
  alpha.array() *= (log_b.array() - m).exp();
  const double c = alpha.sum();
  if (c > 1e-280 && std::isfinite(c)) {
    alpha /= c;
    return std::log(c) + m;
  }
  // Underflow (the likely states are nearly unreachable): redo this step in log space.
  scratch->resize(alpha.size());
  for (Eigen::Index k = 0; k < alpha.size(); ++k) {
    if (alpha_prev) {
      double best = -std::numeric_limits<double>::infinity(), acc = 0.0;
      for (Eigen::Index j = 0; j < alpha.size(); ++j) {
        const double v = std::log(std::max((*alpha_prev)[j], 1e-300)) + log_transition_(j, k);
        if (v > best) {
          acc = acc * std::exp(best - v) + 1.0;
          best = v;
        } else {
          acc += std::exp(v - best);
        }
      }
      (*scratch)[k] = best + std::log(acc) + log_b[k];
    } else {
      (*scratch)[k] = log_initial_[k] + log_b[k];
    }
  }
  const double lc = LogSumExp(*scratch);
  alpha = ((*scratch).array() - lc).exp();
  return lc;
}

double HmmModel::Forward(const Eigen::MatrixXd& log_b, Eigen::MatrixXd* alpha, Eigen::VectorXd* log_c,
                         Eigen::MatrixXd* scaled_b, Eigen::VectorXd* log_scale) const {
  const Eigen::Index k = log_b.rows(), t_len = log_b.cols();
  alpha->resize(k, t_len);
  log_c->resize(t_len);
  if (log_scale) log_scale->resize(t_len);
  Eigen::VectorXd prev(k), scratch(k);
  double total = 0.0, m = 0.0;
  for (Eigen::Index t = 0; t < t_len; ++t) {
    (*log_c)[t] = ForwardStep(t == 0 ? nullptr : &prev, log_b.col(t), alpha->col(t), &scratch, &m);
    if (log_scale) (*log_scale)[t] = m;
    total += (*log_c)[t];
    prev = alpha->col(t);
  }
  if (scaled_b) {
    const Eigen::RowVectorXd mx = log_b.colwise().maxCoeff();
    *scaled_b = (log_b.rowwise() - mx).array().exp();
  }
  return total;
}

double HmmModel::LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const {
  Eigen::MatrixXd log_b, alpha;
  LogEmissions(x, &log_b);
  return Forward(log_b, &alpha, per_frame);
}

namespace {
struct HmmStream final : StreamState {
  Eigen::VectorXd alpha, next, log_b, scratch;
  bool started = false;
};
}  // namespace

std::unique_ptr<StreamState> HmmModel::NewStream() const {
  auto s = std::make_unique<HmmStream>();
  const int k = p_.num_states();
  s->alpha.resize(k);
  s->next.resize(k);
  s->log_b.resize(k);
  s->scratch.resize(k);
  return s;
}

double HmmModel::Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  auto* s = static_cast<HmmStream*>(state);
  DiagonalGaussianLogDensityRow(x, p_.means, inv_var_, log_norm_, &s->log_b);
  double m;
  const double lc = ForwardStep(s->started ? &s->alpha : nullptr, s->log_b, s->next, &s->scratch, &m);
  std::swap(s->alpha, s->next);
  s->started = true;
  return lc;
}

}  // namespace natmo
