// A linear projection fitted per feature group (§4: 99% of variance kept for the full
// body, 99.9% for the other groups) before HMM and SLDS. Empty = identity.
#pragma once

#include <Eigen/Core>

#include "core/common/status.h"

namespace natmo {

struct Pca {
  Eigen::RowVectorXd mean;    // 1 x d_in
  // Per-input multipliers applied after centring (1 / standard deviation when fitted
  // standardized); empty = 1. Standardizing keeps small-valued features (velocity
  // quaternions, root angular velocity) from being discarded beside larger ones.
  Eigen::RowVectorXd scale;
  Eigen::MatrixXd components;  // d_in x d_out, orthonormal columns, by decreasing variance
  double kept_variance = 1.0;  // fraction of the training variance the components hold

  bool is_identity() const { return components.size() == 0; }
  int input_dims() const { return static_cast<int>(mean.size()); }
  int output_dims() const { return static_cast<int>(components.cols()); }
  // ((x - mean) .* scale) * components, rows are frames. Identity returns x.
  Eigen::MatrixXd Project(const Eigen::Ref<const Eigen::MatrixXd>& x) const;
  void ProjectRow(const Eigen::Ref<const Eigen::RowVectorXd>& x, Eigen::VectorXd* out) const;
  // Project without allocating: centres and scales `x` in place, the product into `out`
  // (output_dims() columns; unused for the identity, whose projection is `x` itself).
  void ProjectInPlace(Eigen::Ref<Eigen::MatrixXd> x, Eigen::Ref<Eigen::MatrixXd> out) const;
  Status Validate() const;
};

}  // namespace natmo
