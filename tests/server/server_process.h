// Starts the real natmo-server binary on an ephemeral loopback port for a test, and
// stops it (SIGTERM, then SIGKILL after a grace period) when the object dies.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/test_util.h"

namespace natmo::testing {

class ServerProcess {
 public:
  // Extra flags are appended to: --listen 127.0.0.1:0 --port-file F --metrics-listen 127.0.0.1:0.
  explicit ServerProcess(std::vector<std::string> flags, bool expect_start = true) {
    port_file_ = dir_.File("port");
    log_ = dir_.File("server.log");
    std::vector<std::string> args = {Binary("server/natmo-server"), "--listen", "127.0.0.1:0", "--port-file", port_file_,
                                     "--metrics-listen", "127.0.0.1:0", "--reload-interval", "0.3"};
    args.insert(args.end(), flags.begin(), flags.end());
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    if (!expect_start) return;
    for (int i = 0; i < 200 && port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      std::ifstream in(port_file_);
      in >> port_;
      if (Exited()) break;
    }
  }
  ~ServerProcess() { Stop(); }

  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string log() const {
    std::ifstream in(log_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  void Signal(int sig) const { ::kill(pid_, sig); }
  // Waits for the process to exit; returns its exit code (-1 on timeout or signal).
  int Wait(double seconds) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < until) {
      int status = 0;
      const pid_t r = ::waitpid(pid_, &status, WNOHANG);
      if (r == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  void Stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    if (Wait(15) == -1 && pid_ > 0) {
      ::kill(pid_, SIGKILL);
      Wait(5);
    }
  }
  const TempDir& dir() const { return dir_; }

 private:
  bool Exited() {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      pid_ = -1;
      return true;
    }
    return false;
  }
  TempDir dir_;
  std::string port_file_, log_;
  pid_t pid_ = -1;
  int port_ = 0;
  int exit_code_ = 0;
};

}  // namespace natmo::testing
