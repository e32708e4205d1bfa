// BVH (Biovision hierarchy) reader and writer, for any skeleton: each joint's own
// channel order, position channels on any joint, End Site, Frame Time.
#pragma once

#include <string>
#include <string_view>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

// Parses a whole BVH file. `source` names the input in error messages ("path:line: ...").
// Rotation channels compose in the order listed (Zrotation Xrotation Yrotation -> Rz*Rx*Ry);
// position channels replace the OFFSET. The result has passed Motion::Validate().
Result<Motion> ParseBvh(std::string_view text, const std::string& source);

// Writes `motion` as BVH. Joints read from BVH keep their channels; other joints (e.g.
// from ASF) get "Zrotation Xrotation Yrotation" plus position channels on the root.
// Values are printed with 10 significant digits so a round trip holds to 1e-6.
std::string WriteBvh(const Motion& motion);

}  // namespace natmo
