#include "core/common/rotation.h"

#include <gtest/gtest.h>

#include <random>

namespace natmo {
namespace {

double QuatDistance(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return std::min((a.coeffs() - b.coeffs()).norm(), (a.coeffs() + b.coeffs()).norm());
}

TEST(RotationTest, ComposeMatchesMatrixProductInListedOrder) {
  const std::vector<Axis> axes = {Axis::kZ, Axis::kX, Axis::kY};
  const std::vector<double> angles = {0.3, -0.7, 1.1};
  const Eigen::Matrix3d expected = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                                    Eigen::AngleAxisd(-0.7, Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(1.1, Eigen::Vector3d::UnitY()))
                                       .toRotationMatrix();
  EXPECT_TRUE(ComposeEuler(axes, angles).toRotationMatrix().isApprox(expected, 1e-12));
}

TEST(RotationTest, DecomposeInvertsComposeForEveryOrder) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> any(-3.1, 3.1), mid(-1.5, 1.5);
  const std::vector<std::vector<Axis>> orders = {
      {Axis::kX, Axis::kY, Axis::kZ}, {Axis::kX, Axis::kZ, Axis::kY}, {Axis::kY, Axis::kX, Axis::kZ},
      {Axis::kY, Axis::kZ, Axis::kX}, {Axis::kZ, Axis::kX, Axis::kY}, {Axis::kZ, Axis::kY, Axis::kX},
      {Axis::kX, Axis::kY},           {Axis::kZ, Axis::kX},           {Axis::kY}};
  for (const auto& axes : orders) {
    for (int trial = 0; trial < 200; ++trial) {
      double in[3] = {any(rng), mid(rng), any(rng)};
      const Eigen::Quaterniond q = ComposeEuler(axes, std::span<const double>(in, axes.size()));
      double out[3];
      ASSERT_TRUE(DecomposeEuler(q, axes, out));
      const Eigen::Quaterniond back = ComposeEuler(axes, std::span<const double>(out, axes.size()));
      EXPECT_LT(QuatDistance(q, back), 1e-9);
      // Angles in the canonical range come back exactly.
      for (size_t k = 0; k < axes.size(); ++k) EXPECT_NEAR(in[k], out[k], 1e-9) << "axis " << k;
    }
  }
}

TEST(RotationTest, DecomposeHandlesGimbalLock) {
  const std::vector<Axis> axes = {Axis::kZ, Axis::kY, Axis::kX};
  const double in[3] = {0.4, M_PI / 2, -0.2};
  const Eigen::Quaterniond q = ComposeEuler(axes, in);
  double out[3];
  ASSERT_TRUE(DecomposeEuler(q, axes, out));
  EXPECT_LT(QuatDistance(q, ComposeEuler(axes, out)), 1e-9);
}

TEST(RotationTest, DecomposeRefusesRepeatedAxes) {
  const std::vector<Axis> axes = {Axis::kZ, Axis::kX, Axis::kZ};
  double out[3];
  EXPECT_FALSE(DecomposeEuler(Eigen::Quaterniond::Identity(), axes, out));
}

TEST(RotationTest, UpperHemisphereAndSignAlignment) {
  const Eigen::Quaterniond q(-0.5, 0.5, 0.5, 0.5);
  EXPECT_GE(ToUpperHemisphere(q).w(), 0.0);
  EXPECT_LT(QuatDistance(ToUpperHemisphere(q), q), 1e-15);
  const Eigen::Quaterniond r(0.5, -0.5, -0.5, -0.5);
  EXPECT_GT(AlignSign(q, r).dot(r), 0.0);
}

}  // namespace
}  // namespace natmo
