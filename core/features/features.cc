#include "core/features/features.h"

#include <cmath>

#include "core/common/rotation.h"
#include "core/motion/resample.h"

namespace natmo {
namespace {

void PutQuat(const Eigen::Quaterniond& q, FeatureRow* out, int at) {
  const Eigen::Quaterniond h = ToUpperHemisphere(q);
  (*out)[at] = h.w();
  (*out)[at + 1] = h.x();
  (*out)[at + 2] = h.y();
  (*out)[at + 3] = h.z();
}

// Relative rotation over two frames: central a^-1 b, or one-sided (a^-1 b)^2 at an edge.
Eigen::Quaterniond Delta(const Eigen::Quaterniond* prev, const Eigen::Quaterniond& cur, const Eigen::Quaterniond* next) {
  if (prev && next) return (prev->conjugate() * *next).normalized();
  if (next) {
    const Eigen::Quaterniond d = cur.conjugate() * *next;
    return (d * d).normalized();
  }
  if (prev) {
    const Eigen::Quaterniond d = prev->conjugate() * cur;
    return (d * d).normalized();
  }
  return Eigen::Quaterniond::Identity();
}

}  // namespace

void ComputeFeatureRow(const CanonicalFrame* prev, const CanonicalFrame& cur, const CanonicalFrame* next,
                       double frame_rate, FeatureRow* out) {
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    PutQuat(cur.local[c], out, kRotationOffset + 4 * c);
    PutQuat(Delta(prev ? &prev->local[c] : nullptr, cur.local[c], next ? &next->local[c] : nullptr), out,
            kVelocityOffset + 4 * c);
  }
  // Linear velocity: (p[t+1] - p[t-1]) / (2 dt) in the root frame of t; one-sided at edges.
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  if (prev && next) v = (next->root_position - prev->root_position) * (frame_rate / 2.0);
  else if (next) v = (next->root_position - cur.root_position) * frame_rate;
  else if (prev) v = (cur.root_position - prev->root_position) * frame_rate;
  out->segment<3>(kRootLinearOffset) = cur.root_rotation.conjugate() * v;
  PutQuat(Delta(prev ? &prev->root_rotation : nullptr, cur.root_rotation, next ? &next->root_rotation : nullptr), out,
          kRootAngularOffset);
}

bool CrossesHemisphere(const CanonicalFrame& prev, const CanonicalFrame& cur) {
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (ToUpperHemisphere(prev.local[c]).dot(ToUpperHemisphere(cur.local[c])) < 0) return true;
  return false;
}

CanonicalFrame InterpolateCanonicalFrame(const CanonicalFrame& a, const CanonicalFrame& b, double t) {
  CanonicalFrame out;
  for (int c = 0; c < kNumCanonicalJoints; ++c) out.local[c] = a.local[c].slerp(t, b.local[c]).normalized();
  out.root_rotation = a.root_rotation.slerp(t, b.root_rotation).normalized();
  out.root_position = (1 - t) * a.root_position + t * b.root_position;
  return out;
}

Result<std::vector<CanonicalFrame>> ResampleCanonicalFrames(const std::vector<CanonicalFrame>& in, double rate) {
  if (in.empty() || std::abs(rate - kFeatureRate) < 1e-9 * kFeatureRate) return in;
  NATMO_ASSIGN_OR_RETURN(const int n, CheckedResampledFrameCount(static_cast<double>(in.size()), rate, kFeatureRate));
  const double ratio = rate / kFeatureRate;
  std::vector<CanonicalFrame> out(n);
  const int last = static_cast<int>(in.size()) - 1;
  for (int k = 0; k < n; ++k) {
    const double s = k * ratio;
    const int i0 = std::min(static_cast<int>(std::floor(s + 1e-9)), last);
    const int i1 = std::min(i0 + 1, last);
    const double a = std::clamp(s - i0, 0.0, 1.0);
    out[k] = (a < 1e-9 || i0 == i1) ? in[i0] : InterpolateCanonicalFrame(in[i0], in[i1], a);
  }
  return out;
}

Result<FeatureSequence> ExtractFeaturesFromFrames(const std::vector<CanonicalFrame>& frames, double frame_rate) {
  FeatureSequence seq;
  seq.frame_rate = frame_rate;
  const int n = static_cast<int>(frames.size());
  seq.num_frames = n;
  if (n == 0) return seq;
  std::vector<int> starts = {0};
  for (int f = 1; f < n; ++f)
    if (CrossesHemisphere(frames[f - 1], frames[f])) {
      starts.push_back(f);
      seq.splits.push_back(f);
    }
  starts.push_back(n);
  FeatureRow row;
  for (size_t p = 0; p + 1 < starts.size(); ++p) {
    FeaturePiece piece;
    piece.start_frame = starts[p];
    piece.data.resize(starts[p + 1] - starts[p], kFeatureDims);
    for (int f = starts[p]; f < starts[p + 1]; ++f) {
      // Velocities are representation-free, so they use neighbours across a split.
      ComputeFeatureRow(f > 0 ? &frames[f - 1] : nullptr, frames[f], f + 1 < n ? &frames[f + 1] : nullptr, frame_rate,
                        &row);
      if (!row.allFinite()) return InvalidArgument("frame " + std::to_string(f) + ": features are not finite");
      piece.data.row(f - starts[p]) = row;
    }
    seq.pieces.push_back(std::move(piece));
  }
  return seq;
}

Result<FeatureSequence> ExtractFeatures(const Motion& motion, const Retargeter& rig, std::vector<std::string>* warnings) {
  NATMO_ASSIGN_OR_RETURN(std::vector<CanonicalFrame> frames, rig.Frames(motion, warnings));
  return ExtractFeaturesFromFrames(frames, motion.frame_rate);
}

Result<FeatureSequence> ExtractFeaturesAtModelRate(const Motion& motion, const Retargeter& rig,
                                                   std::vector<std::string>* warnings) {
  NATMO_ASSIGN_OR_RETURN(Motion at_rate, Resample(motion, kFeatureRate));
  return ExtractFeatures(at_rate, rig, warnings);
}

}  // namespace natmo
