// What a kill -9 leaves behind (issue 30). A writer killed at random points of writing a
// model file leaves the old file or the new one, never a torn one; natmo-train killed at
// random points of a run (members and their checkpoints being written, the model file
// being written) leaves the old model file or the finished one, checkpoints that are each
// whole, and a rerun that resumes to the very bytes of an uninterrupted run.
// NATMO_CRASH_KILLS=N sets how many kills each test makes (default 200 writers, 20 runs:
// scripts/crash-recovery runs 200 of both for docs/RELIABILITY.md).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

using natmo::testing::Binary;
using natmo::testing::TempDir;
using Clock = std::chrono::steady_clock;

int Kills(int default_count) {
  const char* env = std::getenv("NATMO_CRASH_KILLS");
  return env ? std::max(1, std::atoi(env)) : default_count;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Starts `argv` with stdout and stderr to /dev/null.
pid_t Spawn(const std::vector<std::string>& argv) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    freopen("/dev/null", "w", stdout);
    freopen("/dev/null", "w", stderr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

// Waits for `pid`; true when it exited 0 on its own.
bool Reap(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

TEST(CrashSafetyTest, WriterKilledWhileWritingLeavesTheOldOrTheNewFile) {
  TempDir dir;
  const std::string path = dir.File("model.natmo");
  // Two versions of a 1 MiB file that differ everywhere, so a torn mix of them (or a
  // short file) can never pass for either.
  const std::string a(1 << 20, 'a'), b(1 << 20, 'b');
  ASSERT_TRUE(WriteFileAtomic(path, a).ok());
  std::mt19937 rng(2026);
  const int kills = Kills(200);
  int killed_mid_write = 0;
  for (int i = 0; i < kills; ++i) {
    const pid_t pid = fork();
    if (pid == 0) {  // the writer: new versions back to back until it is killed
      for (int k = 0;; ++k)
        if (!WriteFileAtomic(path, k % 2 ? a : b).ok()) _exit(3);
    }
    std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(0, 20000)(rng)));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the writer ended on its own (a write failed) at kill " << i;
    const std::string now = Slurp(path);
    ASSERT_TRUE(now == a || now == b) << "kill " << i << ": a torn file of " << now.size() << " bytes";
    // The writer's temporary file, if the kill caught it mid-write (the next write removes it).
    for (const auto& e : std::filesystem::directory_iterator(dir.path()))
      killed_mid_write += e.path().filename().string().find(".tmp.") != std::string::npos;
  }
  ASSERT_TRUE(WriteFileAtomic(path, a).ok());
  for (const auto& e : std::filesystem::directory_iterator(dir.path()))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << "left behind: " << e.path();
  // Most kills land inside a write (that is where the writer spends its time): the test
  // exercised the window it is about.
  EXPECT_GT(killed_mid_write, kills / 2);
  std::printf("%d kills, %d of them inside a write: every time the old or the new file\n", kills, killed_mid_write);
}

TEST(CrashSafetyTest, TrainingKilledAnywhereResumesToTheSameBytes) {
  TempDir dir;
  const std::string data = natmo::testing::WriteSyntheticClips(dir, "data", 6, 120, 31);
  const std::string train = Binary("client/natmo-train");
  auto args = [&](const std::string& out, const std::string& checkpoints, int seed) {
    return std::vector<std::string>{train, "--data", data, "--method", "hmm", "--states", "3", "--max-iterations", "4",
                                    "--seed", std::to_string(seed), "--model-version", "5", "--reproducible", "--threads", "2",
                                    "--checkpoint-dir", checkpoints, "--out", out, "-q"};
  };
  // The uninterrupted run, and how long it takes (with the same paths as the killed ones:
  // the command line is part of the bundle's provenance).
  const std::string out = dir.File("model.natmo"), checkpoints = dir.File("ckpt");
  const auto t0 = Clock::now();
  ASSERT_TRUE(Reap(Spawn(args(out, checkpoints, 7))));
  const double full_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  const std::string reference = Slurp(out);
  ASSERT_FALSE(reference.empty());
  std::filesystem::remove_all(checkpoints);
  // The file the interrupted runs replace: an older model (another seed).
  ASSERT_TRUE(Reap(Spawn(args(out, dir.File("ckpt-old"), 8))));
  const std::string old = Slurp(out);
  ASSERT_NE(old, reference);

  std::mt19937 rng(2027);
  const int kills = Kills(20);
  int finished_anyway = 0, saw_new = 0;
  for (int i = 0; i < kills; ++i) {
    // Each run replaces the older model (put back each time): a kill during its write must
    // leave that one or the finished one.
    ASSERT_TRUE(WriteFileAtomic(out, old).ok());
    const pid_t pid = Spawn(args(out, checkpoints, 7));
    // Anywhere in a run: the later runs resume most members and spend their time in the
    // last members, their checkpoints and the model file.
    std::this_thread::sleep_for(std::chrono::duration<double>(std::uniform_real_distribution<double>(0, 1.1 * full_seconds)(rng)));
    kill(pid, SIGKILL);
    finished_anyway += Reap(pid);
    const std::string now = Slurp(out);
    ASSERT_TRUE(now == old || now == reference)
        << "kill " << i << ": a model file of " << now.size() << " bytes that is neither the old nor the new one ("
        << (ReadBundleFile(out).ok() ? "a whole bundle: the resumed run wrote other bytes" : "torn") << ")";
    saw_new += now == reference;
    if (!std::filesystem::exists(checkpoints)) continue;  // killed before it made the directory
    for (const auto& e : std::filesystem::directory_iterator(checkpoints)) {
      if (!e.is_regular_file() || e.path().extension() != ".natmo") continue;
      auto cp = ReadBundleFile(e.path().string());
      ASSERT_TRUE(cp.ok()) << "kill " << i << ": checkpoint " << e.path() << " is torn: " << cp.status().ToString();
    }
  }
  // Then a run to the end resumes what the killed runs finished and writes the same bytes.
  ASSERT_TRUE(Reap(Spawn(args(out, checkpoints, 7))));
  EXPECT_EQ(Slurp(out), reference) << "a resumed run wrote other bytes than an uninterrupted one";
  std::printf("%d kills over %.1f s runs (%d finished before their kill, %d left the new file): the old or the new "
              "model file every time, every checkpoint whole, resumed run byte-identical\n",
              kills, full_seconds, finished_anyway, saw_new);
}

}  // namespace
}  // namespace natmo
