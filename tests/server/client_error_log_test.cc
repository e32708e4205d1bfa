// ClientErrorLog writes at most its rate of lines a second, counts the rest, and says
// how many it left out in the next line it writes.
#include "server/client_error_log.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>

#include <algorithm>
#include <memory>
#include <sstream>
#include <string>

namespace natmo::server {
namespace {

// The default logger, writing into a string for the test's life.
class CapturedLog {
 public:
  CapturedLog() : previous_(spdlog::default_logger()) {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(out_);
    sink->set_pattern("%v");
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("captured", sink));
  }
  ~CapturedLog() { spdlog::set_default_logger(previous_); }
  std::string text() const { return out_.str(); }
  int lines() const {
    const std::string t = text();
    return static_cast<int>(std::count(t.begin(), t.end(), '\n'));
  }

 private:
  std::ostringstream out_;
  std::shared_ptr<spdlog::logger> previous_;
};

TEST(ClientErrorLogTest, WritesItsRateASecondAndReportsWhatItLeftOut) {
  CapturedLog log;
  double now = 100.0;
  ClientErrorLog errors(3, [&now] { return now; });
  for (int i = 0; i < 10; ++i) errors.Info("bad call {}", i);
  EXPECT_EQ(log.lines(), 3) << log.text();
  EXPECT_EQ(errors.suppressed_total(), 7);
  EXPECT_NE(log.text().find("bad call 2"), std::string::npos);
  EXPECT_EQ(log.text().find("bad call 3"), std::string::npos);

  now += 0.5;  // the same second: still full
  errors.Info("bad call {}", 10);
  EXPECT_EQ(log.lines(), 3);
  EXPECT_EQ(errors.suppressed_total(), 8);

  now += 0.6;  // a new second: the count of the left-out lines, then the line
  errors.Info("bad call {}", 11);
  EXPECT_EQ(log.lines(), 5) << log.text();
  EXPECT_NE(log.text().find("8 more client error(s) not logged"), std::string::npos) << log.text();
  EXPECT_NE(log.text().find("bad call 11"), std::string::npos);
  errors.Info("bad call {}", 12);
  EXPECT_EQ(log.lines(), 6) << "the count is reported once";
}

TEST(ClientErrorLogTest, RateZeroWritesEveryLine) {
  CapturedLog log;
  ClientErrorLog errors(0, [] { return 0.0; });
  for (int i = 0; i < 50; ++i) errors.Info("bad call {}", i);
  EXPECT_EQ(log.lines(), 50);
  EXPECT_EQ(errors.suppressed_total(), 0);
}

}  // namespace
}  // namespace natmo::server
