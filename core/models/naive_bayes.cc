#include "core/models/naive_bayes.h"

#include <cmath>

#include "core/models/param_checks.h"

namespace natmo {

Status NaiveBayesParams::Validate() const {
  const auto d = lo.size();
  if (d == 0 || hi.size() != d || log_density.rows() != d || log_floor.size() != d || log_density.cols() < 1)
    return DataLoss("naive Bayes tables have inconsistent sizes");
  if (!lo.allFinite() || !hi.allFinite() || !log_density.allFinite() || !log_floor.allFinite())
    return DataLoss("naive Bayes tables hold non-finite numbers");
  if ((hi.array() < lo.array()).any()) return DataLoss("naive Bayes range has hi < lo");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(lo, "naive Bayes range start"));
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(hi, "naive Bayes range end"));
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(log_density, "naive Bayes log density"));
  return CheckMagnitudes(log_floor, "naive Bayes log floor");
}

double NaiveBayesModel::FrameLogDensity(const double* x, Eigen::Index stride) const {
  const Eigen::Index buckets = p_.log_density.cols();
  double s = 0.0;
  for (Eigen::Index d = 0; d < p_.lo.size(); ++d) {
    const double v = x[d * stride];
    const double width = p_.hi[d] - p_.lo[d];
    if (!(v >= p_.lo[d] && v <= p_.hi[d]) || width <= 0) {
      // A constant training feature (width 0) is matched exactly or not at all.
      s += (width <= 0 && v == p_.lo[d]) ? p_.log_density(d, 0) : p_.log_floor[d];
      continue;
    }
    Eigen::Index b = static_cast<Eigen::Index>((v - p_.lo[d]) / width * static_cast<double>(buckets));
    if (b >= buckets) b = buckets - 1;
    s += p_.log_density(d, b);
  }
  return s;
}

double NaiveBayesModel::LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const {
  per_frame->resize(x.rows());
  for (Eigen::Index t = 0; t < x.rows(); ++t) (*per_frame)[t] = FrameLogDensity(x.data() + t, x.outerStride());
  return per_frame->sum();
}

std::unique_ptr<StreamState> NaiveBayesModel::NewStream() const { return std::make_unique<StreamState>(); }

double NaiveBayesModel::Step(StreamState*, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  return FrameLogDensity(x.data(), 1);
}

}  // namespace natmo
