// Disk and memory limits (issue 30), with the real binaries. A model written to a full
// filesystem (a 6 MiB tmpfs; the test needs the right to mount one and says it skipped
// when it has not) fails with a clear error, leaves no temp file, and the daemon keeps
// serving the model it had. A daemon in a memory cgroup with a hard limit (or, without
// the right to make one, with --max-memory-mb) refuses floods of frames and new streams
// with RESOURCE_EXHAUSTED and lives on; once the floods end it admits new streams again.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "client/lib/natmo_client.h"
#include "tests/fixtures.h"
#include "tests/server/server_process.h"

namespace natmo {
namespace {

using natmo::testing::Binary;
using natmo::testing::RunCommand;
using natmo::testing::ServerProcess;
using natmo::testing::TempDir;

const std::string kDefaultModel = natmo::testing::DefaultModelPath();

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::unique_ptr<client::Client> Connect(const ServerProcess& s) {
  client::ClientOptions o;
  o.address = s.address();
  return std::move(client::Client::Connect(o)).value();
}

// A tmpfs mounted for the test's life.
class SmallFilesystem {
 public:
  SmallFilesystem(const std::string& path, const std::string& size) : path_(path) {
    std::filesystem::create_directories(path);
    mounted_ = ::mount("tmpfs", path.c_str(), "tmpfs", 0, ("size=" + size).c_str()) == 0;
    if (!mounted_) error_ = std::strerror(errno);
  }
  ~SmallFilesystem() {
    if (mounted_) ::umount2(path_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }

 private:
  std::string path_;
  bool mounted_ = false;
  std::string error_;
};

TEST(ResourceLimitsTest, ModelWriteOnAFullDiskFailsClearlyAndTheServedModelStays) {
  TempDir dir;
  const std::string models = dir.File("models");
  SmallFilesystem fs(models, "6m");
  if (!fs.mounted()) GTEST_SKIP() << "SKIPPED: cannot mount a tmpfs at " << models << " (" << fs.error() << "); run as root";
  const std::string served = models + "/cmu.natmo";
  std::filesystem::copy_file(kDefaultModel, served);
  {  // fill the rest but ~200 KiB
    const auto space = std::filesystem::space(models);
    std::ofstream filler(models + "/filler.bin", std::ios::binary);
    filler << std::string(static_cast<size_t>(space.available) - (200 << 10), 'x');
  }
  ServerProcess server({"--model-dir", models, "--no-embedded-model"});
  ASSERT_GT(server.port(), 0) << server.log();

  const std::string data = natmo::testing::WriteSyntheticClips(dir, "data", 5, 90, 41);
  const std::string train = Binary("client/natmo-train") + " --data " + data + " --method hmm --states 3 --max-iterations 3 -q";
  // A new model in the full directory, then a retrain over the served file.
  for (const std::string& out : {models + "/new.natmo", served}) {
    auto r = RunCommand(train + " --out " + out);
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find(out + ".tmp."), std::string::npos) << "the error names the file: " << r.output;
    EXPECT_NE(r.output.find("No space left on device"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(std::filesystem::exists(models + "/new.natmo"));
  EXPECT_EQ(Slurp(served), Slurp(kDefaultModel)) << "the served model file changed";
  for (const auto& e : std::filesystem::directory_iterator(models))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << "left behind: " << e.path();
  // The daemon rescans (every 0.3 s here) and still serves, and scores with, its model.
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  auto c = Connect(server);
  auto list = c->ListModels();
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->models_size(), 1);
  EXPECT_EQ(list->models(0).name(), "cmu-hmm-ensemble");
  auto score = c->ScoreFile(data + "/walk_0.bvh");
  EXPECT_TRUE(score.ok()) << score.status().ToString();
  EXPECT_EQ(server.log().find("failed"), std::string::npos) << server.log();
}

int64_t RssBytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  return 0;
}

// A memory cgroup of its own with a hard limit (v1 memory.limit_in_bytes, or v2
// memory.max), removed at the end; what the kernel's OOM killer enforces, as Kubernetes
// and systemd set it. Needs root; `ok()` false otherwise.
class MemoryCgroup {
 public:
  explicit MemoryCgroup(int64_t limit_bytes) {
    const bool v2 = std::filesystem::exists("/sys/fs/cgroup/cgroup.controllers");
    dir_ = (v2 ? "/sys/fs/cgroup/natmo-test-" : "/sys/fs/cgroup/memory/natmo-test-") + std::to_string(::getpid());
    std::error_code ec;
    if (!std::filesystem::create_directory(dir_, ec)) {
      error_ = "cannot create " + dir_ + ": " + ec.message();
      dir_.clear();
      return;
    }
    std::ofstream limit(dir_ + (v2 ? "/memory.max" : "/memory.limit_in_bytes"));
    limit << limit_bytes;
    limit.close();
    if (!limit) error_ = "cannot set the limit in " + dir_;
  }
  ~MemoryCgroup() {
    if (!dir_.empty()) ::rmdir(dir_.c_str());
  }
  bool ok() const { return !dir_.empty() && error_.empty(); }
  const std::string& error() const { return error_; }
  // Runs a command inside the cgroup (the shell joins it, then becomes the command).
  std::vector<std::string> Launcher() const {
    return {"/bin/sh", "-c", "echo $$ > " + dir_ + "/cgroup.procs 2>/dev/null; exec \"$0\" \"$@\""};
  }

