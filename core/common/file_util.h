// Whole-file reads and atomic writes (temporary file in the same directory + rename),
// so a crash never leaves a half-written model or motion file behind.
#pragma once

#include <string>
#include <string_view>

#include "core/common/status.h"

namespace natmo {

// Reads the whole file; NOT_FOUND if absent, RESOURCE_EXHAUSTED above `max_bytes`.
Result<std::string> ReadFile(const std::string& path, size_t max_bytes = size_t{1} << 31);
// Writes `bytes` to `path` atomically: write + fsync a sibling temp file, rename, fsync the
// directory; a kill at any point leaves the old file or the new one. Temp files of killed
// earlier writers of `path` are removed. A full disk is UNAVAILABLE naming the temp file
// (removed), the old file untouched.
Status WriteFileAtomic(const std::string& path, std::string_view bytes);

}  // namespace natmo
