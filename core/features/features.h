// The paper's per-frame features (§3.1): for each of the 18 canonical joints its local
// rotation and its angular velocity (central difference, t-1 -> t+1), both as unit
// quaternions on the w >= 0 half-sphere; the root's angular velocity (quaternion) and
// linear velocity in the root's own frame. 18*4 + 18*4 + 3 + 4 = 151 dimensions.
//
// Layout of a feature row (never reorder: model files depend on it):
//   [0, 72)    rotation of canonical joint j at 4j .. 4j+3   (w, x, y, z)
//   [72, 144)  velocity of canonical joint j at 72+4j ..     (w, x, y, z)
//   [144, 147) root linear velocity, m/s, in the root frame
//   [147, 151) root angular velocity quaternion (w, x, y, z), root frame
//
// The same per-frame function serves offline extraction and streaming
// (FeatureStream), so streamed features equal offline ones by construction.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/retarget/canonical_body.h"
#include "core/retarget/retarget.h"

namespace natmo {

constexpr int kFeatureDims = 151;
constexpr int kRotationOffset = 0;
constexpr int kVelocityOffset = 72;
constexpr int kRootLinearOffset = 144;
constexpr int kRootAngularOffset = 147;
// The rate the paper's features are defined at; models are trained at it.
constexpr double kFeatureRate = 30.0;
// What a model file's features are rotations of (ModelBundle.feature_layout_version; never
// renumber). Layout 1: each of a profile's 18 joints' own local rotation, measured from the
// profile's reference rotations (models before the canonical body). Layout 2: the local
// rotations of the canonical body (core/retarget/canonical_body.h), from any rig.
constexpr int kFeatureLayoutProfile = 1;
constexpr int kFeatureLayoutCanonicalBody = 2;

using FeatureRow = Eigen::Matrix<double, 1, kFeatureDims>;

// The feature row of frame `cur` given its neighbours; a missing neighbour (clip edge)
// makes the difference one-sided over one frame, squared to span two frames like the
// central one. `frame_rate` scales the root's linear velocity to m/s.
void ComputeFeatureRow(const CanonicalFrame* prev, const CanonicalFrame& cur, const CanonicalFrame* next,
                       double frame_rate, FeatureRow* out);

// True where a joint's rotation crosses between half-spheres from `prev` to `cur`: the
// w >= 0 representatives of the two frames point apart, so the sequence splits there.
bool CrossesHemisphere(const CanonicalFrame& prev, const CanonicalFrame& cur);

// A continuous run of frames: rows [0, data.rows()) are frames start .. start+rows-1.
struct FeaturePiece {
  int start_frame = 0;
  Eigen::MatrixXd data;  // T x 151
};

struct FeatureSequence {
  double frame_rate = kFeatureRate;
  int num_frames = 0;
  std::vector<FeaturePiece> pieces;
  // Frames at which a new piece starts because of a hemisphere crossing.
  std::vector<int> splits;
};

// Calls visit(row) for every frame, pieces concatenated in time: how the clip-level
// statistics (tempo, smoothness, coordination) walk a clip.
template <typename Visit>
void ForEachRow(const FeatureSequence& seq, Visit&& visit) {
  for (const auto& piece : seq.pieces)
    for (Eigen::Index t = 0; t < piece.data.rows(); ++t) visit(FeatureRow(piece.data.row(t)));
}

// Features of canonical frames sampled at `frame_rate`. The one place pieces are cut.
Result<FeatureSequence> ExtractFeaturesFromFrames(const std::vector<CanonicalFrame>& frames, double frame_rate);

// Slerp/lerp between two canonical frames (t = 0 gives a).
CanonicalFrame InterpolateCanonicalFrame(const CanonicalFrame& a, const CanonicalFrame& b, double t);
// Frames at times k / kFeatureRate from frames at `rate` (same sampling as Resample(),
// and its RESOURCE_EXHAUSTED past kMaxResampledFrames).
Result<std::vector<CanonicalFrame>> ResampleCanonicalFrames(const std::vector<CanonicalFrame>& frames, double rate);

// Features of a whole clip on the canonical body at its own rate (callers resample to
// kFeatureRate first). Rejects non-finite results with the frame that produced them.
Result<FeatureSequence> ExtractFeatures(const Motion& motion, const Retargeter& rig,
                                        std::vector<std::string>* warnings = nullptr);

// Loads nothing and decides nothing: resamples to kFeatureRate when needed, then extracts.
Result<FeatureSequence> ExtractFeaturesAtModelRate(const Motion& motion, const Retargeter& rig,
                                                   std::vector<std::string>* warnings = nullptr);

}  // namespace natmo
