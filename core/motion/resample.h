// Resampling in time: slerp for rotations, linear for translations. An integer ratio
// (120 Hz -> 30 Hz) picks every k-th frame exactly, as the paper's downsampling did.
#pragma once

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

// Frames at times k / target_rate for k = 0 .. while within the clip. Returns the input
// unchanged when the rates agree. INVALID_ARGUMENT for a non-positive rate.
Result<Motion> Resample(const Motion& motion, double target_rate);

// Speed change (playback factor 0.5 = half speed), keeping the frame rate: used to build
// slow-motion test clips. Same interpolation as Resample.
Result<Motion> TimeScale(const Motion& motion, double speed);

}  // namespace natmo
