#pragma once
// Small POSIX helpers for fogcal-sim's endpoints.
#include <string>

namespace fogcal::sim {

/// A listening TCP socket bound to host:port (port 0: a free port). Throws std::runtime_error.
int listen_tcp(const std::string& host, int port);
int bound_port(int fd);
/// A pseudo-terminal in raw mode. Returns the master fd; `slave_fd` stays open so the line
/// never hangs up when a client closes it. Throws std::runtime_error.
int open_pty(std::string& slave_path, int& slave_fd);
void set_nonblocking(int fd);

}  // namespace fogcal::sim
