#include "core/train/fit_common.h"

#include <cmath>
#include <limits>
#include <numeric>

namespace natmo {

Eigen::MatrixXd Stack(const Sequences& seqs) {
  const int64_t n = TotalFrames(seqs);
  const Eigen::Index d = seqs.empty() ? 0 : seqs[0].cols();
  Eigen::MatrixXd out(n, d);
  Eigen::Index r = 0;
  for (const auto& s : seqs) {
    out.middleRows(r, s.rows()) = s;
    r += s.rows();
  }
  return out;
}

int64_t TotalFrames(const Sequences& seqs) {
  int64_t n = 0;
  for (const auto& s : seqs) n += s.rows();
  return n;
}

Eigen::MatrixXd SampleRows(const Eigen::MatrixXd& x, int max_rows, Rng* rng) {
  if (x.rows() <= max_rows) return x;
  std::vector<Eigen::Index> idx(x.rows());
  std::iota(idx.begin(), idx.end(), 0);
  // Partial Fisher-Yates: the first max_rows entries are the sample.
  for (int i = 0; i < max_rows; ++i) std::swap(idx[i], idx[i + rng->Index(idx.size() - i)]);
  std::sort(idx.begin(), idx.begin() + max_rows);
  Eigen::MatrixXd out(max_rows, x.cols());
  for (int i = 0; i < max_rows; ++i) out.row(i) = x.row(idx[i]);
  return out;
}

namespace {
// Squared distances T x K via |x|^2 - 2 x.c + |c|^2.
// k x n: a contiguous column of distances per point, so the argmin reads memory in order.
void SquaredDistancesT(const Eigen::Ref<const Eigen::MatrixXd>& x, const Eigen::MatrixXd& c,
                       const Eigen::VectorXd& c_norms, Eigen::MatrixXd* d) {
  d->noalias() = -2.0 * c * x.transpose();
  d->rowwise() += x.rowwise().squaredNorm().transpose();
  d->colwise() += c_norms;
}
}  // namespace

std::vector<int> NearestCentroid(const Eigen::MatrixXd& x, const Eigen::MatrixXd& centroids) {
  std::vector<int> out(x.rows());
  constexpr Eigen::Index kBlock = 2048;
  const Eigen::VectorXd c_norms = centroids.rowwise().squaredNorm();
  Eigen::MatrixXd d;
  for (Eigen::Index t0 = 0; t0 < x.rows(); t0 += kBlock) {
    const Eigen::Index n = std::min(kBlock, x.rows() - t0);
    SquaredDistancesT(x.middleRows(t0, n), centroids, c_norms, &d);
    for (Eigen::Index t = 0; t < n; ++t) {
      Eigen::Index k;
      d.col(t).minCoeff(&k);
      out[t0 + t] = static_cast<int>(k);
    }
  }
  return out;
}

Eigen::MatrixXd KMeans(const Eigen::MatrixXd& x, int k, int iterations, Rng* rng) {
  const Eigen::Index n = x.rows(), d = x.cols();
  Eigen::MatrixXd c(k, d);
  // k-means++: each next centre with probability proportional to squared distance.
  c.row(0) = x.row(static_cast<Eigen::Index>(rng->Index(n)));
  Eigen::VectorXd best = (x.rowwise() - c.row(0)).rowwise().squaredNorm();
  for (int j = 1; j < k; ++j) {
    const double total = best.sum();
    Eigen::Index pick = static_cast<Eigen::Index>(rng->Index(n));
    if (total > 0) {
      double u = rng->Uniform() * total;
      for (Eigen::Index i = 0; i < n; ++i) {
        u -= best[i];
        if (u <= 0) {
          pick = i;
          break;
        }
      }
    }
    c.row(j) = x.row(pick);
    best = best.cwiseMin((x.rowwise() - c.row(j)).rowwise().squaredNorm());
  }
  for (int it = 0; it < iterations; ++it) {
    const std::vector<int> label = NearestCentroid(x, c);
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(k, d);
    Eigen::VectorXd count = Eigen::VectorXd::Zero(k);
    for (Eigen::Index i = 0; i < n; ++i) {
      sum.row(label[i]) += x.row(i);
      count[label[i]] += 1;
    }
    bool changed = false;
    for (int j = 0; j < k; ++j) {
      if (count[j] > 0) {
        const Eigen::RowVectorXd nc = sum.row(j) / count[j];
        changed |= (nc - c.row(j)).squaredNorm() > 1e-18;
        c.row(j) = nc;
      } else {
        // Empty cluster: move it to the point worst served by its centroid.
        Eigen::Index far = 0;
        double worst = -1;
        for (Eigen::Index i = 0; i < n; ++i) {
          const double dd = (x.row(i) - c.row(label[i])).squaredNorm();
          if (dd > worst) {
            worst = dd;
            far = i;
          }
        }
        c.row(j) = x.row(far);
        changed = true;
      }
    }
    if (!changed) break;
  }
  return c;
}

Eigen::RowVectorXd VarianceFloor(const Eigen::MatrixXd& x, double fraction, const Eigen::RowVectorXd& min_variance) {
  const Eigen::RowVectorXd mean = x.colwise().mean();
  const Eigen::RowVectorXd var = (x.rowwise() - mean).array().square().colwise().mean();
  Eigen::RowVectorXd floor = (var * fraction).array() + 1e-10;
  if (min_variance.size() == floor.size()) floor = floor.cwiseMax(min_variance);
  return floor;
}

Status RecordIteration(const char* what, int iteration, double ll, int64_t frames, const FitOptions& o, FitReport* report) {
  if (!std::isfinite(ll))
    return Internal(std::string(what) + ": log-likelihood became non-finite at iteration " + std::to_string(iteration));
  report->log_likelihood_trace.push_back(ll);
  report->iterations = iteration + 1;
  if (o.on_iteration) o.on_iteration(iteration + 1, ll, frames);
  return Status::Ok();
}

bool Converged(double ll, double previous, int64_t frames, const FitOptions& o, FitReport* report) {
  if ((ll - previous) / static_cast<double>(frames) < o.tolerance) {
    report->converged = true;
    return true;
  }
  return false;
}

Status CheckFinite(const Eigen::MatrixXd& m, const char* what) {
  if (!m.allFinite()) return Internal(std::string("training produced non-finite ") + what);
  return Status::Ok();
}

}  // namespace natmo
