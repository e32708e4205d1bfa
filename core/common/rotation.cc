#include "core/common/rotation.h"

#include <algorithm>
#include <cmath>

namespace natmo {

Eigen::Quaterniond AxisRotation(Axis axis, double angle) {
  Eigen::Vector3d unit = Eigen::Vector3d::Zero();
  unit[static_cast<int>(axis)] = 1.0;
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, unit));
}

Eigen::Quaterniond ComposeEuler(std::span<const Axis> axes, std::span<const double> angles) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (size_t i = 0; i < axes.size(); ++i) q = q * AxisRotation(axes[i], angles[i]);
  return q;
}

namespace {

Eigen::Vector3d Unit(Axis a) {
  Eigen::Vector3d e = Eigen::Vector3d::Zero();
  e[static_cast<int>(a)] = 1.0;
  return e;
}

// Angle of the rotation about `axis` that R represents (R assumed to be one).
double SingleAxisAngle(const Eigen::Matrix3d& r, Axis axis) {
  const int i = static_cast<int>(axis);
  const int j = (i + 1) % 3, k = (i + 2) % 3;
  return std::atan2(r(k, j), r(j, j));
}

// R = R_p(alpha) R_q(beta) for distinct p, q.
void DecomposeTwo(const Eigen::Matrix3d& r, Axis p, Axis q, double* alpha, double* beta) {
  // R^T e_p = R_q(-beta) e_p: the signed angle from e_p to R^T e_p about q is -beta.
  const Eigen::Vector3d ep = Unit(p), eq = Unit(q);
  const Eigen::Vector3d v = r.transpose() * ep;
  *beta = -std::atan2(eq.dot(ep.cross(v)), ep.dot(v));
  const Eigen::Matrix3d rq = AxisRotation(q, *beta).toRotationMatrix();
  *alpha = SingleAxisAngle(r * rq.transpose(), p);
}

}  // namespace

bool DecomposeEuler(const Eigen::Quaterniond& q, std::span<const Axis> axes, std::span<double> angles) {
  if (axes.empty() || axes.size() > 3 || angles.size() < axes.size()) return false;
  for (size_t a = 0; a < axes.size(); ++a)
    for (size_t b = a + 1; b < axes.size(); ++b)
      if (axes[a] == axes[b]) return false;
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  if (axes.size() == 1) {
    angles[0] = SingleAxisAngle(r, axes[0]);
    return true;
  }
  if (axes.size() == 2) {
    DecomposeTwo(r, axes[0], axes[1], &angles[0], &angles[1]);
    return true;
  }
  // Tait-Bryan R = R_i(a) R_j(b) R_k(c); s = +1 for cyclic (i,j,k), -1 otherwise.
  const int i = static_cast<int>(axes[0]), j = static_cast<int>(axes[1]), k = static_cast<int>(axes[2]);
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  const double sb = std::clamp(s * r(i, k), -1.0, 1.0);
  if (std::abs(sb) > 1.0 - 1e-12) {
    // Gimbal lock: a and c rotate about the same line; put it all in a.
    angles[1] = std::asin(sb);
    angles[2] = 0.0;
    const Eigen::Matrix3d rb = AxisRotation(axes[1], angles[1]).toRotationMatrix();
    angles[0] = SingleAxisAngle(r * rb.transpose(), axes[0]);
    return true;
  }
  angles[1] = std::asin(sb);
  angles[0] = std::atan2(-s * r(j, k), r(k, k));
  angles[2] = std::atan2(-s * r(i, j), r(i, i));
  return true;
}

}  // namespace natmo
