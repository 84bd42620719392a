// ProbeLink over a serial line (termios) or TCP (a serial-to-Ethernet converter): one poll()
// loop, one StreamDecoder. docs/probe-protocol.md.
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/link_uri.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <deque>
#include <map>
#include <utility>
#include <stdexcept>

namespace fogcal::bench {

namespace {

namespace probe = wire::probe;
using Clock = std::chrono::steady_clock;
using Kind = ProbeLinkError::Kind;

const char* type_name(probe::Type t) {
  switch (t) {
    case probe::Type::Identify: return "Identify";
    case probe::Type::StartStream: return "StartStream";
    case probe::Type::StopStream: return "StopStream";
    case probe::Type::SetRate: return "SetRate";
    case probe::Type::CoeffWrite: return "CoeffWrite";
    case probe::Type::CoeffCommit: return "CoeffCommit";
    case probe::Type::CoeffRead: return "CoeffRead";
    default: return "command";
  }
}

const char* result_name(probe::Result r) {
  switch (r) {
    case probe::Result::Ok: return "Ok";
    case probe::Result::BadLength: return "BadLength";
    case probe::Result::BadValue: return "BadValue";
    case probe::Result::Unsupported: return "Unsupported";
    case probe::Result::Busy: return "Busy";
    case probe::Result::BadCrc: return "BadCrc";
  }
  return "unknown result";
}

std::string at_offset(std::uint32_t offset) {
  std::string s(" at offset ");
  s.append(std::to_string(offset));
  return s;
}

/// The shared part: a file descriptor, a decoder, and frames kept while waiting for replies.
class FdProbeLink : public ProbeLink {
 public:
  explicit FdProbeLink(std::string uri) : uri_(std::move(uri)) {}
  ~FdProbeLink() override { close_fd(); }

  std::string describe() const override { return uri_; }

  void open() override {
    close_fd();
    fd_ = open_fd();
    decoder_ = probe::StreamDecoder{};
    pending_.clear();
    attitude_.clear();
  }
  void close() override { close_fd(); }

  probe::Identity identify(std::chrono::milliseconds timeout) override {
    const probe::Packet p = request(probe::encode_packet(probe::Type::Identify), probe::Type::Identify, timeout);
    auto id = probe::decode_identity(p);
    if (!id) throw ProbeLinkError(Kind::Protocol, uri_ + ": the probe's Identity reply is malformed");
    return *id;
  }
  void set_rate(std::uint16_t rate_hz, std::chrono::milliseconds timeout) override {
    std::string detail(1, ' ');  // (built by appends: GCC 12 warns falsely on " " + to_string)
    detail.append(std::to_string(rate_hz)).append(" Hz");
    request(probe::encode_set_rate(rate_hz), probe::Type::SetRate, timeout, detail);
  }
  void start_stream(std::chrono::milliseconds timeout) override {
    request(probe::encode_packet(probe::Type::StartStream), probe::Type::StartStream, timeout);
    decoder_.reset_sequence();  // the probe's sequence went on while stopped: not a gap of ours
  }
  void stop_stream(std::chrono::milliseconds timeout) override {
    request(probe::encode_packet(probe::Type::StopStream), probe::Type::StopStream, timeout);
  }

  std::optional<probe::DataFrame> next_frame(std::chrono::milliseconds timeout) override {
    if (!pending_.empty()) {
      const probe::DataFrame f = pending_.front();
      pending_.pop_front();
      return f;
    }
    const auto deadline = Clock::now() + timeout;
    while (auto p = next_packet(deadline)) {
      if (auto f = probe::decode_data(*p)) return f;
      keep_attitude(*p);
    }
    return std::nullopt;
  }

  std::vector<probe::AttitudeFrame> take_attitude_frames() override { return std::exchange(attitude_, {}); }

  probe::DecoderStats stats() const override { return decoder_.stats(); }

  void coeff_write(std::uint32_t offset, std::span<const std::uint8_t> data, std::chrono::milliseconds timeout) override {
    request(probe::encode_coeff_write(offset, data), probe::Type::CoeffWrite, timeout, at_offset(offset));
  }
  void coeff_commit(std::uint32_t length, std::uint32_t crc32, std::chrono::milliseconds timeout) override {
    std::string detail(" of ");
    detail.append(std::to_string(length)).append(" bytes");
    request(probe::encode_coeff_commit(length, crc32), probe::Type::CoeffCommit, timeout, detail);
  }
  probe::CoeffData coeff_read(std::uint32_t offset, std::uint8_t count, std::chrono::milliseconds timeout) override {
    const probe::Packet p =
        request(probe::encode_coeff_read(offset, count), probe::Type::CoeffRead, timeout, at_offset(offset));
    auto d = probe::decode_coeff_data(p);
    if (!d || d->offset != offset || d->bytes.size() > count)
      throw ProbeLinkError(Kind::Protocol, uri_ + ": the probe's CoeffData reply" + at_offset(offset) + " is malformed");
    return *d;
  }

