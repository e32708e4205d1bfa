// ClampedExp (core/common/clamped_exp.h) against Eigen's own `.max(-80.0f).exp()`, bit for
// bit: the HMM's scoring recursion took Eigen's exp before, and the default model's bytes
// (its calibration scores) must not depend on which of the two computed them.
#include "core/common/clamped_exp.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

namespace natmo {
namespace {

// Eigen's packet exp of `in` (padded to whole packets with -80, so that no element takes
// libm's scalar expf).
std::vector<float> EigenPacketExp(const std::vector<float>& in) {
  Eigen::ArrayXf x = Eigen::ArrayXf::Constant(static_cast<Eigen::Index>((in.size() + 7) / 8 * 8), -80.0f);
  for (size_t i = 0; i < in.size(); ++i) x[static_cast<Eigen::Index>(i)] = in[i];
  const Eigen::ArrayXf y = x.max(-80.0f).exp();
  return {y.data(), y.data() + in.size()};
}

void ExpectSameBits(const std::vector<float>& in) {
  const std::vector<float> want = EigenPacketExp(in);
  std::vector<float> got(in.size());
  ClampedExp(in.data(), got.data(), static_cast<Eigen::Index>(in.size()));
  int shown = 0;
  for (size_t i = 0; i < in.size(); ++i) {
    if (std::isnan(want[i])) {
      EXPECT_TRUE(std::isnan(got[i])) << "exp(" << in[i] << ")";
      continue;
    }
    if (std::bit_cast<uint32_t>(got[i]) != std::bit_cast<uint32_t>(want[i]) && shown++ < 10)
      ADD_FAILURE() << "exp(max(" << in[i] << ", -80)): " << got[i] << " != Eigen's " << want[i];
  }
  EXPECT_EQ(shown, 0) << "elements differing from Eigen's exp";
}

TEST(ClampedExpTest, MatchesEigenBitForBitOverTheScoringRange) {
  // Every 97th float of [-1, 0] (the range where most of exp's polynomial is exercised),
  // then random values over what relative emissions can be, and past the clamp.
  std::vector<float> in;
  for (uint32_t bits = std::bit_cast<uint32_t>(-0.0f); bits <= std::bit_cast<uint32_t>(-1.0f); bits += 97)
    in.push_back(std::bit_cast<float>(bits));
  std::mt19937 g(7);
  std::uniform_real_distribution<float> wide(-120.0f, 0.0f), positive(0.0f, 88.0f);
  for (int i = 0; i < 1 << 20; ++i) in.push_back(wide(g));
  for (int i = 0; i < 1 << 14; ++i) in.push_back(positive(g));
  ASSERT_GT(in.size(), 10'000'000u);
  ExpectSameBits(in);
}

TEST(ClampedExpTest, EdgesTailsAndInPlace) {
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> edges = {0.0f, -0.0f, -80.0f, std::nextafter(-80.0f, 0.0f), std::nextafter(-80.0f, -100.0f),
                                    -inf, -1e30f, 1e-30f, -1e-30f, -0.5f * std::log(2.0f), 88.0f, nan,
                                    -std::numeric_limits<float>::denorm_min()};
  ExpectSameBits(edges);
  // exp(-inf) is the clamp's value, not 0: the recursion never sees a zero emission.
  float v = -inf;
  ClampedExp(&v, &v, 1);
  EXPECT_GT(v, 0.0f);
  EXPECT_LT(v, 1e-34f);
  // Above 88 (which relative emissions never are) the input is taken as 88: finite, not
  // the garbage a power of two past float's exponent would make.
  const std::vector<float> high = {88.0f, 88.5f, 89.0f, 1000.0f, 1e30f, inf};
  std::vector<float> high_out(high.size());
  ClampedExp(high.data(), high_out.data(), static_cast<Eigen::Index>(high.size()));
  for (size_t i = 0; i < high.size(); ++i) {
    EXPECT_EQ(std::bit_cast<uint32_t>(high_out[i]), std::bit_cast<uint32_t>(high_out[0])) << "exp(" << high[i] << ")";
    EXPECT_NEAR(high_out[i], std::exp(88.0f), 1e-6f * std::exp(88.0f));
  }
  // Every length's tail takes the same values as whole packets, in place as out of place.
  for (size_t n = 1; n <= 17; ++n) {
    std::vector<float> in(n);
    for (size_t i = 0; i < n; ++i) in[i] = -0.37f * static_cast<float>(i * i);
    ExpectSameBits(in);
    std::vector<float> out(n), same = in;
    ClampedExp(in.data(), out.data(), static_cast<Eigen::Index>(n));
    ClampedExp(same.data(), same.data(), static_cast<Eigen::Index>(n));
    for (size_t i = 0; i < n; ++i) {
      EXPECT_EQ(std::bit_cast<uint32_t>(same[i]), std::bit_cast<uint32_t>(out[i])) << "n " << n << ", element " << i;
      EXPECT_NEAR(out[i], std::exp(std::max(in[i], -80.0f)), 2e-7f * out[i]) << "n " << n << ", element " << i;
    }
  }
  ClampedExp(nullptr, nullptr, 0);  // nothing to do, nothing read
}

}  // namespace
}  // namespace natmo
