// Scratch buffers that stop allocating: grown to the largest size asked of them, never
// shrunk. A scoring thread keeps them across batches (an Eigen matrix would reallocate at
// every new size, and sizes change member by member), mapping Eigen views onto them.
#pragma once

#include <cstddef>
#include <vector>

namespace natmo {

// The first n elements of *v, growing it if it holds fewer.
template <class T>
T* GrowTo(std::vector<T>* v, size_t n) {
  if (v->size() < n) v->resize(n);
  return v->data();
}

}  // namespace natmo