 private:
  std::string dir_, error_;
};

TEST(ResourceLimitsTest, UnderAMemoryLimitFloodsAreRefusedAndTheDaemonLives) {
  // The memory the daemon takes when idle, to set a limit 150 MiB above it: the stream
  // history budget (half the headroom) and the guard's 85% mark both fall inside it.
  int64_t idle_bytes = 0;
  {
    ServerProcess probe({});
    ASSERT_GT(probe.port(), 0) << probe.log();
    auto c = Connect(probe);
    ASSERT_TRUE(c->ListModels().ok());
    idle_bytes = RssBytes(probe.pid());
  }
  ASSERT_GT(idle_bytes, 0);
  const int64_t limit = idle_bytes + (int64_t{150} << 20);
  MemoryCgroup cgroup(limit);
  const std::vector<std::string> flags = {"--max-frames", "100000000"};
  std::vector<std::string> flag_limit = flags;
  flag_limit.push_back("--max-memory-mb");
  flag_limit.push_back(std::to_string(limit >> 20));
  // In the cgroup when the test may make one and join it; else the same limit as a flag
  // (the guard then counts RSS).
  std::unique_ptr<ServerProcess> process;  // after `cgroup`: stopped before the cgroup goes
  if (cgroup.ok()) {
    process = std::make_unique<ServerProcess>(flags, true, cgroup.Launcher());
    if (process->port() == 0 || process->log().find("cgroup limit") == std::string::npos) {
      std::printf("the daemon did not run under the test's cgroup: testing --max-memory-mb instead\n%s\n",
                  process->log().c_str());
      process.reset();
    }
  } else {
    std::printf("no memory cgroup (%s): testing --max-memory-mb instead\n", cgroup.error().c_str());
  }
  const bool under_cgroup = process != nullptr;
  if (!under_cgroup) process = std::make_unique<ServerProcess>(flag_limit);
  ServerProcess& server = *process;
  ASSERT_GT(server.port(), 0) << server.log();
  EXPECT_NE(server.log().find(under_cgroup ? "cgroup limit" : "--max-memory-mb"), std::string::npos) << server.log();
  auto c = Connect(server);
  auto info = c->GetModel({});
  ASSERT_TRUE(info.ok());
  TempDir clips;
  const std::string clip = natmo::testing::WriteSyntheticClips(clips, "c", 1, 300, 5) + "/walk_0.bvh";
  auto m = LoadMotionFile(clip);
  ASSERT_TRUE(m.ok());
  auto frames = client::FramesForModel(*m, *info);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();

  // Floods: streams that say 30 Hz and send as fast as they can, each keeping every frame's
  // history until its summary, until the server refuses them.
  std::atomic<int> exhausted{0}, other{0};
  std::string example;
  std::mutex mu;
  auto flood = [&] {
    v1::StreamStart start;
    start.set_frame_rate(30);
    start.set_profile(frames->profile_name);
    auto s = c->OpenStream(start);
    if (!s.ok()) return;
    std::thread reader([&] {
      v1::StreamScoreResponse r;
      while ((*s)->Read(&r)) {
      }
    });
    for (size_t i = 0; (*s)->Send(frames->frames[i % frames->frames.size()]); ++i) {
    }
    reader.join();
    const Status st = (*s)->Finish();
    std::lock_guard<std::mutex> lock(mu);
    if (st.code() == StatusCode::kResourceExhausted) {
      ++exhausted;
      example = st.message();
    } else {
      ++other;
      example = example.empty() ? st.ToString() : example;
    }
  };
  std::vector<std::thread> floods;
  for (int i = 0; i < 4; ++i) floods.emplace_back(flood);
  for (auto& t : floods) t.join();
  EXPECT_EQ(exhausted.load(), 4) << "other endings: " << other.load() << ": " << example;
  EXPECT_NE(example.find("MiB"), std::string::npos) << example;
  EXPECT_EQ(server.Wait(0.1), -1) << "the daemon exited under the limit: " << server.log();
  // The floods are over and their memory freed: a new stream is scored again.
  v1::StreamStart start;
  start.set_frame_rate(30);
  start.set_profile(frames->profile_name);
  auto again = c->OpenStream(start);
  ASSERT_TRUE(again.ok());
  for (int i = 0; i < 60; ++i) (*again)->Send(frames->frames[static_cast<size_t>(i)]);
  (*again)->CloseSend();
  v1::StreamScoreResponse r;
  bool summary = false;
  while ((*again)->Read(&r)) summary |= r.has_summary();
  EXPECT_TRUE((*again)->Finish().ok());
  EXPECT_TRUE(summary);
}

}  // namespace
}  // namespace natmo

namespace natmo {
namespace {

// Above the guard's mark (here from the start: a limit below what the daemon needs idle),
// new streams, frames that need memory, and unary scoring are refused with
// RESOURCE_EXHAUSTED naming the usage and the limit; health and listing still answer.
TEST(ResourceLimitsTest, OverTheMemoryMarkNewWorkIsRefusedClearly) {
  ServerProcess server({"--max-memory-mb", "8"});
  ASSERT_GT(server.port(), 0) << server.log();
  EXPECT_NE(server.log().find("8 MiB limit (--max-memory-mb, against RSS)"), std::string::npos) << server.log();
  auto c = Connect(server);
  ASSERT_TRUE(c->ListModels().ok());
  ASSERT_TRUE(c->Healthy().ok());
  TempDir dir;
  const std::string clip = natmo::testing::WriteSyntheticClips(dir, "c", 1, 60, 3) + "/walk_0.bvh";
  auto score = c->ScoreFile(clip);
  ASSERT_FALSE(score.ok());
  EXPECT_EQ(score.status().code(), StatusCode::kResourceExhausted) << score.status().ToString();
  EXPECT_NE(score.status().message().find("ScoreSequence refused: the server uses"), std::string::npos)
      << score.status().message();
  EXPECT_NE(score.status().message().find("of its 8 MiB limit"), std::string::npos) << score.status().message();
  v1::StreamStart start;
  auto s = c->OpenStream(start);
  ASSERT_TRUE(s.ok());
  (*s)->CloseSend();
  v1::StreamScoreResponse r;
  while ((*s)->Read(&r)) {
  }
  const Status st = (*s)->Finish();
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted) << st.ToString();
  EXPECT_NE(st.message().find("a new stream refused"), std::string::npos) << st.message();
  EXPECT_EQ(server.Wait(0.1), -1) << "the daemon exited: " << server.log();
}

}  // namespace
}  // namespace natmo