 protected:
  virtual int open_fd() = 0;
  virtual bool is_socket() const = 0;
  std::string uri_;

 private:
  void close_fd() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  [[noreturn]] void lost(const std::string& why) {
    close_fd();
    throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": the probe link is lost: " + why);
  }
  void require_open() {
    if (fd_ < 0) throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": the probe link is not open");
  }

  void send(const std::vector<std::uint8_t>& bytes, Clock::time_point deadline) {
    require_open();
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = is_socket() ? ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL)
                                    : ::write(fd_, bytes.data() + done, bytes.size() - done);
      if (n > 0) {
        done += static_cast<std::size_t>(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        pollfd p{fd_, POLLOUT, 0};
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
        if (left <= 0 || ::poll(&p, 1, static_cast<int>(left)) <= 0)
          throw ProbeLinkError(Kind::Timeout, uri_ + ": cannot send to the probe (the link does not drain)");
        if (p.revents & (POLLHUP | POLLERR)) lost("hang-up while sending");
        continue;
      }
      lost(std::string("send: ") + std::strerror(errno));
    }
  }

  /// Reads what is there within the deadline into the decoder; false on timeout.
  bool read_some(Clock::time_point deadline) {
    require_open();
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      pollfd p{fd_, POLLIN, 0};
      const int rc = ::poll(&p, 1, static_cast<int>(std::max<long long>(left, 0)));
      if (rc < 0 && errno == EINTR) continue;
      if (rc < 0) lost(std::string("poll: ") + std::strerror(errno));
      if (rc == 0) return false;
      if (p.revents & POLLNVAL) lost("descriptor closed");
      std::uint8_t buf[4096];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n > 0) {
        decoder_.feed(std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n)));
        return true;
      }
      if (n == 0) lost("end of stream (the other end closed)");
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) {
        if (p.revents & (POLLHUP | POLLERR)) lost("hang-up");
        continue;
      }
      lost(std::string("read: ") + std::strerror(errno));  // a pty whose master closed: EIO
    }
  }

  std::optional<probe::Packet> next_packet(Clock::time_point deadline) {
    for (;;) {
      if (auto p = decoder_.next()) return p;
      if (!read_some(deadline)) return std::nullopt;
    }
  }

  /// Sends a command, waits for its reply; data frames that come meanwhile are kept, in order.
  probe::Packet request(const std::vector<std::uint8_t>& bytes, probe::Type type, std::chrono::milliseconds timeout,
                        const std::string& detail = "") {
    const auto deadline = Clock::now() + timeout;
    send(bytes, deadline);
    const bool wants_identity = type == probe::Type::Identify;
    const bool wants_coeff_data = type == probe::Type::CoeffRead;  // replied by CoeffData (or a refusing Ack)
    while (auto p = next_packet(deadline)) {
      if (auto f = probe::decode_data(*p)) {
        pending_.push_back(*f);
        continue;
      }
      if (keep_attitude(*p)) continue;
      if (wants_identity && p->type == static_cast<std::uint8_t>(probe::Type::Identity)) return *p;
      if (wants_coeff_data && p->type == static_cast<std::uint8_t>(probe::Type::CoeffData)) return *p;
      if (auto a = probe::decode_ack(*p)) {
        if (a->command != static_cast<std::uint8_t>(type)) continue;  // a late ack of something else
        if (a->result != probe::Result::Ok)
          throw ProbeLinkError(Kind::Refused, uri_ + ": the probe refused " + type_name(type) + detail + ": " +
                                                  result_name(a->result), a->result);
        return *p;
      }
    }
    throw ProbeLinkError(Kind::Timeout, uri_ + ": no reply to " + type_name(type) + detail + " within " +
                                            std::to_string(timeout.count()) + " ms");
  }

  /// An attitude frame is kept aside (the decoder has checked it); true if `p` was one.
  bool keep_attitude(const probe::Packet& p) {
    auto a = probe::decode_attitude(p);
    if (!a) return false;
    if (attitude_.size() >= kAttitudeKept) attitude_.erase(attitude_.begin());
    attitude_.push_back(*a);
    return true;
  }
  static constexpr std::size_t kAttitudeKept = 4096;

  int fd_ = -1;
  probe::StreamDecoder decoder_;
  std::deque<probe::DataFrame> pending_;
  std::vector<probe::AttitudeFrame> attitude_;
};

class TcpProbeLink final : public FdProbeLink {
 public:
  TcpProbeLink(std::string uri, const LinkUri& link)
      : FdProbeLink(std::move(uri)), host_(link.host), port_(std::to_string(link.port)) {}

