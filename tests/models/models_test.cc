// Model families: exact forward likelihood, EM monotonicity, parameter recovery,
// streaming == offline, determinism for a seed.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/models/gaussian.h"
#include "core/models/hmm.h"
#include "core/models/mixture.h"
#include "core/models/naive_bayes.h"
#include "core/models/slds.h"
#include "core/train/fit.h"

namespace natmo {
namespace {

double LogNormalDiag(const Eigen::VectorXd& x, const Eigen::VectorXd& mu, const Eigen::VectorXd& var) {
  double s = 0;
  for (Eigen::Index i = 0; i < x.size(); ++i)
    s += -0.5 * (std::log(2 * M_PI * var[i]) + (x[i] - mu[i]) * (x[i] - mu[i]) / var[i]);
  return s;
}

HmmParams TinyHmm() {
  HmmParams p;
  p.initial = Eigen::Vector3d(0.5, 0.3, 0.2);
  p.transition.resize(3, 3);
  p.transition << 0.8, 0.15, 0.05, 0.1, 0.7, 0.2, 0.25, 0.25, 0.5;
  p.means.resize(3, 2);
  p.means << 0, 0, 3, 1, -2, 4;
  p.variances.resize(3, 2);
  p.variances << 1, 0.5, 0.7, 2, 1.5, 0.3;
  return p;
}

TEST(HmmTest, ForwardEqualsBruteForceEnumeration) {
  const HmmParams p = TinyHmm();
  const HmmModel model(p);
  Eigen::MatrixXd x(5, 2);
  x << 0.1, -0.3, 2.5, 1.2, -1.0, 3.0, 0.0, 0.5, 3.3, 0.7;
  // Sum over all 3^5 state paths.
  double total = 0;
  for (int code = 0; code < 243; ++code) {
    int c = code;
    std::vector<int> s(5);
    for (int t = 0; t < 5; ++t) {
      s[t] = c % 3;
      c /= 3;
    }
    double lp = std::log(p.initial[s[0]]);
    for (int t = 0; t < 5; ++t) {
      if (t > 0) lp += std::log(p.transition(s[t - 1], s[t]));
      lp += LogNormalDiag(x.row(t).transpose(), p.means.row(s[t]).transpose(), p.variances.row(s[t]).transpose());
    }
    total += std::exp(lp);
  }
  // Training's double recursion to 1e-10; scoring's float recursion to its stated ~1e-6
  // relative precision (hmm.h).
  Eigen::MatrixXd log_b, alpha;
  Eigen::VectorXd log_c;
  model.LogEmissions(x, &log_b);
  EXPECT_NEAR(model.Forward(log_b, &alpha, &log_c), std::log(total), 1e-10);
  Eigen::VectorXd per_frame;
  const double tol = 2e-6 * std::abs(std::log(total));
  EXPECT_NEAR(model.LogLikelihood(x, &per_frame), std::log(total), tol);
  EXPECT_NEAR(per_frame.sum(), std::log(total), tol);
}

TEST(HmmTest, ForwardSurvivesExtremeEmissions) {
  HmmParams p = TinyHmm();
  p.transition << 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0;  // no way out of a state
  const HmmModel model(p);
  Eigen::MatrixXd x(3, 2);
  x << 0, 0, 1e3, -1e3, -2, 4;  // frame 1 is astronomically far from everything
  Eigen::VectorXd per_frame;
  const double ll = model.LogLikelihood(x, &per_frame);
  EXPECT_TRUE(std::isfinite(ll));
  EXPECT_LT(ll, -1e5);
}

// Sample from an HMM.
Sequences SampleHmm(const HmmParams& p, int sequences, int length, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n01;
  std::uniform_real_distribution<double> u;
  auto draw = [&](const Eigen::VectorXd& prob) {
    double r = u(g);
    for (Eigen::Index k = 0; k < prob.size(); ++k)
      if ((r -= prob[k]) <= 0) return static_cast<int>(k);
    return static_cast<int>(prob.size() - 1);
  };
  Sequences out;
  for (int s = 0; s < sequences; ++s) {
    Eigen::MatrixXd x(length, p.means.cols());
    int state = draw(p.initial);
    for (int t = 0; t < length; ++t) {
      if (t > 0) state = draw(p.transition.row(state).transpose());
      for (Eigen::Index d = 0; d < x.cols(); ++d)
        x(t, d) = p.means(state, d) + std::sqrt(p.variances(state, d)) * n01(g);
    }
    out.push_back(x);
  }
  return out;
}

// An HMM shaped like a trained one: every transition at the trainer's floor (1e-8) but a
// few per row, which scoring splits into the floor and a sparse part (hmm.h).
HmmParams FlooredHmm(int k, int d, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  HmmParams p;
  p.initial = Eigen::VectorXd::Constant(k, 1.0 / k);
  p.transition = Eigen::MatrixXd::Constant(k, k, 1e-8);
  for (int j = 0; j < k; ++j) {
    p.transition(j, j) = 0.9;
    for (int e = 0; e < 3; ++e) p.transition(j, static_cast<int>(u(g) * k) % k) += 0.1 * u(g);
    p.transition.row(j) /= p.transition.row(j).sum();
  }
  p.means = Eigen::MatrixXd::NullaryExpr(k, d, [&] { return 4.0 * u(g) - 2.0; });
  p.variances = Eigen::MatrixXd::NullaryExpr(k, d, [&] { return 0.05 + 0.3 * u(g); });
  return p;
}

// The floor-plus-sparse product equals the dense double recursion (training's Forward) to
// the float recursion's precision, one stream at a time (180 states: the gathered product)
// and in batches (60 and 180 states: columns of streams added; 10 streams, so a full
// group of 8 and a partial one), with streams joining a batch unstarted and one frame
// that underflows every emission.
TEST(HmmTest, SparseTransitionsScoreAsTheDenseDoubleRecursion) {
  for (const int k : {60, 180}) {
    const HmmParams p = FlooredHmm(k, 6, 7);
    const HmmModel model(p);
    Sequences seqs = SampleHmm(p, 10, 50, 11);
    seqs[1].row(20).setConstant(1e3);  // astronomically far from every state
    for (size_t s = 0; s < seqs.size(); ++s) {
      Eigen::MatrixXd log_b, alpha;
      Eigen::VectorXd log_c, per_frame;
      model.LogEmissions(seqs[s], &log_b);
      const double exact = model.Forward(log_b, &alpha, &log_c);
      const double total = model.LogLikelihood(seqs[s], &per_frame);
      ASSERT_TRUE(std::isfinite(exact));
      for (Eigen::Index t = 0; t < log_c.size(); ++t)
        EXPECT_NEAR(per_frame[t], log_c[t], 1e-5 * std::max(1.0, std::abs(log_c[t]))) << k << " states, frame " << t;
      EXPECT_NEAR(total, exact, 1e-6 * std::abs(exact)) << k;
    }
    // Batches: stream s starts at frame s (the others' first batch finds it unstarted).
    std::vector<std::unique_ptr<StreamState>> states;
    for (size_t s = 0; s < seqs.size(); ++s) states.push_back(model.NewStream());
    for (int t = 0; t < 50; ++t) {
      std::vector<StreamState*> in;
      std::vector<size_t> which;
      for (size_t s = 0; s < seqs.size(); ++s)
        if (t >= static_cast<int>(s)) {
          in.push_back(states[s].get());
          which.push_back(s);
        }
      Eigen::MatrixXd x(in.size(), 6);
      for (size_t r = 0; r < which.size(); ++r) x.row(r) = seqs[which[r]].row(t - static_cast<int>(which[r]));
      std::vector<double> ll(in.size());
      model.StepBatch(in.data(), x, ll.data());
      for (size_t r = 0; r < which.size(); ++r) {
        Eigen::MatrixXd log_b, alpha;
        Eigen::VectorXd log_c;
        model.LogEmissions(seqs[which[r]].topRows(t - static_cast<int>(which[r]) + 1), &log_b);
        model.Forward(log_b, &alpha, &log_c);
        const double want = log_c[log_c.size() - 1];
        EXPECT_NEAR(ll[r], want, 1e-5 * std::max(1.0, std::abs(want))) << k << " states, stream " << which[r] << " frame " << t;
      }
    }
  }
}

// The dynamics gain is log p(x_t | past) - log sum_k pi_k N(x_t; k), pi the stationary
// distribution (pi A = pi), computed here from scratch in double: offline, one stream
// stepping (Step) and batches of streams (StepBatch, 60 states: dense; 180: sparse) all
// give it, on sampled sequences and on a frame far from every state (the log-space path).
TEST(HmmTest, DynamicsGainIsThePredictionOverTheStationaryMixture) {
  for (const int k : {3, 60, 180}) {
    const HmmParams p = k == 3 ? TinyHmm() : FlooredHmm(k, 6, 5);
    const HmmModel model(p);
    ASSERT_TRUE(model.has_dynamics_gain());
    const Eigen::VectorXd& pi = model.stationary();
    EXPECT_NEAR(pi.sum(), 1.0, 1e-12);
    EXPECT_LT((pi.transpose() * p.transition - pi.transpose()).cwiseAbs().maxCoeff(), 1e-12) << k;
    Sequences seqs = SampleHmm(p, 4, 40, 3);
    seqs[2].row(25).setConstant(60.0);  // far from every state: float underflows
    std::vector<std::unique_ptr<StreamState>> one, many;
    for (size_t s = 0; s < seqs.size(); ++s) one.push_back(model.NewStream()), many.push_back(model.NewStream());
    std::vector<Eigen::VectorXd> offline(seqs.size());
    for (size_t s = 0; s < seqs.size(); ++s) {
      Eigen::VectorXd per_frame, plain;
      const double total = model.LogLikelihoodAndGain(seqs[s], &per_frame, &offline[s]);
      EXPECT_DOUBLE_EQ(total, model.LogLikelihood(seqs[s], &plain)) << "the gain changes no log-likelihood";
      ASSERT_EQ(offline[s].size(), seqs[s].rows());
      Eigen::MatrixXd log_b, alpha;
      Eigen::VectorXd log_c;
      model.LogEmissions(seqs[s], &log_b);
      model.Forward(log_b, &alpha, &log_c);
      for (Eigen::Index t = 0; t < log_c.size(); ++t) {
        Eigen::VectorXd terms = log_b.col(t) + pi.array().log().matrix();
        const double mx = terms.maxCoeff();
        const double want = log_c[t] - (mx + std::log((terms.array() - mx).exp().sum()));
        const double tol = 1e-4 * std::max(1.0, std::abs(want));
        EXPECT_NEAR(offline[s][t], want, tol) << k << " states, sequence " << s << " frame " << t;
        EXPECT_NEAR(model.Step(one[s].get(), seqs[s].row(t).transpose()), log_c[t], 1e-4 * std::max(1.0, std::abs(log_c[t])));
        EXPECT_NEAR(model.LastGain(*one[s]), want, tol) << k << " states, streamed, sequence " << s << " frame " << t;
      }
    }
    for (Eigen::Index t = 0; t < 40; ++t) {
      std::vector<StreamState*> in;
      Eigen::MatrixXd x(static_cast<Eigen::Index>(seqs.size()), p.means.cols());
      for (size_t s = 0; s < seqs.size(); ++s) in.push_back(many[s].get()), x.row(static_cast<Eigen::Index>(s)) = seqs[s].row(t);
      std::vector<double> ll(in.size());
      model.StepBatch(in.data(), x, ll.data());
      for (size_t s = 0; s < seqs.size(); ++s)
        EXPECT_NEAR(model.LastGain(*many[s]), offline[s][t], 1e-4 * std::max(1.0, std::abs(offline[s][t])))
            << k << " states, batched, sequence " << s << " frame " << t;
    }
  }
  // A splice: the second half of a sequence from another state's neighbourhood, which the
  // first half's last state rarely reaches; the gain falls at the splice, and only there.
  HmmParams p = TinyHmm();
  p.transition << 0.98, 0.019, 0.001, 0.001, 0.98, 0.019, 0.019, 0.001, 0.98;
  const HmmModel model(p);
  Eigen::MatrixXd x(40, 2);
  for (int t = 0; t < 40; ++t) x.row(t) = t < 20 ? p.means.row(0) : p.means.row(2);  // state 0 -> 2: 0.001
  Eigen::VectorXd per_frame, gain;
  model.LogLikelihoodAndGain(x, &per_frame, &gain);
  Eigen::Index lowest;
  gain.tail(38).minCoeff(&lowest);
  EXPECT_EQ(lowest + 2, 20) << "the lowest gain past the start is the spliced frame";
  EXPECT_LT(gain[20], -3.0);
  EXPECT_GT(gain[30], 0.0) << "the past predicts a frame like the one before";
  // Families without a gain say so.
  EXPECT_FALSE(NaiveBayesModel(NaiveBayesParams{}).has_dynamics_gain());
}

// Matches fitted states to true ones by nearest mean.
std::vector<int> MatchStates(const Eigen::MatrixXd& truth, const Eigen::MatrixXd& fitted) {
  std::vector<int> m(truth.rows());
  for (Eigen::Index k = 0; k < truth.rows(); ++k) {
    Eigen::Index best;
    (fitted.rowwise() - truth.row(k)).rowwise().squaredNorm().minCoeff(&best);
    m[k] = static_cast<int>(best);
  }
  return m;
}

TEST(HmmTest, BaumWelchRecoversParametersAndNeverDecreasesLikelihood) {
  HmmParams truth = TinyHmm();
  truth.means << 0, 0, 6, 2, -5, 7;  // well separated
  const Sequences seqs = SampleHmm(truth, 40, 150, 11);
  FitOptions o;
  o.seed = 3;
  o.max_iterations = 60;
  o.tolerance = 1e-9;
  FitReport report;
  auto fit = FitHmm(seqs, 3, o, &report);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  ASSERT_TRUE(fit->Validate().ok());
  for (size_t i = 1; i < report.log_likelihood_trace.size(); ++i)
    EXPECT_GE(report.log_likelihood_trace[i], report.log_likelihood_trace[i - 1] - 1e-6 * std::abs(report.log_likelihood_trace[i - 1]))
        << "iteration " << i;
  const auto m = MatchStates(truth.means, fit->means);
  std::set<int> distinct(m.begin(), m.end());
  ASSERT_EQ(distinct.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT((fit->means.row(m[k]) - truth.means.row(k)).norm(), 0.15) << "state " << k;
    for (int d = 0; d < 2; ++d) EXPECT_NEAR(fit->variances(m[k], d), truth.variances(k, d), 0.2 * truth.variances(k, d));
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(fit->transition(m[k], m[j]), truth.transition(k, j), 0.04);
  }
}

TEST(HmmTest, SameSeedSameModelAndStatesWithoutDataAreHandled) {
  const Sequences seqs = SampleHmm(TinyHmm(), 5, 40, 2);
  FitOptions o;
  o.seed = 9;
  o.max_iterations = 8;
  FitReport r1, r2;
  auto a = FitHmm(seqs, 12, o, &r1);
  auto b = FitHmm(seqs, 12, o, &r2);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->means, b->means);
  EXPECT_EQ(a->transition, b->transition);
  // Constant data: every state but one has nothing to explain; no NaN anywhere.
  Sequences flat = {Eigen::MatrixXd::Constant(50, 3, 0.25)};
  FitReport r3;
  auto c = FitHmm(flat, 6, o, &r3);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_TRUE(c->Validate().ok());
  EXPECT_TRUE(c->means.allFinite());
  EXPECT_TRUE(c->variances.allFinite());
}

TEST(MixtureTest, EmNeverDecreasesLikelihoodAndRecoversMeans) {
  std::mt19937_64 g(5);
  std::normal_distribution<double> n01;
  Eigen::MatrixXd x(3000, 3);
  const Eigen::MatrixXd centres = (Eigen::MatrixXd(3, 3) << 0, 0, 0, 8, 0, 0, 0, 8, 8).finished();
  for (int t = 0; t < 3000; ++t)
    for (int d = 0; d < 3; ++d) x(t, d) = centres(t % 3, d) + (0.5 + 0.5 * (t % 3)) * n01(g);
  FitOptions o;
  o.max_iterations = 100;
  o.tolerance = 1e-10;
  FitReport report;
  auto fit = FitMixture(x, 3, o, &report);
  ASSERT_TRUE(fit.ok());
  ASSERT_TRUE(fit->Validate().ok());
  for (size_t i = 1; i < report.log_likelihood_trace.size(); ++i)
    EXPECT_GE(report.log_likelihood_trace[i], report.log_likelihood_trace[i - 1] - 1e-9 * std::abs(report.log_likelihood_trace[i - 1]));
  const auto m = MatchStates(centres, fit->means);
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT((fit->means.row(m[k]) - centres.row(k)).norm(), 0.15);
    const double sd = 0.5 + 0.5 * k;
    EXPECT_NEAR(fit->variances[m[k]], sd * sd, 0.15 * sd * sd);
    EXPECT_NEAR(fit->weights[m[k]], 1.0 / 3, 0.02);
  }
}

