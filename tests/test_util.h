// Helpers shared by natmo's tests: temporary directories, fixture files, the shared
// data directory, running a binary.
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace natmo::testing {

// A fresh directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("natmo_test_" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path_);
  }
  // NATMO_KEEP_TEST_FILES=1 keeps the files (and says where) to look at after a failure.
  ~TempDir() {
    if (const char* keep = std::getenv("NATMO_KEEP_TEST_FILES"); keep && *keep == '1') {
      std::fprintf(stderr, "kept test files in %s\n", path_.c_str());
      return;
    }
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string path() const { return path_.string(); }
  std::string File(const std::string& name) const { return (path_ / name).string(); }
  std::string Write(const std::string& name, const std::string& contents) const {
    const std::string p = File(name);
    std::filesystem::create_directories(std::filesystem::path(p).parent_path());
    std::ofstream(p, std::ios::binary) << contents;
    return p;
  }

 private:
  std::filesystem::path path_;
};

// The model natmo-server embeds, as the repository holds it (scripts/train-default-model).
inline std::string DefaultModelPath() { return std::string(NATMO_SOURCE_DIR) + "/server/default_model/cmu-hmm-ensemble.natmo"; }

inline std::string SharedData(const std::string& rel) { return std::string(NATMO_SHARED_DATA_DIR) + "/" + rel; }
inline bool HaveSharedData(const std::string& rel) { return std::filesystem::exists(SharedData(rel)); }

// GTEST_SKIP with one clear line when ../shared/data (or a part of it) is missing.
#define NATMO_REQUIRE_SHARED_DATA(rel)                                                          \
  do {                                                                                          \
    if (!::natmo::testing::HaveSharedData(rel))                                                 \
      GTEST_SKIP() << "SKIPPED: shared data " << ::natmo::testing::SharedData(rel)              \
                   << " is absent; this test needs the real motion capture in ../shared/data"; \
  } while (0)

// Runs a command, returns its exit code and stdout+stderr.
struct CommandResult {
  int exit_code = -1;
  std::string output;
};
inline CommandResult RunCommand(const std::string& cmd) {
  CommandResult r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}
inline std::string Binary(const std::string& rel) { return std::string(NATMO_BINARY_DIR) + "/" + rel; }

}  // namespace natmo::testing
