// exp(max(v, -80)) over float arrays: the HMM scoring recursion's relative emissions.
// Each element bit for bit as Eigen's packet exp gives it in `.array().max(-80.0f).exp()`
// (its Cephes polynomial, the same operations in the same order), at about half the cost:
// inputs are at most 0 (emissions relative to the frame's best), so after the clamp exp's
// overflow clamps pass them through and its four-factor ldexp (for exponents down to
// -278) reduces to one power of two, exact either way. The same holds up to 88; inputs
// above are taken as 88 (float overflows at 88.72), so no input gives garbage. (Eigen's
// own expression gives a tail shorter than a packet to libm's expf; here the tail takes
// the packet path too. Without AVX2 and FMA this runs Eigen's packets, 8 at a time.)
#pragma once

#include <Eigen/Core>

namespace natmo {

// out[i] = exp(min(max(in[i], -80), 88)) for i < n; `out` may be `in`. NaN stays NaN.
void ClampedExp(const float* in, float* out, Eigen::Index n);

}  // namespace natmo
