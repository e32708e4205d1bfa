// Acclaim ASF (skeleton) and AMC (motion) reader and writer, as in the CMU database.
// Supports :units (mass, length, angle deg|rad), root order/axis/position/orientation,
// per-bone axis frames (any order, C = product in reverse of the listed order), dof
// order and limits, bones without dofs, :FULLY-SPECIFIED and :DEGREES/:RADIANS.
#pragma once

#include <string>
#include <string_view>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

// Parses an ASF. meters_per_unit is set from `:units length` by the CMU convention
// (file values are inches times `length`): 0.0254 / length.
Result<Skeleton> ParseAsf(std::string_view text, const std::string& source);

// Parses an AMC against its ASF skeleton. AMC files carry no frame rate: the caller
// gives it (the CMU database is 120 Hz). A bone's local rotation is C*M*C^-1 where
// M composes the dofs in reverse listed order (rx ry rz -> Rz*Ry*Rx).
Result<Motion> ParseAmc(std::string_view text, const std::string& source, const Skeleton& skeleton,
                        double frame_rate);

// Writers. WriteAmc needs a skeleton read from ASF (its dofs and axis frames); it
// returns FAILED_PRECONDITION for other skeletons.
std::string WriteAsf(const Skeleton& skeleton);
Result<std::string> WriteAmc(const Motion& motion);

}  // namespace natmo
