#include "core/models/gaussian.h"

#include <cmath>
#include <limits>

namespace natmo {

void DiagonalGaussianLogDensity(const Eigen::Ref<const Eigen::MatrixXd>& x, const Eigen::MatrixXd& means,
                                const Eigen::MatrixXd& variances, Eigen::MatrixXd* out) {
  const Eigen::Index d = x.cols();
  const Eigen::MatrixXd inv = variances.cwiseInverse();                 // K x d
  const Eigen::MatrixXd mean_over_var = means.cwiseProduct(inv);        // K x d
  // const_k = -0.5 * (sum mu^2/var + sum log var + d log 2pi)
  const Eigen::VectorXd konst =
      -0.5 * ((means.cwiseProduct(mean_over_var)).rowwise().sum() + variances.array().log().matrix().rowwise().sum() +
              Eigen::VectorXd::Constant(means.rows(), static_cast<double>(d) * kLog2Pi));
  out->noalias() = -0.5 * (x.cwiseProduct(x) * inv.transpose());
  out->noalias() += x * mean_over_var.transpose();
  out->rowwise() += konst.transpose();
}

double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v) {
  const double m = v.maxCoeff();
  if (!std::isfinite(m)) return m;
  return m + std::log((v.array() - m).exp().sum());
}

}  // namespace natmo
