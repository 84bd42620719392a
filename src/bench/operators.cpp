#include "fogcal/bench/operators.hpp"
#include "fogcal/bench/link_uri.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <istream>
#include <ostream>
#include <stdexcept>
#include <thread>

namespace fogcal::bench {

bool ConsoleOperator::ask(const std::string& prompt) {
  out_ << prompt << std::flush;
  if (in_fd_ >= 0 && cancel_) {
    // Wait for a line, but give up as soon as a stop is requested.
    while (in_.rdbuf()->in_avail() <= 0) {
      if (cancel_->load()) return false;
      pollfd p{in_fd_, POLLIN, 0};
      const int rc = ::poll(&p, 1, 100);
      if (rc > 0) break;
      if (rc < 0 && errno != EINTR) break;
    }
    if (cancel_->load()) return false;
  }
  std::string line;
  if (!std::getline(in_, line)) return false;
  return !(line == "q" || line == "Q" || line == "quit");
}

bool ConsoleOperator::request_flip(model::UpAxis, const std::string& instructions) {
  return ask("\n>>> " + instructions + ".\n>>> Press Enter when done (q to stop the run): ");
}

bool ConsoleOperator::request_recovery(const std::string& problem) {
  return ask("\n>>> Run held: " + problem + ".\n>>> Fix it, then press Enter to continue (q to stop; the run can be resumed): ");
}

SimulatorOperator::SimulatorOperator(std::string control, int max_recoveries, std::chrono::milliseconds backoff,
                                     std::chrono::milliseconds flip_time)
    : recoveries_left_(max_recoveries), backoff_(backoff), flip_time_(flip_time) {
  if (control.empty()) return;
  const LinkUri link = parse_link_uri(control, LinkRole::SimControl);
  host_ = ipv4_address(link);
  port_ = link.port;
}

SimulatorOperator::~SimulatorOperator() {
  if (fd_ >= 0) ::close(fd_);
}

std::string SimulatorOperator::command(const std::string& line) {
  if (host_.empty()) throw std::runtime_error("no simulator control address: cannot '" + line + "' (pass --sim-control)");
  if (fd_ < 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port_));
    if (fd_ < 0 || ::inet_pton(AF_INET, host_.c_str(), &a.sin_addr) != 1 ||
        ::connect(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
      if (fd_ >= 0) ::close(fd_);
      fd_ = -1;
      throw std::runtime_error("cannot reach the simulator's control port " + host_ + ":" + std::to_string(port_));
    }
  }
  const std::string msg = line + "\n";
  if (::send(fd_, msg.data(), msg.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(msg.size()))
    throw std::runtime_error("simulator control port: write failed");
  std::string reply;
  char c = 0;
  for (;;) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 5000) <= 0) throw std::runtime_error("simulator control port: no reply to '" + line + "'");
    if (::read(fd_, &c, 1) != 1) throw std::runtime_error("simulator control port closed");
    if (c == '\n') break;
    reply += c;
  }
  return reply;
}

bool SimulatorOperator::request_flip(model::UpAxis up, const std::string&) {
  std::this_thread::sleep_for(flip_time_);
  const std::string reply = command("flip " + model::to_string(up));
  if (reply.rfind("ok", 0) != 0) throw std::runtime_error("simulator refused the flip: " + reply);
  return true;
}

bool SimulatorOperator::request_recovery(const std::string&) {
  if (recoveries_left_ <= 0) return false;
  --recoveries_left_;
  std::this_thread::sleep_for(backoff_);
  return true;
}

}  // namespace fogcal::bench
