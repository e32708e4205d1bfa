// What the fitting routines share: options, a deterministic RNG, k-means++ / Lloyd,
// progress reporting. Offline only (natmo_offline).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "core/common/status.h"

namespace natmo {

// A training sequence: one continuous piece, rows are frames.
using Sequences = std::vector<Eigen::MatrixXd>;

struct FitOptions {
  int max_iterations = 40;
  // Stop when the per-frame log-likelihood gains less than this between iterations.
  double tolerance = 1e-4;
  uint64_t seed = 1;
  // Variance floor as a fraction of each dimension's global variance (plus 1e-10 absolute).
  double variance_floor = 1e-3;
  // Absolute per-dimension variance floor in the model's input space (empty: none): the
  // trainer derives it from a feature-noise level so that sub-degree jitter, which no
  // viewer sees, is not judged impossible by states fitted to very smooth capture.
  Eigen::RowVectorXd min_variance;
  // k-means initialisation: frames sampled, Lloyd iterations.
  int kmeans_max_frames = 60000;
  int kmeans_iterations = 15;
  // Called after each EM iteration with (iteration, total log-likelihood, frames).
  std::function<void(int, double, int64_t)> on_iteration;
};

struct FitReport {
  int iterations = 0;
  bool converged = false;
  std::vector<double> log_likelihood_trace;  // total training log-likelihood per iteration
  int reseeded = 0;                          // components/states re-seeded after losing all data
};

// Deterministic for a seed on every platform (no std::*_distribution).
class Rng {
 public:
  explicit Rng(uint64_t seed) : g_(seed) {}
  uint64_t Next() { return g_(); }
  double Uniform() { return static_cast<double>(g_() >> 11) * 0x1.0p-53; }
  size_t Index(size_t n) { return static_cast<size_t>(Uniform() * static_cast<double>(n)) % n; }

 private:
  std::mt19937_64 g_;
};

// Stacks sequences into one matrix (rows = frames).
Eigen::MatrixXd Stack(const Sequences& seqs);
int64_t TotalFrames(const Sequences& seqs);

// Up to `max_rows` rows chosen uniformly without replacement (all when fewer).
Eigen::MatrixXd SampleRows(const Eigen::MatrixXd& x, int max_rows, Rng* rng);

// k-means++ seeding then Lloyd iterations on `x`; returns K x d centroids. Clusters
// that empty are re-seeded at the point farthest from its centroid.
Eigen::MatrixXd KMeans(const Eigen::MatrixXd& x, int k, int iterations, Rng* rng);

// Index of the nearest centroid for each row.
std::vector<int> NearestCentroid(const Eigen::MatrixXd& x, const Eigen::MatrixXd& centroids);

// Per-dimension variance floor: max(fraction * var + 1e-10, min_variance).
Eigen::RowVectorXd VarianceFloor(const Eigen::MatrixXd& x, double fraction,
                                 const Eigen::RowVectorXd& min_variance = Eigen::RowVectorXd());

// Records one EM iteration's training log-likelihood (trace, count, callback); INTERNAL
// when it is not finite. `what` names the algorithm in the error.
Status RecordIteration(const char* what, int iteration, double log_likelihood, int64_t frames, const FitOptions& o,
                       FitReport* report);
// True (and marks the report) when the per-frame gain over `previous` is below tolerance.
bool Converged(double log_likelihood, double previous, int64_t frames, const FitOptions& o, FitReport* report);

// INTERNAL error when a fitted quantity is not finite (a NaN is a bug, not a warning).
Status CheckFinite(const Eigen::MatrixXd& m, const char* what);

}  // namespace natmo
