// Rotation helpers shared by the motion readers/writers and the features.
// Conventions: Quaterniond is Eigen's (w, x, y, z); compositions are right-handed
// and act on column vectors; angles in radians unless a name says _deg.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <span>

namespace natmo {

enum class Axis : int { kX = 0, kY = 1, kZ = 2 };

// Rotation by `angle` radians about a principal axis.
Eigen::Quaterniond AxisRotation(Axis axis, double angle);

// The product R = R_{axes[0]}(angles[0]) · R_{axes[1]}(angles[1]) · … (intrinsic, as listed).
Eigen::Quaterniond ComposeEuler(std::span<const Axis> axes, std::span<const double> angles);

// Inverse of ComposeEuler for 1 to 3 *distinct* axes: angles such that
// ComposeEuler(axes, angles) == q (up to sign). With 3 axes the middle angle is in
// [-pi/2, pi/2]; with fewer axes q must be representable (it is when it came from them).
// Returns false if axes are empty, longer than 3 or repeat an axis.
bool DecomposeEuler(const Eigen::Quaterniond& q, std::span<const Axis> axes, std::span<double> angles_out);

// q or -q, whichever has w >= 0 (the paper's half-sphere).
inline Eigen::Quaterniond ToUpperHemisphere(const Eigen::Quaterniond& q) {
  return q.w() < 0 ? Eigen::Quaterniond(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

// `q` with its sign chosen to be closest to `reference` (for continuity in time).
inline Eigen::Quaterniond AlignSign(const Eigen::Quaterniond& q, const Eigen::Quaterniond& reference) {
  return q.dot(reference) < 0 ? Eigen::Quaterniond(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

// Rotation vector (axis * angle, radians) of a unit quaternion, the short way round (q and
// -q are one rotation).
inline Eigen::Vector3d RotationVector(const Eigen::Quaterniond& q) {
  const Eigen::Quaterniond h = ToUpperHemisphere(q);
  const double s = h.vec().norm();
  if (s < 1e-12) return Eigen::Vector3d::Zero();
  return h.vec() / s * (2.0 * std::atan2(s, h.w()));
}

constexpr double kDegToRad = 0.017453292519943295769;
constexpr double kRadToDeg = 57.295779513082320876;

}  // namespace natmo
