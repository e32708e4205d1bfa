#include "server/heap_reserve.h"

#include <malloc.h>

#include <algorithm>
#include <climits>
#include <cstring>
#include <vector>

namespace natmo::server {

size_t ReserveHeap(size_t bytes) {
  if (bytes == 0) return 0;
  // Blocks under glibc's mmap threshold (128 KiB; fixed once M_TRIM_THRESHOLD is set), so
  // that they come from the heap and coalesce into its top when freed.
  constexpr size_t kBlock = 64 << 10;
  constexpr size_t kMargin = 16 << 20;
  mallopt(M_TRIM_THRESHOLD, static_cast<int>(std::min<size_t>(bytes + kMargin, INT_MAX)));
  std::vector<void*> blocks;
  blocks.reserve(bytes / kBlock + 1);
  size_t reserved = 0;
  while (reserved < bytes) {
    void* p = std::malloc(kBlock);
    if (p == nullptr) break;
    // The first touch is the fault. Not zeros: the compiler may make malloc + memset(0)
    // a calloc, which skips the writes on fresh pages.
    std::memset(p, 0xA5, kBlock);
    blocks.push_back(p);
    reserved += kBlock;
  }
  for (auto it = blocks.rbegin(); it != blocks.rend(); ++it) std::free(*it);
  return std::min(reserved, bytes);
}

}  // namespace natmo::server
