// HTML reports (issue 8): one self-contained page per clip that plays the skeleton in 3-D
// with every joint coloured by its ensemble member's normalized score, a timeline of the
// windowed score and the members x time heat map; and an index page ranking clips.
// The pages are built from what the daemon answers (a ScoreSequenceResponse with per-frame
// member scores and a ModelInfo), so offline and remote reports are the same page. The
// page's scripts (three.js, Chart.js from Debian, natmo's clip.js) are compiled into the
// binary and inlined: a page opens from a file URL, offline.
#pragma once

#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "natmo/v1/naturalness.pb.h"

namespace natmo::report {

struct ClipPage {
  std::string title;                                   // shown as the clip's name (e.g. its path)
  const Motion* motion = nullptr;                      // the clip as read, any frame rate
  const v1::ScoreSequenceResponse* score = nullptr;    // with frames and member_frames
  const v1::ModelInfo* model = nullptr;                // name, version, members, provenance
  std::string index_href;                              // link back to the index ("" = none)
};

// The page's HTML. INVALID_ARGUMENT when the response lacks per-frame member scores or
// does not match the model; FAILED_PRECONDITION when the skeleton does not fit the
// model's profile.
Result<std::string> RenderClipPage(const ClipPage& page);

struct IndexEntry {
  std::string title;     // clip name
  std::string href;      // its page, relative to the index ("" when it could not be built)
  std::string category;  // optional (natmo-eval: the test-set category)
  std::string error;     // non-empty: this clip failed, and why
  double score = 0.0;
  bool natural = true;
  std::string worst_member;
  std::vector<std::string> flagged;
  // The verdict fields from a clip's score.
  void SetScores(const v1::ScoreSequenceResponse& r) {
    score = r.score();
    natural = r.natural();
    worst_member = r.worst_member();
    flagged.assign(r.flagged().begin(), r.flagged().end());
  }
};

// Clips ranked by score, worst first; failed clips listed last with their errors.
std::string RenderIndexPage(const std::string& heading, const v1::ModelInfo& model, std::vector<IndexEntry> entries);

// A file name for `title`'s page that is safe on every filesystem and unique among `taken`
// (which it extends).
std::string PageFileName(const std::string& title, std::vector<std::string>* taken);

// Renders `page` into dir/file (atomically) and records it in `entry`: href =
// href_prefix + file (relative to the index), the verdict fields from page.score. What
// `natmo report` and natmo-eval's worst-clip pages both do per clip.
Status WriteClipPage(const ClipPage& page, const std::string& dir, const std::string& file,
                     const std::string& href_prefix, IndexEntry* entry);

}  // namespace natmo::report
