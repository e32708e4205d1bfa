// Loading a motion file by its extension: .bvh, or .amc with its .asf.
#pragma once

#include <string>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

struct MotionFileOptions {
  // For .amc: the skeleton file. Empty = the only .asf in the .amc's directory.
  std::string asf_path;
  // For .amc, which carries no rate: the capture rate (the CMU database is 120 Hz).
  double amc_frame_rate = 120.0;
  size_t max_bytes = size_t{1} << 30;
};

Result<Motion> LoadMotionFile(const std::string& path, const MotionFileOptions& options = {});

// The same from bytes in memory (e.g. a request): format "bvh" or "amc" (then asf_text is needed).
Result<Motion> ParseMotionText(const std::string& format, std::string_view text, std::string_view asf_text,
                               double amc_frame_rate, const std::string& source);

// True for extensions LoadMotionFile reads (.bvh, .amc; case-insensitive).
bool IsMotionFile(const std::string& path);

// Every motion file under `dirs` (recursive), sorted; files are returned as given.
Result<std::vector<std::string>> FindMotionFiles(const std::vector<std::string>& paths);

}  // namespace natmo
