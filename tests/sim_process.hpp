#pragma once
// Starts fogcal-sim as a child process for a test, reads its endpoints line, and always kills it.
#include <fcntl.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::test {

inline int connect_tcp(const std::string& host_port) {
  const auto colon = host_port.rfind(':');
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(std::stoi(host_port.substr(colon + 1))));
  ::inet_pton(AF_INET, host_port.substr(0, colon).c_str(), &addr.sin_addr);
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

inline int port_of(const std::string& host_port) { return std::stoi(host_port.substr(host_port.rfind(':') + 1)); }

/// A probe line (pty or TCP) read with the shared decoder.
class Link {
 public:
  explicit Link(int fd) : fd_(fd) {}
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;
  ~Link() { if (fd_ >= 0) ::close(fd_); }
  bool ok() const { return fd_ >= 0; }
  bool send(const std::vector<std::uint8_t>& bytes) {
    return ::write(fd_, bytes.data(), bytes.size()) == static_cast<ssize_t>(bytes.size());
  }
  /// Next packet within `timeout_ms` (0: only what has arrived); nullopt on timeout or end of
  /// stream (eof() tells).
  std::optional<wire::probe::Packet> next(int timeout_ms = 2000) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (auto p = decoder.next()) return p;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
      pollfd pfd{fd_, POLLIN, 0};
      if (::poll(&pfd, 1, static_cast<int>(std::max<long long>(left, 0))) <= 0) return std::nullopt;
      std::uint8_t buf[1024];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) {
        eof_ = true;
        return std::nullopt;
      }
      decoder.feed(std::span(buf, static_cast<std::size_t>(n)));
    }
  }
  std::optional<wire::probe::DataFrame> next_frame(int timeout_ms = 2000) {
    while (auto p = next(timeout_ms))
      if (auto f = wire::probe::decode_data(*p)) return f;
    return std::nullopt;
  }
  /// Sends a command and returns the first Ack, within 5 s (data frames keep coming while the
  /// probe streams: without a deadline a lost reply would be waited for forever). The data frames
  /// that arrive before the Ack go to `frames` when given, else they are dropped.
  std::optional<wire::probe::Ack> command(const std::vector<std::uint8_t>& bytes,
                                          std::vector<wire::probe::DataFrame>* frames = nullptr) {
    if (!send(bytes)) return std::nullopt;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < deadline) {
      auto p = next();
      if (!p) break;
      if (auto a = wire::probe::decode_ack(*p)) return a;
      if (frames)
        if (auto f = wire::probe::decode_data(*p)) frames->push_back(*f);
    }
    return std::nullopt;
  }
  bool eof() const { return eof_; }
  int fd() const { return fd_; }
  wire::probe::StreamDecoder decoder;

 private:
  int fd_;
  bool eof_ = false;
};

/// fogcal-sim's arguments for a fast, noiseless test: its time `time_scale` times faster, seed
/// `seed`, then `extra`.
inline std::vector<std::string> fast_sim_args(int time_scale, int seed, std::vector<std::string> extra = {}) {
  std::vector<std::string> a = {"--time-scale", std::to_string(time_scale), "--noise", "none", "--seed", std::to_string(seed)};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

class SimProcess {
 public:
  explicit SimProcess(std::vector<std::string> args) {
    int out[2];
    if (::pipe2(out, O_CLOEXEC) != 0) throw std::runtime_error("pipe");
    pid_ = ::fork();
    if (pid_ == 0) {
      // Dies with the test: a test killed or crashed must not leave a simulator behind holding
      // ctest's output pipe open (ctest then waits for it forever).
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      ::dup2(out[1], 1);
      ::setpgid(0, 0);
      std::vector<char*> argv;
      static std::string exe = FOGCAL_SIM_PATH;
      argv.push_back(exe.data());
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(exe.c_str(), argv.data());
      ::_exit(127);
    }
    ::close(out[1]);
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (line.find('\n') == std::string::npos) {
      pollfd p{out[0], POLLIN, 0};
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || ::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
      char buf[512];
      const ssize_t n = ::read(out[0], buf, sizeof buf);
      if (n <= 0) break;
      line.append(buf, static_cast<std::size_t>(n));
    }
    stdout_fd_ = out[0];
    if (line.find('\n') == std::string::npos) {
      kill_now();
      throw std::runtime_error("fogcal-sim did not print its endpoints");
    }
    endpoints = nlohmann::json::parse(line.substr(0, line.find('\n')));
    control_fd_ = connect_tcp(endpoints["control"]);
    if (control_fd_ < 0) throw std::runtime_error("cannot reach the control port");
  }
  ~SimProcess() {  // cleanly first: the simulator removes its probe link
    terminate(std::chrono::milliseconds(2000));
    kill_now();
  }
  SimProcess(const SimProcess&) = delete;
  SimProcess& operator=(const SimProcess&) = delete;

  /// Sends a control command, returns its one-line reply.
  std::string control(const std::string& line) {
    const std::string msg = line + "\n";
    if (::write(control_fd_, msg.data(), msg.size()) != static_cast<ssize_t>(msg.size())) return "error write";
    std::string reply;
    while (reply.find('\n') == std::string::npos) {
      pollfd p{control_fd_, POLLIN, 0};
      if (::poll(&p, 1, 5000) <= 0) return "error timeout";
      char buf[4096];
      const ssize_t n = ::read(control_fd_, buf, sizeof buf);
      if (n <= 0) return "error closed";
      reply.append(buf, static_cast<std::size_t>(n));
    }
    return reply.substr(0, reply.find('\n'));
  }
  nlohmann::json status() {
    const std::string r = control("status");
    if (r.rfind("ok ", 0) != 0) throw std::runtime_error("status: " + r);
    return nlohmann::json::parse(r.substr(3));
  }

  /// SIGTERM, then wait up to `timeout`; returns the exit status or -1 if it had to be killed.
  int terminate(std::chrono::milliseconds timeout = std::chrono::milliseconds(3000)) {
    if (pid_ <= 0) return exit_status_;
    ::kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return exit_status_;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill_now();
    return -1;
  }

  nlohmann::json endpoints;

 private:
  void kill_now() {
    if (control_fd_ >= 0) ::close(control_fd_), control_fd_ = -1;
    if (stdout_fd_ >= 0) ::close(stdout_fd_), stdout_fd_ = -1;
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  pid_t pid_ = -1;
  int stdout_fd_ = -1, control_fd_ = -1, exit_status_ = -1;
};

}  // namespace fogcal::test