TEST(MixtureTest, ComponentsThatLoseTheirDataAreReseeded) {
  Eigen::MatrixXd x(200, 2);
  for (int t = 0; t < 200; ++t) x.row(t) = Eigen::RowVector2d(t % 2, 0);  // two distinct points, five components
  FitOptions o;
  o.max_iterations = 10;
  FitReport report;
  auto fit = FitMixture(x, 5, o, &report);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_TRUE(fit->Validate().ok());
  const MixtureModel model(*fit);
  Eigen::VectorXd pf;
  EXPECT_TRUE(std::isfinite(model.LogLikelihood(x, &pf)));
}

SldsParams TrueSlds() {
  SldsParams p;
  p.initial = Eigen::VectorXd::Constant(2, 0.5);  // (a Vector2d temporary trips GCC 12's -Warray-bounds)
  p.transition.resize(2, 2);
  p.transition << 0.95, 0.05, 0.05, 0.95;
  p.init_means = Eigen::MatrixXd::Zero(2, 2);
  p.init_variances = Eigen::MatrixXd::Ones(2, 2);
  // State 0: a damped oscillator per dimension; state 1: decay toward an offset. Both stable.
  const double rho = 0.97, w = 0.2;
  Eigen::MatrixXd a0(2, 5), a1(2, 5);
  a0 << 2 * rho * std::cos(w), 0, -rho * rho, 0, 0, 0, 2 * rho * std::cos(w), 0, -rho * rho, 0;
  a1 << 0.5, 0, 0.2, 0, 0.6, 0, 0.5, 0, 0.2, -0.9;
  p.dynamics = {a0, a1};
  p.noise_variances = (Eigen::MatrixXd(2, 2) << 0.01, 0.01, 0.04, 0.04).finished();
  return p;
}

