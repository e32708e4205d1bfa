#include "core/motion/transition.h"

#include <cmath>

namespace natmo {
namespace {

// Heading about +Y of a rotation, measured on the local axis `axis` projected on XZ.
double Heading(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis) {
  const Eigen::Vector3d f = q * axis;
  return std::atan2(f.x(), f.z());
}

// The local axis that stays most horizontal under q (skeletons differ in which axis faces forward).
Eigen::Vector3d HorizontalAxis(const Eigen::Quaterniond& q) {
  Eigen::Vector3d best = Eigen::Vector3d::UnitZ();
  double most = -1;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d a = Eigen::Vector3d::Unit(i);
    const Eigen::Vector3d f = q * a;
    const double h = f.x() * f.x() + f.z() * f.z();
    if (h > most) {
      most = h;
      best = a;
    }
  }
  return best;
}

}  // namespace

Result<Motion> SpliceTransition(const Motion& a, const Motion& b, const TransitionSpec& s) {
  if (a.skeleton.num_joints() != b.skeleton.num_joints())
    return InvalidArgument("transition clips have different skeletons");
  for (int j = 0; j < a.skeleton.num_joints(); ++j)
    if (a.skeleton.joints[j].name != b.skeleton.joints[j].name)
      return InvalidArgument("transition clips have different skeletons (joint " + a.skeleton.joints[j].name + " vs " +
                             b.skeleton.joints[j].name + ")");
  if (std::abs(a.frame_rate - b.frame_rate) > 1e-9) return InvalidArgument("transition clips have different frame rates");
  const int blend = std::max(0, s.blend_frames), ctx = std::max(1, s.context_frames);
  // The blend reads A's frames after from_frame and B's before to_frame. In 64 bits: a
  // request's frame and blend may each be near INT_MAX, and their int sum would overflow.
  if (s.from_frame < 0 || int64_t{s.from_frame} + blend >= a.num_frames)
    return InvalidArgument("from_frame " + std::to_string(s.from_frame) + " + blend " + std::to_string(blend) +
                           " is outside clip A (" + std::to_string(a.num_frames) + " frames)");
  if (int64_t{s.to_frame} - blend < 0 || s.to_frame >= b.num_frames)
    return InvalidArgument("to_frame " + std::to_string(s.to_frame) + " - blend " + std::to_string(blend) +
                           " is outside clip B (" + std::to_string(b.num_frames) + " frames)");
  const int a0 = static_cast<int>(std::max<int64_t>(0, int64_t{s.from_frame} - ctx + 1));
  const int b1 = static_cast<int>(std::min<int64_t>(b.num_frames, int64_t{s.to_frame} + ctx));
  const int nj = a.skeleton.num_joints();
  const int root = s.root_joint;
  if (root < 0 || root >= nj) return InvalidArgument("transition root joint out of range");
  // Align B to A at the blend: B's root at frame (to - blend) onto A's at (from + 1).
  const int ra = s.from_frame + 1, rb = s.to_frame - blend;
  const Eigen::Vector3d axis = HorizontalAxis(a.rotation(ra, root));
  const double dyaw = Heading(a.rotation(ra, root), axis) - Heading(b.rotation(rb, root), axis);
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(dyaw, Eigen::Vector3d::UnitY()));
  Eigen::Vector3d shift = a.translation(ra, root) - yaw * b.translation(rb, root);
  shift.y() = 0;  // keep B's own height
  auto b_aligned_rot = [&](int f, int j) { return j == root ? (yaw * b.rotation(f, j)).normalized() : b.rotation(f, j); };
  auto b_aligned_pos = [&](int f, int j) {
    return j == root ? Eigen::Vector3d(yaw * b.translation(f, j) + shift) : b.translation(f, j);
  };

  Motion out;
  out.skeleton = a.skeleton;
  out.frame_rate = a.frame_rate;
  out.num_frames = (s.from_frame - a0 + 1) + blend + (b1 - s.to_frame);
  out.rotations.reserve(static_cast<size_t>(out.num_frames) * nj);
  out.translations.reserve(static_cast<size_t>(out.num_frames) * nj);
  for (int f = a0; f <= s.from_frame; ++f)
    for (int j = 0; j < nj; ++j) {
      out.rotations.push_back(a.rotation(f, j));
      out.translations.push_back(a.translation(f, j));
    }
  for (int k = 0; k < blend; ++k) {
    // Smooth weights 0 -> 1 (C1 at both ends), as in motion graphs.
    const double p = (k + 1.0) / (blend + 1.0);
    const double w = 2 * p * p * p - 3 * p * p + 1;  // weight of A
    const int fa = s.from_frame + 1 + k, fb = s.to_frame - blend + k;
    for (int j = 0; j < nj; ++j) {
      const Eigen::Quaterniond qb = b_aligned_rot(fb, j);
      out.rotations.push_back(qb.slerp(w, a.rotation(fa, j)).normalized());
      out.translations.push_back(w * a.translation(fa, j) + (1 - w) * b_aligned_pos(fb, j));
    }
  }
  for (int f = s.to_frame; f < b1; ++f)
    for (int j = 0; j < nj; ++j) {
      out.rotations.push_back(b_aligned_rot(f, j));
      out.translations.push_back(b_aligned_pos(f, j));
    }
  NATMO_RETURN_IF_ERROR(out.Validate());
  return out;
}

}  // namespace natmo
