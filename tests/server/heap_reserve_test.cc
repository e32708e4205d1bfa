// ReserveHeap: the pages it faults in stay resident after it returns (free() does not hand
// the heap's top back), so a burst of new streams reuses them.
#include "server/heap_reserve.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

namespace natmo::server {
namespace {

long ResidentBytes() {
  long pages = 0, resident = 0;
  std::ifstream("/proc/self/statm") >> pages >> resident;
  return resident * sysconf(_SC_PAGESIZE);
}

TEST(HeapReserveTest, FaultedPagesStayResidentAfterItReturns) {
  const long before = ResidentBytes();
  constexpr size_t kBytes = 32 << 20;
  EXPECT_EQ(ReserveHeap(kBytes), kBytes);
  // Without the trim threshold, freeing the blocks gives the heap's top back and the
  // resident size falls to where it was.
  EXPECT_GE(ResidentBytes() - before, static_cast<long>(kBytes) * 9 / 10);
}

TEST(HeapReserveTest, ZeroReservesNothing) { EXPECT_EQ(ReserveHeap(0), 0u); }

}  // namespace
}  // namespace natmo::server
