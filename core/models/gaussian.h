// Batched diagonal-Gaussian log densities, the inner loop of MoG, HMM and SLDS.
#pragma once

#include <Eigen/Core>

namespace natmo {

constexpr double kLog2Pi = 1.8378770664093454836;

// out(t, k) = log N(x_t; means.row(k), diag(variances.row(k))) for T x d data and
// K x d parameters. Two GEMMs: O(T K d). `out` is resized to T x K.
void DiagonalGaussianLogDensity(const Eigen::Ref<const Eigen::MatrixXd>& x, const Eigen::MatrixXd& means,
                                const Eigen::MatrixXd& variances, Eigen::MatrixXd* out);

// log sum_k exp(v_k), stable; -inf for an all -inf vector.
double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v);

}  // namespace natmo
