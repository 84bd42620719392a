// One poll loop serves every connection. libmodbus decodes each request and encodes its reply;
// the reply is captured (through a socket pair) and written to the connection at once or, when
// `modbus-delay` asks for it, queued with its due time. A connection with a late reply pending
// is not read (the controller answers one request at a time per connection) while the others,
// the probe and the world clock carry on.
#include "modbus_server.hpp"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <stdexcept>

#include "net.hpp"

namespace fogcal::sim {

namespace {
bool hung_up(int fd) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & POLLHUP);
}
}  // namespace

ModbusServer::ModbusServer(std::mutex& lock, ModbusDevice& device, const std::string& host, int port, int unit_id)
    : lock_(lock), device_(device) {
  listen_fd_ = listen_tcp(host, port);
  int slave = -1;
  rtu_master_ = open_pty(rtu_path_, slave);
  ::close(slave);  // without a client the master then reports a hang-up
  tcp_ = modbus_new_tcp("127.0.0.1", 0);
  rtu_ = modbus_new_rtu(rtu_path_.c_str(), 115200, 'N', 8, 1);
  const std::array<int, 4> sizes = device_.table_sizes();
  mapping_ = modbus_mapping_new(sizes[0], sizes[1], sizes[2], sizes[3]);
  if (!tcp_ || !rtu_ || !mapping_) throw std::runtime_error("libmodbus: cannot create a context");
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, capture_) != 0) throw std::runtime_error("socketpair failed");
  set_nonblocking(capture_[1]);
  modbus_set_slave(rtu_, unit_id);
  modbus_set_indication_timeout(tcp_, 1, 0);
  modbus_set_indication_timeout(rtu_, 1, 0);
  line_.is_rtu = true;
}

ModbusServer::~ModbusServer() {
  for (auto& c : clients_) ::close(c.fd);
  for (modbus_t* ctx : {tcp_, rtu_}) {
    if (!ctx) continue;
    modbus_set_socket(ctx, -1);
    modbus_free(ctx);
  }
  if (mapping_) modbus_mapping_free(mapping_);
  for (int fd : {listen_fd_, rtu_master_, capture_[0], capture_[1]})
    if (fd >= 0) ::close(fd);
}

int ModbusServer::tcp_port() const { return bound_port(listen_fd_); }

void ModbusServer::delay_replies(int ms, int count) {
  delay_ms_ = ms;
  delay_count_ = count;
}
void ModbusServer::drop_requests(int count) { drop_count_ = count; }
void ModbusServer::disconnect_clients() { disconnect_ = true; }
void ModbusServer::restart(int ms) { restart_ms_ = std::max(ms, 0); }

ModbusServer::Counters ModbusServer::counters() const {
  return {requests_.load(), dropped_.load(), delayed_.load(), exceptions_.load(), connections_.load()};
}

