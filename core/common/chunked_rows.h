// Rows of a fixed width appended one at a time into fixed-size chunks. Appending never
// moves what is stored, so a stream's history grows without being copied, and a chunk's
// pages are touched only as its rows are written: a thousand streams started together do
// not reallocate (copy, fault in) their histories in the same moment, as doubling vectors
// would.
#pragma once

#include <algorithm>
#include <cstddef>
#include <memory>
#include <vector>

namespace natmo {

template <class T>
class ChunkedRows {
 public:
  explicit ChunkedRows(size_t width = 0, size_t rows_per_chunk = 256) : width_(width), per_chunk_(rows_per_chunk) {}

  size_t width() const { return width_; }
  size_t rows() const { return rows_; }
  // The memory the rows hold (whole chunks), and what the next Append adds to it (a
  // chunk when the last is full, else nothing).
  size_t allocated_bytes() const { return chunks_.size() * chunk_bytes(); }
  size_t next_append_bytes() const { return rows_ == chunks_.size() * per_chunk_ ? chunk_bytes() : 0; }
  size_t chunk_bytes() const { return width_ * per_chunk_ * sizeof(T); }

  // A new last row (its values unset).
  T* Append() {
    if (rows_ == chunks_.size() * per_chunk_) chunks_.push_back(std::unique_ptr<T[]>(new T[width_ * per_chunk_]));
    return row(rows_++);
  }
  T* row(size_t r) { return chunks_[r / per_chunk_].get() + (r % per_chunk_) * width_; }
  const T* row(size_t r) const { return chunks_[r / per_chunk_].get() + (r % per_chunk_) * width_; }

  // All rows, contiguous and row-major (rows() * width() values).
  std::vector<T> Contiguous() const {
    std::vector<T> out(rows_ * width_);
    for (size_t c = 0; c * per_chunk_ < rows_; ++c) {
      const size_t n = std::min(per_chunk_, rows_ - c * per_chunk_) * width_;
      std::copy(chunks_[c].get(), chunks_[c].get() + n, out.begin() + static_cast<std::ptrdiff_t>(c * per_chunk_ * width_));
    }
    return out;
  }

 private:
  size_t width_, per_chunk_;
  size_t rows_ = 0;
  std::vector<std::unique_ptr<T[]>> chunks_;
};

}  // namespace natmo
