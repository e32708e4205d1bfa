// Resampling in time: slerp for rotations, linear for translations. An integer ratio
// (120 Hz -> 30 Hz) picks every k-th frame exactly, as the paper's downsampling did.
#pragma once

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

// How many frames `frames` frames at `from_rate` make at `to_rate` (times k / to_rate
// within the clip), in double: a low source rate multiplies a clip's length (2 frames at
// 0.001 Hz are 30,001 frames at 30 Hz), past what an int holds. Callers with a frame
// limit check this before resampling, not after.
double ResampledFrameCount(double frames, double from_rate, double to_rate);

// Most frames Resample, TimeScale and ResampleCanonicalFrames make (past it,
// RESOURCE_EXHAUSTED naming the clip's rates): 39 hours at 30 Hz, already ~7 GB of a
// 31-joint Motion. A 2-frame clip at 0.001 Hz would ask for 30,001 frames, at 1e-9 Hz
// for more than an int counts.
constexpr double kMaxResampledFrames = 1 << 22;
// ResampledFrameCount as the int a resampler allocates, or RESOURCE_EXHAUSTED when it is
// more than kMaxResampledFrames.
Result<int> CheckedResampledFrameCount(double frames, double from_rate, double to_rate);

// Frames at times k / target_rate for k = 0 .. while within the clip. Returns the input
// unchanged when the rates agree. INVALID_ARGUMENT for a non-positive rate.
Result<Motion> Resample(const Motion& motion, double target_rate);

// Speed change (playback factor 0.5 = half speed), keeping the frame rate: used to build
// slow-motion test clips. Same interpolation as Resample. INVALID_ARGUMENT for a
// non-positive speed.
Result<Motion> TimeScale(const Motion& motion, double speed);

}  // namespace natmo
