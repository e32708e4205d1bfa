// Naive Bayes baseline (§4.4): independent 1-D histograms per feature, 300 buckets over
// the training range; empty buckets and values outside the range get a floor density.
#pragma once

#include <vector>

#include "core/common/status.h"
#include "core/models/model.h"

namespace natmo {

struct NaiveBayesParams {
  Eigen::VectorXd lo, hi;          // per-dimension training range
  Eigen::MatrixXd log_density;     // d x buckets: log of the bucket's probability density
  Eigen::VectorXd log_floor;       // per-dimension density outside the range
  Status Validate() const;
};

class NaiveBayesModel final : public SequenceModel {
 public:
  explicit NaiveBayesModel(NaiveBayesParams p) : p_(std::move(p)) {}
  ModelFamily family() const override { return ModelFamily::kNaiveBayes; }
  int dims() const override { return static_cast<int>(p_.lo.size()); }
  int64_t num_parameters() const override { return p_.log_density.size(); }
  double LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const override;
  std::unique_ptr<StreamState> NewStream() const override;
  double Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const override;
  const NaiveBayesParams& params() const { return p_; }

 private:
  double FrameLogDensity(const double* x, Eigen::Index stride) const;
  NaiveBayesParams p_;
};

}  // namespace natmo
