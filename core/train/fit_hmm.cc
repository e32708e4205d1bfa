#include <cmath>
#include <limits>

#include "core/train/fit.h"

namespace natmo {
namespace {

constexpr double kTransitionFloor = 1e-8;

// Row-normalise with a floor; an all-zero row becomes uniform.
void NormalizeRows(Eigen::MatrixXd* m, double floor) {
  for (Eigen::Index r = 0; r < m->rows(); ++r) {
    const double s = m->row(r).sum();
    if (!(s > 0)) m->row(r).setConstant(1.0 / static_cast<double>(m->cols()));
    else m->row(r) /= s;
    m->row(r) = m->row(r).cwiseMax(floor);
    m->row(r) /= m->row(r).sum();
  }
}

void NormalizeVector(Eigen::VectorXd* v, double floor) {
  const double s = v->sum();
  if (!(s > 0)) v->setConstant(1.0 / static_cast<double>(v->size()));
  else *v /= s;
  *v = v->cwiseMax(floor);
  *v /= v->sum();
}

// Initial parameters from k-means labels: state = nearest centroid; transitions and the
// initial distribution from the label sequences.
HmmParams InitialHmm(const Sequences& seqs, int k, const FitOptions& o, const Eigen::RowVectorXd& floor, Rng* rng) {
  const Eigen::MatrixXd all = Stack(seqs);
  const Eigen::MatrixXd centroids = KMeans(SampleRows(all, o.kmeans_max_frames, rng), k, o.kmeans_iterations, rng);
  const Eigen::Index d = all.cols();
  const Eigen::RowVectorXd global_var =
      (all.rowwise() - all.colwise().mean()).array().square().colwise().mean().matrix().cwiseMax(floor);
  HmmParams p;
  p.initial = Eigen::VectorXd::Constant(k, 0.1);
  p.transition = Eigen::MatrixXd::Constant(k, k, 0.1);
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(k, d), sq = Eigen::MatrixXd::Zero(k, d);
  Eigen::VectorXd count = Eigen::VectorXd::Zero(k);
  for (const auto& s : seqs) {
    const std::vector<int> label = NearestCentroid(s, centroids);
    p.initial[label[0]] += 1;
    for (Eigen::Index t = 0; t < s.rows(); ++t) {
      sum.row(label[t]) += s.row(t);
      sq.row(label[t]) += s.row(t).cwiseAbs2();
      count[label[t]] += 1;
      if (t > 0) p.transition(label[t - 1], label[t]) += 1;
    }
  }
  p.means = centroids;
  p.variances = global_var.replicate(k, 1);
  for (int j = 0; j < k; ++j) {
    if (count[j] >= 2) {
      p.means.row(j) = sum.row(j) / count[j];
      p.variances.row(j) = (sq.row(j) / count[j] - p.means.row(j).cwiseAbs2()).cwiseMax(floor);
    }
  }
  NormalizeVector(&p.initial, kTransitionFloor);
  NormalizeRows(&p.transition, kTransitionFloor);
  return p;
}

}  // namespace

Result<HmmParams> FitHmm(const Sequences& seqs, int k, const FitOptions& o, FitReport* report) {
  const int64_t n = TotalFrames(seqs);
  if (seqs.empty() || n < k)
    return InvalidArgument("HMM: " + std::to_string(k) + " states need at least as many frames, got " + std::to_string(n));
  const Eigen::Index d = seqs[0].cols();
  Rng rng(o.seed);
  Eigen::RowVectorXd floor;
  Eigen::RowVectorXd global_var;
  {
    const Eigen::MatrixXd all = Stack(seqs);
    floor = VarianceFloor(all, o.variance_floor, o.min_variance);
    global_var = (all.rowwise() - all.colwise().mean()).array().square().colwise().mean().matrix().cwiseMax(floor);
  }
  HmmParams p = InitialHmm(seqs, k, o, floor, &rng);
  double prev = -std::numeric_limits<double>::infinity();
  Eigen::MatrixXd log_b, alpha, beta, bt, v;
  Eigen::VectorXd log_c, ctil;
  for (int it = 0; it < o.max_iterations; ++it) {
    const HmmModel model(p);
    Eigen::VectorXd g0 = Eigen::VectorXd::Zero(k), gsum = Eigen::VectorXd::Zero(k);
    Eigen::MatrixXd xi = Eigen::MatrixXd::Zero(k, k), gx = Eigen::MatrixXd::Zero(k, d), gxx = Eigen::MatrixXd::Zero(k, d);
    double ll = 0.0;
    Eigen::VectorXd m;
    for (const auto& s : seqs) {
      const Eigen::Index t_len = s.rows();
      model.LogEmissions(s, &log_b);  // K x T
      // The forward pass scaled frame t by c~_t = exp(log c_t - max_k log b_t(k)); the
      // backward pass uses the same scale so alpha .* beta is the posterior.
      ll += model.Forward(log_b, &alpha, &log_c, &bt, &m);
      ctil = (log_c - m).array().exp().max(1e-300);
      beta.resize(k, t_len);
      beta.col(t_len - 1).setOnes();
      // v_t = b~_t .* beta_t / c~_t, kept for the expected transitions.
      v.resize(k, t_len);
      for (Eigen::Index t = t_len - 1; t >= 1; --t) {
        v.col(t) = bt.col(t).cwiseProduct(beta.col(t)) / ctil[t];
        beta.col(t - 1).noalias() = p.transition * v.col(t);
      }
      Eigen::MatrixXd gamma = alpha.cwiseProduct(beta);  // K x T
      const Eigen::RowVectorXd cs = gamma.colwise().sum();
      gamma.array().rowwise() /= cs.array().max(1e-300);
      g0 += gamma.col(0);
      gsum += gamma.rowwise().sum();
      gx.noalias() += gamma * s;
      gxx.noalias() += gamma * s.cwiseAbs2();
      if (t_len > 1) xi.noalias() += alpha.leftCols(t_len - 1) * v.rightCols(t_len - 1).transpose();  // times A below
    }
    NATMO_RETURN_IF_ERROR(RecordIteration("HMM Baum-Welch", it, ll, n, o, report));
    // M-step.
    p.initial = g0;
    NormalizeVector(&p.initial, kTransitionFloor);
    xi = xi.cwiseProduct(p.transition);
    for (int j = 0; j < k; ++j) {
      if (gsum[j] < 1e-3) {
        // A state that explains no frame restarts at a random frame with the global spread.
        const auto& seq = seqs[rng.Index(seqs.size())];
        p.means.row(j) = seq.row(static_cast<Eigen::Index>(rng.Index(seq.rows())));
        p.variances.row(j) = global_var;
        xi.row(j).setConstant(1.0);
        ++report->reseeded;
        continue;
      }
      p.means.row(j) = gx.row(j) / gsum[j];
      p.variances.row(j) = (gxx.row(j) / gsum[j] - p.means.row(j).cwiseAbs2()).cwiseMax(floor);
    }
    p.transition = xi;
    NormalizeRows(&p.transition, kTransitionFloor);
    NATMO_RETURN_IF_ERROR(CheckFinite(p.means, "HMM means"));
    NATMO_RETURN_IF_ERROR(CheckFinite(p.variances, "HMM variances"));
    NATMO_RETURN_IF_ERROR(CheckFinite(p.transition, "HMM transitions"));
    if (Converged(ll, prev, n, o, report)) break;
    prev = ll;
  }
  return p;
}

}  // namespace natmo
