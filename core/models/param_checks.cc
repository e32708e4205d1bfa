#include "core/models/param_checks.h"

#include <cmath>
#include <fmt/format.h>

namespace natmo {
namespace {
template <typename InRange>
Status CheckEntries(const Eigen::Ref<const Eigen::MatrixXd>& m, std::string_view what, std::string_view range,
                    InRange in_range) {
  for (Eigen::Index c = 0; c < m.cols(); ++c)
    for (Eigen::Index r = 0; r < m.rows(); ++r)
      if (!in_range(m(r, c)))
        return DataLoss(fmt::format("{} {:g} (row {}, column {}) is outside {}: no trained model holds it", what,
                                    m(r, c), r, c, range));
  return Status::Ok();
}
}  // namespace

Status CheckMagnitudes(const Eigen::Ref<const Eigen::MatrixXd>& m, std::string_view what) {
  return CheckEntries(m, what, fmt::format("[-{0:g}, {0:g}]", kMaxParameterMagnitude),
                      [](double v) { return std::abs(v) <= kMaxParameterMagnitude; });
}

Status CheckVariances(const Eigen::Ref<const Eigen::MatrixXd>& v, std::string_view what) {
  return CheckEntries(v, what, fmt::format("[{:g}, {:g}]", kMinParameterVariance, kMaxParameterVariance),
                      [](double x) { return x >= kMinParameterVariance && x <= kMaxParameterVariance; });
}

}  // namespace natmo
