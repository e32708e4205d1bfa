#include "core/motion/resample.h"

#include <fmt/format.h>

#include <cmath>

namespace natmo {
namespace {

// Samples `motion` at fractional source frames src_index(k) for k in [0, n).
template <typename IndexFn>
Motion SampleAt(const Motion& motion, int n, double out_rate, IndexFn src_index) {
  Motion out;
  out.skeleton = motion.skeleton;
  out.frame_rate = out_rate;
  out.num_frames = n;
  out.warnings = motion.warnings;
  out.nonfinite = motion.nonfinite;  // frames and lines of the source, where the reader found them
  const int nj = motion.skeleton.num_joints();
  out.rotations.resize(static_cast<size_t>(n) * nj);
  out.translations.resize(static_cast<size_t>(n) * nj);
  for (int k = 0; k < n; ++k) {
    const double s = src_index(k);
    int i0 = static_cast<int>(std::floor(s + 1e-9));
    i0 = std::clamp(i0, 0, motion.num_frames - 1);
    const int i1 = std::min(i0 + 1, motion.num_frames - 1);
    const double a = std::clamp(s - i0, 0.0, 1.0);
    for (int j = 0; j < nj; ++j) {
      if (a < 1e-9 || i0 == i1) {
        out.rotation(k, j) = motion.rotation(i0, j);
        out.translation(k, j) = motion.translation(i0, j);
      } else {
        out.rotation(k, j) = motion.rotation(i0, j).slerp(a, motion.rotation(i1, j)).normalized();
        out.translation(k, j) = (1 - a) * motion.translation(i0, j) + a * motion.translation(i1, j);
      }
    }
    if (!motion.frame_lines.empty()) out.frame_lines.push_back(motion.frame_lines[i0]);
  }
  return out;
}

}  // namespace

double ResampledFrameCount(double frames, double from_rate, double to_rate) {
  if (!(frames >= 1)) return 0.0;
  const double ratio = from_rate / to_rate;  // source frames per output frame
  return std::floor((frames - 1) / ratio + 1e-9) + 1;
}

Result<int> CheckedResampledFrameCount(double frames, double from_rate, double to_rate) {
  const double n = ResampledFrameCount(frames, from_rate, to_rate);
  if (n <= kMaxResampledFrames) return static_cast<int>(n);
  return ResourceExhausted(fmt::format("{:.0f} frames at {:g} Hz are {:.4g} frames at {:g} Hz, more than the {:.0f} "
                                       "that resampling makes",
                                       frames, from_rate, n, to_rate, kMaxResampledFrames));
}

Result<Motion> Resample(const Motion& motion, double target_rate) {
  if (!(target_rate > 0) || !std::isfinite(target_rate))
    return InvalidArgument("target frame rate must be positive, got " + std::to_string(target_rate));
  if (motion.num_frames == 0 || std::abs(motion.frame_rate - target_rate) < 1e-9 * target_rate) return motion;
  NATMO_ASSIGN_OR_RETURN(const int n, CheckedResampledFrameCount(motion.num_frames, motion.frame_rate, target_rate));
  const double ratio = motion.frame_rate / target_rate;
  return SampleAt(motion, n, target_rate, [ratio](int k) { return k * ratio; });
}

Result<Motion> TimeScale(const Motion& motion, double speed) {
  if (!(speed > 0) || !std::isfinite(speed)) return InvalidArgument("speed must be positive");
  if (motion.num_frames == 0) return motion;
  // Playing at `speed` is resampling from speed x the rate back to the rate.
  NATMO_ASSIGN_OR_RETURN(const int n, CheckedResampledFrameCount(motion.num_frames, speed, 1.0));
  return SampleAt(motion, n, motion.frame_rate, [speed](int k) { return k * speed; });
}

}  // namespace natmo
