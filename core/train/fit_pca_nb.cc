#include <Eigen/Eigenvalues>
#include <cmath>

#include "core/train/fit.h"

namespace natmo {

Pca FitPca(const Eigen::MatrixXd& x, double keep, bool standardize) {
  Pca p;
  p.mean = x.colwise().mean();
  Eigen::MatrixXd centered = x.rowwise() - p.mean;
  if (standardize) {
    const Eigen::RowVectorXd sd = (centered.array().square().colwise().mean()).sqrt();
    // Features that barely vary are not blown up: their spread counts as at least 0.02
    // (about 2 degrees of rotation, 2 cm/s of velocity).
    p.scale = sd.array().max(0.02).inverse();
    centered.array().rowwise() *= p.scale.array();
  }
  const Eigen::MatrixXd cov = (centered.transpose() * centered) / std::max<double>(1.0, static_cast<double>(x.rows()));
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(cov);
  const Eigen::VectorXd ev = es.eigenvalues().reverse().cwiseMax(0.0);
  const Eigen::MatrixXd vecs = es.eigenvectors().rowwise().reverse();
  const double total = ev.sum();
  Eigen::Index n = 1;
  double acc = ev[0];
  while (n < ev.size() && total > 0 && acc < keep * total) acc += ev[n++];
  p.components = vecs.leftCols(n);
  // Fix each component's sign (largest entry positive) so results do not depend on the solver.
  for (Eigen::Index c = 0; c < n; ++c) {
    Eigen::Index arg;
    p.components.col(c).cwiseAbs().maxCoeff(&arg);
    if (p.components(arg, c) < 0) p.components.col(c) *= -1.0;
  }
  p.kept_variance = total > 0 ? acc / total : 1.0;
  return p;
}

Result<NaiveBayesParams> FitNaiveBayes(const Eigen::MatrixXd& x, int buckets) {
  if (x.rows() == 0) return InvalidArgument("naive Bayes needs training frames");
  if (buckets < 1) return InvalidArgument("naive Bayes needs at least one bucket");
  NaiveBayesParams p;
  const Eigen::Index d = x.cols();
  p.lo = x.colwise().minCoeff().transpose();
  p.hi = x.colwise().maxCoeff().transpose();
  p.log_density.resize(d, buckets);
  p.log_floor.resize(d);
  const double n = static_cast<double>(x.rows());
  for (Eigen::Index j = 0; j < d; ++j) {
    const double width = p.hi[j] - p.lo[j];
    Eigen::VectorXd count = Eigen::VectorXd::Zero(buckets);
    for (Eigen::Index t = 0; t < x.rows(); ++t) {
      Eigen::Index b = width > 0 ? static_cast<Eigen::Index>((x(t, j) - p.lo[j]) / width * buckets) : 0;
      count[std::min<Eigen::Index>(b, buckets - 1)] += 1;
    }
    // A constant feature: all mass at the value; its "bucket width" is taken as 1e-6.
    const double bucket_width = width > 0 ? width / buckets : 1e-6;
    const Eigen::VectorXd prob = (count.array() + 0.5) / (n + 0.5 * buckets);
    p.log_density.row(j) = (prob.array() / bucket_width).log().transpose();
    p.log_floor[j] = std::log(0.1 * prob.minCoeff() / bucket_width);
  }
  NATMO_RETURN_IF_ERROR(CheckFinite(p.log_density, "naive Bayes densities"));
  return p;
}

}  // namespace natmo