bool ModbusServer::send(const Connection& c, const std::vector<std::uint8_t>& bytes) const {
  const ssize_t n = c.is_rtu ? ::write(c.fd, bytes.data(), bytes.size())
                             : ::send(c.fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  return n == static_cast<ssize_t>(bytes.size()) || c.is_rtu;
}

bool ModbusServer::serve(Connection& c) {
  std::uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
  modbus_t* ctx = c.is_rtu ? rtu_ : tcp_;
  modbus_set_socket(ctx, c.fd);
  const int rc = modbus_receive(ctx, query);
  if (rc < 0 && c.is_rtu) modbus_flush(ctx);
  if (rc <= 0) return rc == 0 || c.is_rtu;
  ++requests_;
  const int header = modbus_get_header_length(ctx);
  const int pdu_length = rc - header - (c.is_rtu ? 2 : 0);
  if (drop_count_ > 0) {
    --drop_count_;
    ++dropped_;
    return true;
  }
  const auto now = Clock::now();
  {
    std::lock_guard lock(lock_);
    const int exception = device_.handle(query + header, pdu_length, now);
    device_.fill(mapping_);
    modbus_set_socket(ctx, capture_[0]);
    if (exception != 0) {
      ++exceptions_;
      modbus_reply_exception(ctx, query, static_cast<unsigned>(exception));
    } else {
      modbus_reply(ctx, query, rc, mapping_);
    }
  }
  Pending reply{now, {}};
  std::uint8_t buf[MODBUS_TCP_MAX_ADU_LENGTH];
  for (ssize_t n; (n = ::read(capture_[1], buf, sizeof buf)) > 0;) reply.bytes.insert(reply.bytes.end(), buf, buf + n);
  if (delay_count_ > 0) {
    --delay_count_;
    ++delayed_;
    reply.due += std::chrono::milliseconds(delay_ms_.load());
  }
  if (reply.due > now || !c.pending.empty()) {
    c.pending.push_back(std::move(reply));
    return true;
  }
  return send(c, reply.bytes);
}

bool ModbusServer::flush_due(Connection& c, Clock::time_point now) {
  while (!c.pending.empty() && c.pending.front().due <= now) {
    if (!send(c, c.pending.front().bytes)) return false;
    c.pending.pop_front();
  }
  return true;
}

void ModbusServer::accept_client(bool restarting) {
  const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
  if (fd < 0) return;
  if (restarting) {
    ::close(fd);  // still booting
    return;
  }
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  clients_.push_back({fd, false, {}});
  ++connections_;
}

void ModbusServer::close_clients() {
  for (auto& c : clients_) ::close(c.fd);
  clients_.clear();
  line_.pending.clear();
}

void ModbusServer::run(const std::atomic<bool>& stop) {
  std::vector<pollfd> fds;
  while (!stop) {
    if (disconnect_.exchange(false)) close_clients();
    if (const int ms = restart_ms_.exchange(-1); ms >= 0) {
      close_clients();
      restart_until_ = Clock::now() + std::chrono::milliseconds(ms);
    }
    // Wake for the listener, the line, readable connections and the next due reply.
    auto wake = Clock::now() + std::chrono::milliseconds(20);
    line_.fd = hung_up(rtu_master_) ? -1 : rtu_master_;
    if (line_.fd < 0) line_.pending.clear();
    fds.clear();
    fds.push_back({listen_fd_, POLLIN, 0});
    for (const Connection* c : {&line_}) {
      fds.push_back({c->fd, static_cast<short>(c->pending.empty() ? POLLIN : 0), 0});
      if (!c->pending.empty()) wake = std::min(wake, c->pending.front().due);
    }
    for (const auto& c : clients_) {
      fds.push_back({c.fd, static_cast<short>(c.pending.empty() ? POLLIN : 0), 0});
      if (!c.pending.empty()) wake = std::min(wake, c.pending.front().due);
    }
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(wake - Clock::now()).count() + 1;
    ::poll(fds.data(), fds.size(), static_cast<int>(std::clamp<long long>(wait, 0, 20)));
    const auto now = Clock::now();
    const bool restarting = now < restart_until_;
    // Only the connections that were polled have events in fds; one accepted below waits for the
    // next round (reading fds past its end gave it garbage events and sometimes closed it).
    const std::size_t polled = clients_.size();
    if (fds[0].revents & POLLIN) accept_client(restarting);
    if (line_.fd >= 0) flush_due(line_, now);
    std::vector<int> gone;
    for (std::size_t k = 0; k < polled; ++k) {
      const short ev = fds[k + 2].revents;
      Connection& c = clients_[k];
      if (!flush_due(c, now) || (ev & (POLLERR | POLLNVAL)) || (!c.pending.empty() && (ev & POLLHUP))) {
        gone.push_back(c.fd);
        continue;
      }
      if (c.pending.empty() && (ev & (POLLIN | POLLHUP)) && !serve(c)) gone.push_back(c.fd);
    }
    if (line_.fd >= 0 && (fds[1].revents & POLLIN) && line_.pending.empty()) {
      if (restarting) {  // a booting controller hears nothing
        std::uint8_t buf[512];
        while (::read(line_.fd, buf, sizeof buf) > 0) {
        }
      } else {
        serve(line_);
      }
    }
    for (int fd : gone) {
      ::close(fd);
      std::erase_if(clients_, [fd](const Connection& c) { return c.fd == fd; });
    }
  }
  close_clients();
}

}  // namespace fogcal::sim
