#include <cmath>
#include <limits>

#include "core/models/gaussian.h"
#include "core/train/fit.h"

namespace natmo {

Result<MixtureParams> FitMixture(const Eigen::MatrixXd& x, int k, const FitOptions& o, FitReport* report) {
  const Eigen::Index n = x.rows(), d = x.cols();
  if (n < k) return InvalidArgument("mixture: " + std::to_string(k) + " components need at least as many frames, got " +
                                    std::to_string(n));
  Rng rng(o.seed);
  const double floor = VarianceFloor(x, o.variance_floor, o.min_variance).mean();
  MixtureParams p;
  {
    const Eigen::MatrixXd sample = SampleRows(x, o.kmeans_max_frames, &rng);
    p.means = KMeans(sample, k, o.kmeans_iterations, &rng);
    const std::vector<int> label = NearestCentroid(x, p.means);
    Eigen::VectorXd count = Eigen::VectorXd::Zero(k), sq = Eigen::VectorXd::Zero(k);
    for (Eigen::Index t = 0; t < n; ++t) {
      count[label[t]] += 1;
      sq[label[t]] += (x.row(t) - p.means.row(label[t])).squaredNorm();
    }
    p.weights = (count.array() + 1.0) / (static_cast<double>(n) + k);
    p.variances = (sq.array() / (count.array() * static_cast<double>(d)).max(1.0)).max(floor);
  }
  const Eigen::VectorXd xx = x.rowwise().squaredNorm();
  double prev = -std::numeric_limits<double>::infinity();
  constexpr Eigen::Index kBlock = 4096;
  Eigen::MatrixXd lj;
  for (int it = 0; it < o.max_iterations; ++it) {
    const MixtureModel model(p);
    Eigen::VectorXd nk = Eigen::VectorXd::Zero(k), sxx = Eigen::VectorXd::Zero(k);
    Eigen::MatrixXd sx = Eigen::MatrixXd::Zero(k, d);
    double ll = 0.0, worst = std::numeric_limits<double>::infinity();
    Eigen::Index worst_frame = 0;
    for (Eigen::Index t0 = 0; t0 < n; t0 += kBlock) {
      const Eigen::Index m = std::min(kBlock, n - t0);
      model.ComponentLogJoint(x.middleRows(t0, m), &lj);
      for (Eigen::Index t = 0; t < m; ++t) {  // lj is K x m: a column per frame
        const double lse = LogSumExp(lj.col(t));
        ll += lse;
        if (lse < worst) {
          worst = lse;
          worst_frame = t0 + t;
        }
        lj.col(t) = (lj.col(t).array() - lse).exp();  // responsibilities
      }
      nk += lj.rowwise().sum();
      sx.noalias() += lj * x.middleRows(t0, m);
      sxx.noalias() += lj * xx.segment(t0, m);
    }
    NATMO_RETURN_IF_ERROR(RecordIteration("mixture EM", it, ll, n, o, report));
    // M-step.
    for (int j = 0; j < k; ++j) {
      if (nk[j] < 1e-6) {
        // A component that lost all its data restarts at the worst-explained frame
        // (then random frames, for several empty components in one iteration).
        const Eigen::Index at = report->reseeded == 0 || j == 0 ? worst_frame : static_cast<Eigen::Index>(rng.Index(n));
        p.means.row(j) = x.row(at);
        p.variances[j] = std::max(floor, p.variances.mean());
        p.weights[j] = 1.0 / static_cast<double>(n);
        ++report->reseeded;
        continue;
      }
      p.means.row(j) = sx.row(j) / nk[j];
      p.variances[j] = std::max(floor, (sxx[j] / nk[j] - p.means.row(j).squaredNorm()) / static_cast<double>(d));
      p.weights[j] = nk[j] / static_cast<double>(n);
    }
    p.weights /= p.weights.sum();
    NATMO_RETURN_IF_ERROR(CheckFinite(p.means, "mixture means"));
    NATMO_RETURN_IF_ERROR(CheckFinite(p.variances, "mixture variances"));
    if (Converged(ll, prev, n, o, report)) break;
    prev = ll;
  }
  return p;
}

}  // namespace natmo
