// IdleStreams::Sweep ends idle calls a bounded number at a time, so that calls that went
// quiet together are torn down over several sweeps.
#include <gtest/gtest.h>

#include <vector>

#include "server/naturalness_service.h"

namespace natmo::server {
namespace {

class FakeCall final : public IdleExpirable {
 public:
  explicit FakeCall(double last_activity) : last_activity_(last_activity) {}
  bool ExpireIfIdle(double now, double idle_seconds) override {
    if (ended_ || now - last_activity_ < idle_seconds) return false;
    ended_ = true;
    return true;
  }
  bool ended() const { return ended_; }

 private:
  double last_activity_;
  bool ended_ = false;
};

int Ended(const std::vector<FakeCall>& calls) {
  int n = 0;
  for (const auto& c : calls) n += c.ended();
  return n;
}

TEST(IdleStreamsTest, EndsAtMostTheCapEachSweepUntilEveryIdleCallIsEnded) {
  std::vector<FakeCall> calls;
  for (int i = 0; i < 40; ++i) calls.emplace_back(0.0);  // quiet since t = 0
  for (int i = 0; i < 5; ++i) calls.emplace_back(9.0);   // active at t = 9
  IdleStreams idle;
  for (auto& c : calls) idle.Add(&c);
  EXPECT_TRUE(idle.Sweep(10.0, 5.0, 16)) << "stopped at the cap: more may wait";
  EXPECT_EQ(Ended(calls), 16);
  EXPECT_TRUE(idle.Sweep(10.0, 5.0, 16));
  EXPECT_EQ(Ended(calls), 32);
  EXPECT_FALSE(idle.Sweep(10.0, 5.0, 16));
  EXPECT_EQ(Ended(calls), 40);
  EXPECT_FALSE(idle.Sweep(10.0, 5.0, 16));
  EXPECT_EQ(Ended(calls), 40) << "the calls active at t = 9 are not idle for 5 s at t = 10";
  EXPECT_FALSE(idle.Sweep(14.5, 5.0, 16));
  EXPECT_EQ(Ended(calls), 45);
  for (auto& c : calls) idle.Remove(&c);
}

}  // namespace
}  // namespace natmo::server
