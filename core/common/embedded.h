// Files compiled into the binary (skeleton profiles, the default model) by
// cmake/NatmoEmbed.cmake, so natmo runs without a data directory.
#pragma once
#include <span>
#include <string_view>

namespace natmo {
struct EmbeddedFile {
  std::string_view name;
  std::string_view bytes;
};
}  // namespace natmo