 private:
  bool is_socket() const override { return true; }
  int open_fd() override {
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    addrinfo* res = nullptr;
    if (const int e = ::getaddrinfo(host_.c_str(), port_.c_str(), &hints, &res); e != 0)
      throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": cannot resolve '" + host_ + "': " + ::gai_strerror(e));
    std::string why = "no address";
    for (addrinfo* a = res; a; a = a->ai_next) {
      const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
      if (fd < 0) continue;
      int rc = ::connect(fd, a->ai_addr, a->ai_addrlen);
      if (rc != 0 && errno == EINPROGRESS) {
        pollfd p{fd, POLLOUT, 0};
        if (::poll(&p, 1, 3000) == 1) {
          int err = 0;
          socklen_t len = sizeof err;
          ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
          rc = err == 0 ? 0 : -1;
          errno = err;
        } else {
          errno = ETIMEDOUT;
        }
      }
      if (rc == 0) {
        const int one = 1;
        ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        ::freeaddrinfo(res);
        return fd;
      }
      why = std::strerror(errno);
      ::close(fd);
    }
    ::freeaddrinfo(res);
    throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": cannot connect: " + why);
  }
  std::string host_, port_;
};

class SerialProbeLink final : public FdProbeLink {
 public:
  SerialProbeLink(std::string uri, const LinkUri& link)
      : FdProbeLink(std::move(uri)), path_(link.device), speed_(speed_of(link.baud)), line_(link) {}

 private:
  bool is_socket() const override { return false; }
  int open_fd() override {
    const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": cannot open " + path_ + ": " + std::strerror(errno));
    termios tio{};
    if (::tcgetattr(fd, &tio) != 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": " + path_ + " is not a serial line: " + why);
    }
    ::cfmakeraw(&tio);  // no echo, no line discipline
    tio.c_cflag |= CLOCAL | CREAD;
    tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | CSTOPB | PARENB | PARODD | CRTSCTS);
    tio.c_cflag |= line_.data_bits == 5 ? CS5 : line_.data_bits == 6 ? CS6 : line_.data_bits == 7 ? CS7 : CS8;
    if (line_.stop_bits == 2) tio.c_cflag |= CSTOPB;
    if (line_.parity != 'N') {
      tio.c_cflag |= PARENB;
      if (line_.parity == 'O') tio.c_cflag |= PARODD;
      tio.c_iflag |= INPCK;
    }
    tio.c_cc[VMIN] = 0;  // reads never block: poll() does the waiting
    tio.c_cc[VTIME] = 0;
    ::cfsetispeed(&tio, speed_);
    ::cfsetospeed(&tio, speed_);
    if (::tcsetattr(fd, TCSANOW, &tio) != 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      throw ProbeLinkError(Kind::ConnectionLost, uri_ + ": cannot set up " + path_ + ": " + why);
    }
    ::tcflush(fd, TCIFLUSH);  // whatever arrived before we opened it
    return fd;
  }
  /// termios' constant for one of kStandardBauds (parse_link_uri admits no other).
  static speed_t speed_of(int baud) {
    static const std::map<int, speed_t> speeds = {
        {300, B300},         {600, B600},         {1200, B1200},       {2400, B2400},       {4800, B4800},
        {9600, B9600},       {19200, B19200},     {38400, B38400},     {57600, B57600},     {115200, B115200},
        {230400, B230400},   {460800, B460800},   {500000, B500000},   {576000, B576000},   {921600, B921600},
        {1000000, B1000000}, {1152000, B1152000}, {1500000, B1500000}, {2000000, B2000000}, {2500000, B2500000},
        {3000000, B3000000}, {3500000, B3500000}, {4000000, B4000000}};
    return speeds.at(baud);
  }
  std::string path_;
  speed_t speed_;
  LinkUri line_;
};

}  // namespace

// The in-process doubles have no coefficient store.
void ProbeLink::coeff_write(std::uint32_t, std::span<const std::uint8_t>, std::chrono::milliseconds) {
  throw ProbeLinkError(Kind::Refused, describe() + ": this probe link has no coefficient-file commands",
                       probe::Result::Unsupported);
}
void ProbeLink::coeff_commit(std::uint32_t, std::uint32_t, std::chrono::milliseconds) {
  throw ProbeLinkError(Kind::Refused, describe() + ": this probe link has no coefficient-file commands",
                       probe::Result::Unsupported);
}
probe::CoeffData ProbeLink::coeff_read(std::uint32_t, std::uint8_t, std::chrono::milliseconds) {
  throw ProbeLinkError(Kind::Refused, describe() + ": this probe link has no coefficient-file commands",
                       probe::Result::Unsupported);
}

std::unique_ptr<ProbeLink> make_probe_link(const std::string& uri) {
  const LinkUri link = parse_link_uri(uri, LinkRole::Probe);
  if (link.is_tcp()) return std::make_unique<TcpProbeLink>(uri, link);
  return std::make_unique<SerialProbeLink>(uri, link);
}

}  // namespace fogcal::bench
