// The test-set builder (§3.2): labeled copies of held-out natural clips, natural and
// unnatural, one category per kind of flaw. Deterministic for a seed.
//
// Natural: the clips themselves, lightly noised copies, good transitions (splices between
// close poses with a long blend). Unnatural: edited (a limb pushed away over a window),
// keyframed (sparse keys, interpolated), noise (Perlin-like sinusoidal, graded),
// bad transitions (distant poses, short blend), bad cleaning (knees that do not extend
// or swing out, joint flips, marker jitter), glitches (1-3 frame pops), slow (half speed).
#pragma once

#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"

namespace natmo {

struct TestClip {
  std::string name;        // file stem, unique in the set
  std::string category;    // natural, natural_noise, good_transition, edited, keyframed, noise, ...
  bool natural = true;
  std::string source;      // the held-out clip(s) it came from
  std::string parameters;  // key=value;key=value
  Motion motion;
};

struct SourceClip {
  std::string name;
  Motion motion;
  ProfileMatch match;
};

struct TestSetOptions {
  uint64_t seed = 1;
  // Categories to build (empty = all).
  std::vector<std::string> categories;
  // Bad transitions' blend lengths, frames, drawn uniformly (the paper's: 1-3). Longer
  // blends spread the snap over more frames: a development set for the tests that read it.
  int bad_blend_min = 1, bad_blend_max = 3;
};

// All categories, in report order.
const std::vector<std::string>& TestCategories();
bool CategoryIsNatural(const std::string& category);

// One clip per source per category (transitions pair each source with another).
Result<std::vector<TestClip>> BuildTestSet(const std::vector<SourceClip>& sources, const TestSetOptions& options);

// The individual corruptions, exposed for tests. `rng_seed` makes each deterministic.
Motion Keyframe(const Motion& m, int key_every);
Motion AddSinusoidalNoise(const Motion& m, const ProfileMatch& match, const std::vector<int>& joints, double amplitude_deg,
                          double min_hz, double max_hz, uint64_t rng_seed);

}  // namespace natmo
