#include "core/common/clamped_exp.h"

#include <algorithm>

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif

namespace natmo {
namespace {
constexpr float kFloor = -80.0f;
// Above this, 2^m would not fit float's exponent (m = 128 from 88.37 on); exp(88) = 1.65e38.
constexpr float kCeiling = 88.0f;

#if defined(__AVX2__) && defined(__FMA__)
// Eigen 3.4's pexp_float for AVX, step for step, less what cannot act on [-80, 88]: its
// clamps to +-88.723 and the final max with the input (both pass such values through),
// and pldexp's splitting of 2^m (m in [-116, 127] here: one normal power of two, and the
// product by it exact either way).
inline __m256 ExpOfClamped(__m256 v) {
  // Eigen's operand order for max, and the same for min: NaN stays NaN.
  const __m256 x = _mm256_min_ps(_mm256_set1_ps(kCeiling), _mm256_max_ps(_mm256_set1_ps(kFloor), v));
  const __m256 m = _mm256_floor_ps(_mm256_fmadd_ps(x, _mm256_set1_ps(1.44269504088896341f), _mm256_set1_ps(0.5f)));
  __m256 r = _mm256_fmadd_ps(m, _mm256_set1_ps(-0.693359375f), x);
  r = _mm256_fmadd_ps(m, _mm256_set1_ps(2.12194440e-4f), r);
  const __m256 r2 = _mm256_mul_ps(r, r);
  const __m256 r3 = _mm256_mul_ps(r2, r);
  __m256 y = _mm256_fmadd_ps(_mm256_set1_ps(1.9875691500E-4f), r, _mm256_set1_ps(1.3981999507E-3f));
  __m256 y1 = _mm256_fmadd_ps(_mm256_set1_ps(4.1665795894E-2f), r, _mm256_set1_ps(1.6666665459E-1f));
  const __m256 y2 = _mm256_add_ps(r, _mm256_set1_ps(1.0f));
  y = _mm256_fmadd_ps(y, r, _mm256_set1_ps(8.3334519073E-3f));
  y1 = _mm256_fmadd_ps(y1, r, _mm256_set1_ps(5.0000001201E-1f));
  y = _mm256_fmadd_ps(y, r3, y1);
  y = _mm256_fmadd_ps(y, r2, y2);
  // 2^m from its exponent bits (m is integral: the conversion is exact).
  const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(m), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(y, _mm256_castsi256_ps(e));
}
#endif

// One packet of 8: out8 = exp(min(max(in8, -80), 88)).
inline void ExpOf8(const float* in8, float* out8) {
#if defined(__AVX2__) && defined(__FMA__)
  _mm256_storeu_ps(out8, ExpOfClamped(_mm256_loadu_ps(in8)));
#else
  // Eigen's own packets (an aligned fixed-size array: no scalar head or tail).
  Eigen::Array<float, 8, 1> p = Eigen::Map<const Eigen::Array<float, 8, 1>>(in8);
  p = p.max(kFloor).min(kCeiling).exp();
  Eigen::Map<Eigen::Array<float, 8, 1>> out(out8);
  out = p;
#endif
}
}  // namespace

void ClampedExp(const float* in, float* out, Eigen::Index n) {
  Eigen::Index i = 0;
  for (; i + 8 <= n; i += 8) ExpOf8(in + i, out + i);
  if (i < n) {  // the tail through one padded packet, so that every element takes the same path
    alignas(32) float lanes[8];
    std::fill(lanes, lanes + 8, kFloor);
    std::copy(in + i, in + n, lanes);
    ExpOf8(lanes, lanes);
    std::copy(lanes, lanes + (n - i), out + i);
  }
}

}  // namespace natmo
