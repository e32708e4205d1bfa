// Fitting each model family, and PCA. Offline only (natmo_offline); the runtime
// classes in core/models are built from what these return.
#pragma once

#include "core/common/status.h"
#include "core/features/coordination.h"
#include "core/features/tempo.h"
#include "core/models/hmm.h"
#include "core/models/mixture.h"
#include "core/models/naive_bayes.h"
#include "core/models/pca.h"
#include "core/models/slds.h"
#include "core/train/fit_common.h"

namespace natmo {

// PCA keeping the fewest components that hold `keep` of the variance (at least one).
// `standardize`: on z-scored inputs (the correlation matrix), each feature's spread taken
// as at least 0.02 so that near-constant features are not amplified.
Pca FitPca(const Eigen::MatrixXd& x, double keep, bool standardize = false);

// 1-D histograms with `buckets` buckets over each feature's range; a bucket's density
// is (count + 0.5) / (N + 0.5 B) / width, and outside the range a floor of a tenth of
// the smallest bucket density.
Result<NaiveBayesParams> FitNaiveBayes(const Eigen::MatrixXd& x, int buckets);

// EM for spherical Gaussians from k-means++ seeds; responsibilities via log-sum-exp;
// components whose weight falls to zero are re-seeded at the worst-explained frame.
Result<MixtureParams> FitMixture(const Eigen::MatrixXd& x, int components, const FitOptions& o, FitReport* report);

// Baum-Welch over many sequences in scaled (per-frame normalised) form: the T x K
// emission matrix once per sequence per iteration, expected transitions summed through
// one K x K GEMM per sequence, so memory is O(K^2 + T K). k-means initialisation,
// variance floors, states that receive no data re-seeded.
Result<HmmParams> FitHmm(const Sequences& seqs, int states, const FitOptions& o, FitReport* report);

// Hard (approximate Viterbi) EM for the switching AR(2) model: best switching paths,
// then per-state ridge regressions, diagonal noise, transition counts. Initial
// segmentation from k-means labels. The objective (best-path log-likelihood) does not
// decrease.
Result<SldsParams> FitSlds(const Sequences& seqs, int states, const FitOptions& o, FitReport* report);

// The pose-conditioned tempo model (core/features/tempo.h): k-means (k-means++ seeds, 20
// Lloyd iterations) on up to 50,000 training frames' rotation features, then every
// frame's log omega pooled by its nearest centre. Clusters with fewer than 20 frames take
// the pooled statistics; spreads are floored at 0.05.
Result<TempoModel> FitTempoModel(const std::vector<const FeatureSequence*>& clips, int clusters, uint64_t seed);

// The coordination model (core/features/coordination.h) for `joints` (canonical ids):
// per pose cluster of `clusters`, a ridge regression (penalty 0.3 on summed squares, the
// constant unpenalized) of each joint's rotation on the other joints', from one Gram
// matrix per cluster; residual covariances floored at (0.003)^2. Clusters with fewer than
// 200 frames use the pooled regression. Its calibration (max_mean, max_stddev) is left
// to the caller, which holds the calibration clips.
Result<CoordinationModel> FitCoordinationModel(const std::vector<const FeatureSequence*>& clips,
                                               const TempoModel& clusters, const std::vector<int>& joints,
                                               int window_frames);

}  // namespace natmo