Sequences SampleSlds(const SldsParams& p, int sequences, int length, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n01;
  std::uniform_real_distribution<double> u;
  Sequences out;
  for (int q = 0; q < sequences; ++q) {
    Eigen::MatrixXd x(length, 2);
    int state = u(g) < p.initial[0] ? 0 : 1;
    x.row(0) << n01(g), n01(g);
    for (int t = 1; t < length; ++t) {
      if (u(g) > p.transition(state, state)) state = 1 - state;
      Eigen::VectorXd r(5);
      SldsModel::Regressor(x, t, r);
      const Eigen::VectorXd mean = p.dynamics[state] * r;
      for (int d = 0; d < 2; ++d) x(t, d) = mean[d] + std::sqrt(p.noise_variances(state, d)) * n01(g);
    }
    out.push_back(x);
  }
  return out;
}

TEST(SldsTest, HardEmRecoversDynamicsAndNeverDecreasesTheObjective) {
  const SldsParams truth = TrueSlds();
  const Sequences seqs = SampleSlds(truth, 30, 200, 4);
  FitOptions o;
  o.max_iterations = 30;
  o.tolerance = 1e-10;
  FitReport report;
  auto fit = FitSlds(seqs, 2, o, &report);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  ASSERT_TRUE(fit->Validate().ok());
  for (size_t i = 1; i < report.log_likelihood_trace.size(); ++i)
    EXPECT_GE(report.log_likelihood_trace[i], report.log_likelihood_trace[i - 1] - 1e-6 * std::abs(report.log_likelihood_trace[i - 1]));
  // Match states by the noise level (0.01 vs 0.04).
  const int s0 = fit->noise_variances(0, 0) < fit->noise_variances(1, 0) ? 0 : 1;
  const int s1 = 1 - s0;
  EXPECT_LT((fit->dynamics[s0] - truth.dynamics[0]).cwiseAbs().maxCoeff(), 0.08);
  EXPECT_LT((fit->dynamics[s1] - truth.dynamics[1]).cwiseAbs().maxCoeff(), 0.12);
  EXPECT_NEAR(fit->noise_variances(s0, 0), 0.01, 0.003);
  EXPECT_NEAR(fit->noise_variances(s1, 1), 0.04, 0.01);
  EXPECT_NEAR(fit->transition(s0, s0), 0.95, 0.03);
}

