// Scratch buffers that stop allocating: grown to the largest size asked of them, never
// shrunk. A scoring thread keeps them across batches (an Eigen matrix would reallocate at
// every new size, and sizes change member by member), mapping Eigen views onto them.
//
// Aligned as Eigen's own matrices are: Eigen peels a reduction's or product's unaligned
// head off by the data's address, so over a buffer that malloc placed at whatever
// 16-byte boundary, the same sums ran in another order from one batch to the next and
// the same frames scored differently in their last bits.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <vector>

namespace natmo {

template <class T>
using ScratchVector = std::vector<T, Eigen::aligned_allocator<T>>;

// The first n elements of *v, growing it if it holds fewer.
template <class T>
T* GrowTo(ScratchVector<T>* v, size_t n) {
  if (v->size() < n) v->resize(n);
  return v->data();
}

}  // namespace natmo
