#include "core/models/mixture.h"

#include <cmath>

#include "core/models/gaussian.h"
#include "core/models/param_checks.h"

namespace natmo {

Status MixtureParams::Validate() const {
  const auto k = weights.size();
  if (k == 0 || means.rows() != k || variances.size() != k || means.cols() == 0)
    return DataLoss("mixture parameters have inconsistent sizes");
  if (!weights.allFinite() || !means.allFinite() || !variances.allFinite())
    return DataLoss("mixture parameters hold non-finite numbers");
  if ((weights.array() < 0).any() || std::abs(weights.sum() - 1.0) > 1e-6)
    return DataLoss("mixture weights are not a distribution");
  if ((variances.array() <= 0).any()) return DataLoss("mixture variance is not positive");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(means, "mixture mean"));
  return CheckVariances(variances, "mixture variance");
}

MixtureModel::MixtureModel(MixtureParams p) : p_(std::move(p)) {
  const double d = static_cast<double>(p_.means.cols());
  inv_var_ = p_.variances.cwiseInverse();
  scaled_means_ = p_.means.array().colwise() * inv_var_.array();
  log_const_.resize(p_.weights.size());
  for (Eigen::Index k = 0; k < p_.weights.size(); ++k) {
    log_const_[k] = std::log(std::max(p_.weights[k], 1e-300)) - 0.5 * d * (kLog2Pi + std::log(p_.variances[k])) -
                    0.5 * p_.means.row(k).squaredNorm() * inv_var_[k];
  }
}

void MixtureModel::ComponentLogJoint(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const {
  // -|x - mu|^2 / (2 s^2) = -|x|^2/(2 s^2) + x.mu/s^2 - |mu|^2/(2 s^2)
  const Eigen::RowVectorXd xx = x.rowwise().squaredNorm().transpose();
  out->noalias() = scaled_means_ * x.transpose();
  out->noalias() -= (0.5 * inv_var_) * xx;
  out->colwise() += log_const_;
}

double MixtureModel::LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const {
  per_frame->resize(x.rows());
  // Blocks of frames bound the T x K scratch for long clips.
  constexpr Eigen::Index kBlock = 4096;
  Eigen::MatrixXd lj;
  for (Eigen::Index t0 = 0; t0 < x.rows(); t0 += kBlock) {
    const Eigen::Index n = std::min(kBlock, x.rows() - t0);
    ComponentLogJoint(x.middleRows(t0, n), &lj);
    for (Eigen::Index t = 0; t < n; ++t) (*per_frame)[t0 + t] = LogSumExp(lj.col(t));
  }
  return per_frame->sum();
}

namespace {
struct MixtureStream final : StreamState {
  Eigen::VectorXd lj;  // K, sized once: Step does not allocate
};
}  // namespace

std::unique_ptr<StreamState> MixtureModel::NewStream() const {
  auto s = std::make_unique<MixtureStream>();
  s->lj.resize(p_.weights.size());
  return s;
}

double MixtureModel::Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  auto* s = static_cast<MixtureStream*>(state);
  // One row of ComponentLogJoint, in place.
  s->lj.noalias() = scaled_means_ * x;
  s->lj.noalias() -= (0.5 * x.squaredNorm()) * inv_var_;
  s->lj += log_const_;
  return LogSumExp(s->lj);
}

}  // namespace natmo
