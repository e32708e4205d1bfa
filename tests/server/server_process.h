// Starts the real natmo-server binary on an ephemeral loopback port for a test, and
// stops it (SIGTERM, then SIGKILL after a grace period) when the object dies.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/test_util.h"

namespace natmo::testing {

class ServerProcess {
 public:
  // Extra flags are appended to: --listen 127.0.0.1:0 --port-file F --metrics-listen 127.0.0.1:0.
  // `launcher` goes before the binary (e.g. {"/usr/bin/prlimit", "--as=N", "--"}).
  explicit ServerProcess(std::vector<std::string> flags, bool expect_start = true,
                         std::vector<std::string> launcher = {}) {
    port_file_ = dir_.File("port");
    log_ = dir_.File("server.log");
    std::vector<std::string> args = launcher;
    for (std::string a : {Binary("server/natmo-server"), std::string("--listen"), std::string("127.0.0.1:0"),
                          std::string("--port-file"), port_file_, std::string("--metrics-listen"),
                          std::string("127.0.0.1:0"), std::string("--reload-interval"), std::string("0.3")})
      args.push_back(a);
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
    // Up to a minute: under the sanitizers, beside a parallel ctest, loading a model and
    // reserving the heap has taken over the 5 s this once allowed (a CI failure).
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (port_ == 0 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      std::ifstream in(port_file_);
      in >> port_;
      if (Exited()) break;
    }
  }
  ~ServerProcess() { Stop(); }

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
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

  // One sample of the daemon's /metrics (the port its startup line names), or NaN when
  // the page cannot be had or lacks `name`. A plain HTTP/1.0 GET over a socket.
  double Metric(const std::string& name) const {
    const std::string text = log();
    const size_t at = text.find("(port ", text.find("metrics "));
    if (at == std::string::npos) return std::nan("");
    const int port = std::atoi(text.c_str() + at + 6);
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    std::string page;
    if (fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
      const std::string get = "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
      if (::write(fd, get.data(), get.size()) == static_cast<ssize_t>(get.size())) {
        char buf[4096];
        for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) > 0;) page.append(buf, static_cast<size_t>(n));
      }
    }
    if (fd >= 0) ::close(fd);
    const size_t line = page.find("\n" + name + " ");
    return line == std::string::npos ? std::nan("") : std::atof(page.c_str() + line + name.size() + 2);
  }

  // True once the daemon has exited (or died), which it reaps.
  bool Exited() {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      pid_ = -1;
      return true;
    }
    return false;
  }

 private:
  TempDir dir_;
  std::string port_file_, log_;
  pid_t pid_ = -1;
  int port_ = 0;
  int exit_code_ = 0;
};

}  // namespace natmo::testing
