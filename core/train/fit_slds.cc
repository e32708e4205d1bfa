#include <Eigen/Cholesky>
#include <cmath>
#include <limits>

#include "core/train/fit.h"

namespace natmo {
namespace {

// Sufficient statistics of one state's regression y = W r, r = [x_{t-1}; x_{t-2}; 1].
struct RegressionStats {
  Eigen::MatrixXd rr;  // (2d+1)^2
  Eigen::MatrixXd ry;  // (2d+1) x d
  Eigen::VectorXd yy;  // d (diagonal of Y^T Y)
  double count = 0;
  // Buffered rows, flushed through GEMMs.
  Eigen::MatrixXd rbuf, ybuf;  // rbuf holds regressors as columns
  Eigen::Index filled = 0;

  void Init(Eigen::Index d, Eigen::Index buffer_rows) {
    rr = Eigen::MatrixXd::Zero(2 * d + 1, 2 * d + 1);
    ry = Eigen::MatrixXd::Zero(2 * d + 1, d);
    yy = Eigen::VectorXd::Zero(d);
    rbuf.resize(2 * d + 1, buffer_rows);
    ybuf.resize(buffer_rows, d);
    filled = 0;
    count = 0;
  }
  void Flush() {
    if (filled == 0) return;
    const auto r = rbuf.leftCols(filled);
    const auto y = ybuf.topRows(filled);
    rr.noalias() += r * r.transpose();
    ry.noalias() += r * y;
    yy += y.cwiseAbs2().colwise().sum().transpose();
    filled = 0;
  }
  void Add(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Index t) {
    SldsModel::Regressor(x, t, rbuf.col(filled));
    ybuf.row(filled) = x.row(t);
    ++count;
    if (++filled == rbuf.cols()) Flush();
  }
};

// Ridge solution and residual variances from the statistics.
void SolveRegression(RegressionStats& s, const Eigen::RowVectorXd& floor, Eigen::MatrixXd* w, Eigen::RowVectorXd* noise) {
  s.Flush();
  const Eigen::Index p = s.rr.rows();
  const double lambda = 1e-6 * s.rr.trace() / static_cast<double>(p) + 1e-9;
  const Eigen::MatrixXd reg = s.rr + lambda * Eigen::MatrixXd::Identity(p, p);
  const Eigen::MatrixXd wt = reg.ldlt().solve(s.ry);  // (2d+1) x d
  *w = wt.transpose();
  // Residual per dim: yy - 2 w.ry + w rr w^T.
  const Eigen::MatrixXd rrw = s.rr * wt;  // (2d+1) x d
  Eigen::RowVectorXd res(w->rows());
  for (Eigen::Index j = 0; j < w->rows(); ++j)
    res[j] = s.yy[j] - 2.0 * wt.col(j).dot(s.ry.col(j)) + wt.col(j).dot(rrw.col(j));
  *noise = (res / std::max(s.count, 1.0)).cwiseMax(floor);
}

// M-step: every parameter from hard state paths.
void ParamsFromPaths(const Sequences& seqs, const std::vector<std::vector<int>>& paths, int k,
                     const Eigen::RowVectorXd& floor, const Eigen::RowVectorXd& global_mean,
                     const Eigen::RowVectorXd& global_var, SldsParams* p, FitReport* report) {
  const Eigen::Index d = seqs[0].cols();
  std::vector<RegressionStats> stats(k);
  RegressionStats global;
  for (auto& s : stats) s.Init(d, 512);
  global.Init(d, 2048);
  p->initial = Eigen::VectorXd::Constant(k, 0.1);
  p->transition = Eigen::MatrixXd::Constant(k, k, 0.1);
  Eigen::MatrixXd init_sum = Eigen::MatrixXd::Zero(k, d), init_sq = Eigen::MatrixXd::Zero(k, d);
  Eigen::VectorXd init_count = Eigen::VectorXd::Zero(k);
  for (size_t i = 0; i < seqs.size(); ++i) {
    const auto& x = seqs[i];
    const auto& path = paths[i];
    p->initial[path[0]] += 1;
    init_sum.row(path[0]) += x.row(0);
    init_sq.row(path[0]) += x.row(0).cwiseAbs2();
    init_count[path[0]] += 1;
    for (Eigen::Index t = 1; t < x.rows(); ++t) {
      stats[path[t]].Add(x, t);
      global.Add(x, t);
      p->transition(path[t - 1], path[t]) += 1;
    }
  }
  p->initial /= p->initial.sum();
  for (Eigen::Index r = 0; r < k; ++r) p->transition.row(r) /= p->transition.row(r).sum();
  Eigen::MatrixXd global_w;
  Eigen::RowVectorXd global_noise;
  SolveRegression(global, floor, &global_w, &global_noise);
  p->dynamics.assign(k, Eigen::MatrixXd());
  p->noise_variances.resize(k, d);
  p->init_means.resize(k, d);
  p->init_variances.resize(k, d);
  for (int j = 0; j < k; ++j) {
    Eigen::RowVectorXd noise;
    // A state needs a few frames per regression coefficient; with fewer it takes the
    // dynamics fitted to all frames (and counts as re-seeded when it had none).
    if (stats[j].count < static_cast<double>(2 * d + 1) * 2) {
      p->dynamics[j] = global_w;
      noise = global_noise;
      if (stats[j].count == 0) ++report->reseeded;
    } else {
      SolveRegression(stats[j], floor, &p->dynamics[j], &noise);
    }
    p->noise_variances.row(j) = noise;
    // First-frame Gaussian, shrunk toward the global one by one pseudo-frame.
    p->init_means.row(j) = (init_sum.row(j) + global_mean) / (init_count[j] + 1.0);
    const Eigen::RowVectorXd second = (init_sq.row(j) + (global_var + global_mean.cwiseAbs2())) / (init_count[j] + 1.0);
    p->init_variances.row(j) = (second - p->init_means.row(j).cwiseAbs2()).cwiseMax(floor);
  }
}

}  // namespace

Result<SldsParams> FitSlds(const Sequences& seqs, int k, const FitOptions& o, FitReport* report) {
  const int64_t n = TotalFrames(seqs);
  if (seqs.empty() || n < k)
    return InvalidArgument("SLDS: " + std::to_string(k) + " states need at least as many frames, got " + std::to_string(n));
  Rng rng(o.seed);
  const Eigen::MatrixXd all = Stack(seqs);
  const Eigen::RowVectorXd floor = VarianceFloor(all, o.variance_floor, o.min_variance);
  const Eigen::RowVectorXd global_mean = all.colwise().mean();
  const Eigen::RowVectorXd global_var = (all.rowwise() - global_mean).array().square().colwise().mean().matrix().cwiseMax(floor);
  // Initial segmentation: k-means labels on [x_t, x_t - x_{t-1}] so that states differ in motion, not only pose.
  std::vector<std::vector<int>> paths(seqs.size());
  {
    auto with_velocity = [](const Eigen::MatrixXd& x) {
      Eigen::MatrixXd z(x.rows(), 2 * x.cols());
      z.leftCols(x.cols()) = x;
      z.rightCols(x.cols()).setZero();
      if (x.rows() > 1) z.rightCols(x.cols()).bottomRows(x.rows() - 1) = x.bottomRows(x.rows() - 1) - x.topRows(x.rows() - 1);
      return z;
    };
    Eigen::MatrixXd stacked(n, 2 * all.cols());
    Eigen::Index r = 0;
    for (const auto& s : seqs) {
      stacked.middleRows(r, s.rows()) = with_velocity(s);
      r += s.rows();
    }
    // Scale the velocity half to the pose half so both matter.
    const double pose_sd = std::sqrt(global_var.sum());
    const double vel_sd = std::sqrt((stacked.rightCols(all.cols()).array().square().colwise().mean()).sum()) + 1e-12;
    stacked.rightCols(all.cols()) *= pose_sd / vel_sd;
    const Eigen::MatrixXd centroids = KMeans(SampleRows(stacked, o.kmeans_max_frames, &rng), k, o.kmeans_iterations, &rng);
    const std::vector<int> label = NearestCentroid(stacked, centroids);
    r = 0;
    for (size_t i = 0; i < seqs.size(); ++i) {
      paths[i].assign(label.begin() + r, label.begin() + r + seqs[i].rows());
      r += seqs[i].rows();
    }
  }
  SldsParams p;
  ParamsFromPaths(seqs, paths, k, floor, global_mean, global_var, &p, report);
  double prev = -std::numeric_limits<double>::infinity();
  Eigen::MatrixXd log_e;
  Eigen::VectorXd per_frame;
  for (int it = 0; it < o.max_iterations; ++it) {
    const SldsModel model(p);
    double ll = 0.0;
    for (size_t i = 0; i < seqs.size(); ++i) {
      model.LogEmissions(seqs[i], &log_e);
      ll += model.Viterbi(log_e, &paths[i], &per_frame);
    }
    NATMO_RETURN_IF_ERROR(RecordIteration("SLDS EM", it, ll, n, o, report));
    if (Converged(ll, prev, n, o, report)) break;
    prev = ll;
    ParamsFromPaths(seqs, paths, k, floor, global_mean, global_var, &p, report);
    for (const auto& w : p.dynamics) NATMO_RETURN_IF_ERROR(CheckFinite(w, "SLDS dynamics"));
    NATMO_RETURN_IF_ERROR(CheckFinite(p.noise_variances, "SLDS noise"));
  }
  return p;
}

}  // namespace natmo
