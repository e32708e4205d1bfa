// Heap the daemon faults in at start and keeps, so that a burst of new streams takes memory
// that is already mapped instead of waiting while the kernel zeroes fresh pages: on huge
// pages (glibc.malloc.hugetlb=1) each first touch of 2 MiB clears 2 MiB, and 200
// StreamStarts at once raised the other streams' p99 to 50 ms that way (docs/RELIABILITY.md).
#pragma once

#include <cstddef>

namespace natmo::server {

// Faults `bytes` of malloc's heap in and keeps them: free() stops handing the heap's top
// back to the kernel below `bytes` plus a margin (M_TRIM_THRESHOLD); malloc_trim still
// does, which is what MemoryGuard calls under memory pressure. Returns the bytes reserved:
// fewer when memory runs short, 0 for 0.
size_t ReserveHeap(size_t bytes);

}  // namespace natmo::server
