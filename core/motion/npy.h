// A strict reader of NumPy's .npy format (versions 1.0 to 3.0), for the arrays of AMASS
// .npz files: little- and big-endian float32 / float64 (read as double), fixed-width
// strings ('<U', '|S'), C and Fortran order (returned in C order). Everything else (object
// arrays, pickles, integer and complex types, a header that is not the documented dict) is
// INVALID_ARGUMENT naming the array.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace natmo {

struct NpyArray {
  std::vector<size_t> shape;  // () for a scalar
  std::vector<double> values;  // numeric arrays, C order
  std::string text;            // string arrays: the (first) string, trailing NULs removed
  bool is_string = false;
  size_t size() const;
};

Result<NpyArray> ParseNpy(std::string_view bytes, const std::string& what);

}  // namespace natmo