TEST(SldsTest, ViterbiScoreIsTheBestPathsLogLikelihood) {
  const SldsParams p = TrueSlds();
  const SldsModel model(p);
  const Sequences seqs = SampleSlds(p, 1, 6, 8);
  const Eigen::MatrixXd& x = seqs[0];
  // Brute force over 2^6 paths: max of log p(x, path).
  double best = -1e300;
  for (int code = 0; code < 64; ++code) {
    double lp = 0;
    for (int t = 0; t < 6; ++t) {
      const int s = (code >> t) & 1;
      if (t == 0) {
        lp += std::log(p.initial[s]) + LogNormalDiag(x.row(0).transpose(), p.init_means.row(s).transpose(),
                                                      p.init_variances.row(s).transpose());
      } else {
        lp += std::log(p.transition((code >> (t - 1)) & 1, s));
        Eigen::VectorXd r(5);
        SldsModel::Regressor(x, t, r);
        lp += LogNormalDiag(x.row(t).transpose(), p.dynamics[s] * r, p.noise_variances.row(s).transpose());
      }
    }
    best = std::max(best, lp);
  }
  Eigen::VectorXd pf;
  EXPECT_NEAR(model.LogLikelihood(x, &pf), best, 1e-9);
  EXPECT_NEAR(pf.sum(), best, 1e-9);
}

