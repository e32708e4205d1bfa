// Bounds on a model file's numbers that no trained model comes near (features are unit
// quaternions, the trainer floors variances at 1e-10), chosen so that every product a
// member forms from them stays finite. Without them a file holding a variance of 1e-310
// loaded and scored every clip near -1e298 instead of being refused.
#pragma once

#include <Eigen/Core>
#include <string_view>

#include "core/common/status.h"

namespace natmo {

constexpr double kMaxParameterMagnitude = 1e30;
constexpr double kMinParameterVariance = 1e-30, kMaxParameterVariance = 1e30;

// DATA_LOSS naming `what` and the first entry whose magnitude exceeds
// kMaxParameterMagnitude (or is not finite).
Status CheckMagnitudes(const Eigen::Ref<const Eigen::MatrixXd>& m, std::string_view what);
// The same for variances, which must lie in [kMinParameterVariance, kMaxParameterVariance].
Status CheckVariances(const Eigen::Ref<const Eigen::MatrixXd>& v, std::string_view what);

}  // namespace natmo
