// Request messages -> motion / canonical frames, and scores -> response messages.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/motion.h"
#include "natmo/v1/naturalness.pb.h"

namespace natmo::server {

struct Limits {
  int64_t max_frames = 200000;  // per clip / stream, at the input rate
  int max_streams = 2048;     // StreamScore calls and StreamScoreMany logical streams
  int max_many_calls = 256;   // StreamScoreMany calls, whatever they carry
  // Answers (~1 KiB each) a StreamScore call queues for a client that does not read
  // before it stops reading; a StreamScoreMany call stops at 1/16 as many answer messages
  // (at least 1: each holds a tick's answers for many streams, in 8 KiB blocks).
  int max_queued_answers = 1024;
  int max_transitions = 10000;
  // All open streams' per-frame histories together (StreamHistoryBudget).
  int64_t max_stream_history_bytes = int64_t{4096} << 20;
  // A stream or StreamScoreMany call that neither receives a message nor gets an answer
  // written for this long is ended (DEADLINE_EXCEEDED), so that clients that open streams
  // and go quiet, or never read, cannot hold --max-streams slots for ever. 0: never.
  double stream_idle_seconds = 120;
  // Unary requests this large are scored on the bulk lane (BulkLane), at low priority.
  size_t bulk_request_bytes = size_t{1} << 20;
  // Log lines a second for failed calls (ClientErrorLog); 0: every one.
  int client_error_log_rate = 20;
};

// A request frame as a CanonicalFrame: 18 joints, finite, unit (normalised when within
// 1e-3); canonical-body rotations as sent, or (layout-1 models) with the model profile's
// reference rotations applied. Errors begin "<what> <index>" (built only on error: a frame
// that passes allocates nothing here).
Result<CanonicalFrame> FrameFromProto(const v1::Frame& f, const Ensemble& ensemble, std::string_view what,
                                      int64_t index);
// FAILED_PRECONDITION unless frames said to follow `profile` (empty: the model's) suit the model.
Status CheckFramesProfile(std::string_view profile, const Ensemble& ensemble);

// A request's optional rate: 0 (unset) is `unset`; negative, NaN, infinite or above
// 10 kHz is INVALID_ARGUMENT naming `field` (never silently the default).
Result<double> RateOrDefault(double rate, double unset, std::string_view field);

// RESOURCE_EXHAUSTED (beginning `what`) when `frames` at `rate` exceed the frame limit,
// before or after resampling to 30 Hz: a low rate makes a short clip long (the limit
// bounds the work a request costs, and that is the 30 Hz frames').
Status CheckFrameLimit(std::string_view what, int64_t frames, double rate, const Limits& limits);

// A clip on the canonical body at 30 Hz, from either source (a file of any format and
// rig, or canonical frames). Checks the frame limit.
Result<RiggedClip> ClipFrames(const v1::Clip& clip, const Ensemble& ensemble, const Limits& limits);

// The whole response (members, flags, frames) for one scored clip.
void FillResponse(const Ensemble& ensemble, const ClipScore& score, const v1::ScoreOptions& options,
                  v1::ScoreSequenceResponse* out);
// Scores a loaded clip offline and answers as the daemon would (natmo score --model-file,
// natmo report, natmo-eval's clip pages).
Result<v1::ScoreSequenceResponse> ScoreMotionResponse(const Ensemble& ensemble, const Motion& motion,
                                                      const v1::ScoreOptions& options);

void FillFrameScore(const Ensemble& ensemble, const StreamScorer::FrameResult& r, bool member_frames,
                    v1::FrameScore* out);

}  // namespace natmo::server