// Streaming gives the same per-frame scores as the offline pass, for every family.
void ExpectStreamingMatches(const SequenceModel& model, const Eigen::MatrixXd& x) {
  Eigen::VectorXd offline;
  const double total = model.LogLikelihood(x, &offline);
  auto state = model.NewStream();
  double sum = 0;
  for (Eigen::Index t = 0; t < x.rows(); ++t) {
    const double v = model.Step(state.get(), x.row(t).transpose());
    EXPECT_NEAR(v, offline[t], 1e-9 * std::max(1.0, std::abs(offline[t]))) << ModelFamilyName(model.family()) << " frame " << t;
    sum += v;
  }
  EXPECT_NEAR(sum, total, 1e-8 * std::max(1.0, std::abs(total))) << ModelFamilyName(model.family());
}

TEST(StreamingTest, EveryFamilyStreamsTheOfflineScores) {
  const Sequences hseqs = SampleHmm(TinyHmm(), 3, 60, 1);
  FitOptions o;
  o.max_iterations = 5;
  FitReport r;
  ExpectStreamingMatches(HmmModel(*FitHmm(hseqs, 4, o, &r)), hseqs[0]);
  ExpectStreamingMatches(MixtureModel(*FitMixture(Stack(hseqs), 4, o, &r)), hseqs[1]);
  ExpectStreamingMatches(NaiveBayesModel(*FitNaiveBayes(Stack(hseqs), 30)), hseqs[2]);
  const Sequences sseqs = SampleSlds(TrueSlds(), 3, 80, 2);
  ExpectStreamingMatches(SldsModel(*FitSlds(sseqs, 2, o, &r)), sseqs[0]);
}

