// Text from motion files is bytes: joint names and comments in Latin-1 or Windows-1252 are
// common in old BVH/ASF files. Protobuf string fields, gRPC status messages and JSON must be
// UTF-8, so text that crosses those edges goes through AsUtf8 first.
#pragma once

#include <string>
#include <string_view>

namespace natmo {

// True if `s` is well-formed UTF-8 (no overlongs, surrogates or code points past U+10FFFF).
bool IsValidUtf8(std::string_view s);
// `s` unchanged when it is valid UTF-8; otherwise each byte that does not start a valid
// sequence is read as Latin-1 (so "H\xe9" becomes "Hé", not a replacement character).
std::string AsUtf8(std::string_view s);

}  // namespace natmo
