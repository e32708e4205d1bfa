// Motion-graph style transitions between two clips (Kovar et al. 2002): the end of clip A
// blends into the start of clip B over `blend_frames`, with B's root first aligned to A's
// in the ground plane (heading about +Y and horizontal position). Used to score candidate
// transitions and to build good/bad transition test clips.
#pragma once

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

struct TransitionSpec {
  int from_frame = 0;      // last frame of A kept as is; the blend starts after it
  int to_frame = 0;        // first frame of B kept as is; the blend ends before it
  int blend_frames = 10;
  int context_frames = 30;  // frames of A before and of B after the blend
  // Joint that carries the trajectory (the profile's root: Hips under Bandai-Namco's
  // static joint_Root); its parent chain must be static. B is aligned through it.
  int root_joint = 0;
};

// A[from-context+1 .. from] + blend(A[from+1 ..], B[.. to-1]) + B[to .. to+context-1].
// Both clips must share a skeleton (same joint names) and frame rate. INVALID_ARGUMENT
// when frames fall outside the clips.
Result<Motion> SpliceTransition(const Motion& a, const Motion& b, const TransitionSpec& spec);

}  // namespace natmo
