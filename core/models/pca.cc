#include "core/models/pca.h"

#include "core/models/param_checks.h"

namespace natmo {

Eigen::MatrixXd Pca::Project(const Eigen::Ref<const Eigen::MatrixXd>& x) const {
  if (is_identity()) return x;
  if (scale.size() == 0) return (x.rowwise() - mean) * components;
  return ((x.rowwise() - mean).array().rowwise() * scale.array()).matrix() * components;
}

void Pca::ProjectInPlace(Eigen::Ref<Eigen::MatrixXd> x, Eigen::Ref<Eigen::MatrixXd> out) const {
  if (is_identity()) return;
  x.rowwise() -= mean;
  if (scale.size() != 0) x.array().rowwise() *= scale.array();
  out.noalias() = x * components;
}

void Pca::ProjectRow(const Eigen::Ref<const Eigen::RowVectorXd>& x, Eigen::VectorXd* out) const {
  if (is_identity()) {
    *out = x.transpose();
    return;
  }
  if (scale.size() == 0) out->noalias() = components.transpose() * (x - mean).transpose();
  else out->noalias() = components.transpose() * (x - mean).cwiseProduct(scale).transpose();
}

Status Pca::Validate() const {
  if (is_identity()) return Status::Ok();
  if (components.rows() != mean.size()) return DataLoss("PCA components have " + std::to_string(components.rows()) +
                                                        " rows for a " + std::to_string(mean.size()) + "-D mean");
  if (components.cols() < 1) return DataLoss("PCA keeps no component");
  if (!components.allFinite() || !mean.allFinite() || !scale.allFinite()) return DataLoss("PCA holds non-finite numbers");
  if (scale.size() != 0 && scale.size() != mean.size()) return DataLoss("PCA scale has the wrong size");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(mean, "PCA mean"));
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(components, "PCA component"));
  return CheckMagnitudes(scale, "PCA scale");
}

}  // namespace natmo
