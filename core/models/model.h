// The one model interface (STYLE.md §4): a density over sequences of one feature group's
// vectors. Models are immutable once built and const-thread-safe; streaming keeps its
// state in a caller-owned StreamState so offline and streaming scores use the same code.
//
// Every family (Naive Bayes, MoG, HMM, SLDS) implements it. Fitting lives in core/train
// (the offline library); this header is runtime-only.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string_view>

namespace natmo {

enum class ModelFamily { kNaiveBayes = 1, kMixture = 2, kHmm = 3, kSlds = 4 };  // serialized: never renumber
std::string_view ModelFamilyName(ModelFamily f);  // "nb", "mog", "hmm", "slds"

// Per-stream filtering state; each family defines its own.
class StreamState {
 public:
  virtual ~StreamState() = default;
};

class SequenceModel {
 public:
  virtual ~SequenceModel() = default;
  virtual ModelFamily family() const = 0;
  // Dimension of the vectors the model reads (after any projection the member applies).
  virtual int dims() const = 0;
  // Free parameters, as the paper's Table 1 counts them.
  virtual int64_t num_parameters() const = 0;

  // log p(x_1..T) of one continuous piece (rows are frames), written per frame into
  // `per_frame` (size T) as log p(x_t | x_1..t-1) so that the sum is the total. For SLDS
  // "p" is the best switching path's (approximate Viterbi) score. O(T * cost per frame).
  virtual double LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const = 0;
  // The dynamics gain of each frame: log p(x_t | x_1..t-1) - log pbar(x_t), pbar the
  // model's density of a frame without its past (an HMM's stationary mixture of its
  // states): how much the past helped predict the frame. Natural motion is predicted by
  // its past; at a splice or a glitch the past predicts states the frame is not in,
  // though the frame itself may be a plausible pose. False (and `gain` untouched) for a
  // family without one. Otherwise LogLikelihood's value and `per_frame`, and `gain` (T).
  virtual bool has_dynamics_gain() const { return false; }
  virtual double LogLikelihoodAndGain(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame,
                                      Eigen::VectorXd* gain) const {
    (void)gain;
    return LogLikelihood(x, per_frame);
  }

  // Streaming: a fresh state for one piece, then one call per frame returning the same
  // log p(x_t | x_1..t-1) that LogLikelihood writes. No allocation per Step.
  virtual std::unique_ptr<StreamState> NewStream() const = 0;
  virtual double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const = 0;
  // The dynamics gain of the frame the state last stepped (Step or StepBatch); 0 for a
  // family without one (has_dynamics_gain).
  virtual double LastGain(const StreamState& state) const {
    (void)state;
    return 0.0;
  }
  // Many streams, one frame each: ll[b] = Step(states[b], x.row(b)) for distinct states, to
  // rounding. The default loops Step; a family whose per-frame work is dense arithmetic
  // (HMM emissions) does it for all rows at once, reading its parameters once.
  virtual void StepBatch(StreamState* const* states, const Eigen::Ref<const Eigen::MatrixXd>& x, double* ll) const {
    for (Eigen::Index b = 0; b < x.rows(); ++b) ll[b] = Step(states[b], x.row(b).transpose());
  }
};

}  // namespace natmo