TEST(NaiveBayesTest, HistogramDensityAndFloor) {
  Eigen::MatrixXd x(4, 1);
  x << 0, 0.1, 0.9, 1.0;
  auto p = FitNaiveBayes(x, 2);
  ASSERT_TRUE(p.ok());
  const NaiveBayesModel model(*p);
  Eigen::MatrixXd q(3, 1);
  q << 0.2, 0.8, 5.0;
  Eigen::VectorXd pf;
  model.LogLikelihood(q, &pf);
  // Each bucket holds 2 of 4 frames: (2 + 0.5) / (4 + 1) / 0.5 = 1.0 density.
  EXPECT_NEAR(pf[0], 0.0, 1e-12);
  EXPECT_NEAR(pf[1], 0.0, 1e-12);
  EXPECT_NEAR(pf[2], std::log(0.1 * 0.5 / 0.5), 1e-12);  // outside the range: the floor
}

TEST(PcaTest, KeepsTheRequestedVariance) {
  std::mt19937_64 g(1);
  std::normal_distribution<double> n01;
  Eigen::MatrixXd x(2000, 4);
  for (int t = 0; t < 2000; ++t) x.row(t) << 10 * n01(g), 3 * n01(g), 0.1 * n01(g), 0.01 * n01(g);
  const Pca p99 = FitPca(x, 0.99);
  EXPECT_EQ(p99.output_dims(), 2);
  EXPECT_GE(p99.kept_variance, 0.99);
  const Pca p999 = FitPca(x, 0.99995);
  EXPECT_EQ(p999.output_dims(), 3);
  const Eigen::MatrixXd y = p99.Project(x);
  EXPECT_NEAR(y.col(0).squaredNorm() / 2000, 100, 8);
  EXPECT_TRUE(p99.Validate().ok());
}

}  // namespace
}  // namespace natmo
