#include "simulator.hpp"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "fogcal/model/positions.hpp"
#include "fogcal/model/units.hpp"
#include "net.hpp"

namespace fogcal::sim {

namespace probe = wire::probe;

namespace {
// Bytes queued per probe endpoint before frames are dropped for it: 1 MiB is ≈ 20 s of frames at
// ×100, so a time-scaled simulator on a loaded machine (its writer descheduled) drops none, while
// an endpoint nobody reads (the pty when the probe is on TCP) stays bounded.
constexpr std::size_t kMaxBacklog = 1024 * 1024;

bool hung_up(int fd) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & POLLHUP);
}
}  // namespace

Simulator::Simulator(const SimOptions& o)
    : options_(o), time_scale_(o.time_scale), world_(o.world), stand_(world_, o.stand) {
  const double base = world_.config().probe.sample_rate;
  const double ratio = base / o.output_rate_hz;
  if (o.output_rate_hz <= 0 || std::abs(ratio - std::round(ratio)) > 1e-9 || ratio < 1.0)
    throw std::invalid_argument("probe output rate " + std::to_string(o.output_rate_hz) +
                                " Hz must divide the base rate " + std::to_string(base) + " Hz");
  base_per_output_ = static_cast<int>(std::lround(ratio));
  modbus_listen_ = listen_tcp(o.host, o.modbus_port);
  probe_listen_ = listen_tcp(o.host, o.probe_port);
  control_listen_ = listen_tcp(o.host, o.control_port);
  rtu_master_ = open_pty(rtu_path_, rtu_slave_);
  probe_master_ = open_pty(probe_path_, probe_slave_);
  ::close(rtu_slave_);  // without a client the master then reports a hang-up
  ::close(probe_slave_);
  if (::pipe(wake_) != 0) throw std::runtime_error("pipe failed");
  set_nonblocking(wake_[0]);
  set_nonblocking(wake_[1]);
  auto pty = std::make_unique<Output>();
  pty->fd = probe_master_;
  pty->is_pty = true;
  probe_outputs_.push_back(std::move(pty));
  mapping_ = modbus_mapping_new(0, 0, StandController::kRegisterCount, 0);
  fault_rng_.seed(o.world.seed ^ 0xC0FFEEull);
  const char* tmp = std::getenv("TMPDIR");
  std::string dir = std::string(tmp && *tmp ? tmp : "/tmp") + "/fogcal-sim-XXXXXX";
  if (!::mkdtemp(dir.data())) throw std::runtime_error("cannot create a directory for the probe's link in " + dir);
  link_dir_ = dir;
  probe_link_ = link_dir_ + "/probe";
  link_probe_tty();
  attitude_.configure(std::nullopt, output_rate_hz());
}

int Simulator::output_rate_hz() const {
  return static_cast<int>(std::lround(world_.config().probe.sample_rate)) / base_per_output_;
}

void Simulator::link_probe_tty() {
  const std::string next = probe_link_ + ".new";
  ::unlink(next.c_str());
  if (::symlink(probe_path_.c_str(), next.c_str()) != 0 || ::rename(next.c_str(), probe_link_.c_str()) != 0)
    throw std::runtime_error("cannot link " + probe_link_ + " to " + probe_path_);
}

Simulator::~Simulator() {
  stop_ = true;
  threads_.clear();
  for (auto& out : probe_outputs_)
    if (out->fd >= 0) ::close(out->fd);
  for (int fd : {modbus_listen_, probe_listen_, control_listen_, rtu_master_, wake_[0], wake_[1]})
    if (fd >= 0) ::close(fd);
  if (mapping_) modbus_mapping_free(mapping_);
  if (!link_dir_.empty()) {
    ::unlink(probe_link_.c_str());
    ::unlink((probe_link_ + ".new").c_str());
    ::rmdir(link_dir_.c_str());
  }
}

std::string Simulator::endpoints_json() const {
  nlohmann::json j;
  j["modbus_tcp"] = options_.host + ":" + std::to_string(bound_port(modbus_listen_));
  j["modbus_rtu"] = rtu_path_;
  j["probe_tty"] = probe_path_;
  j["probe_tty_link"] = probe_link_;
  j["probe_tcp"] = options_.host + ":" + std::to_string(bound_port(probe_listen_));
  j["control"] = options_.host + ":" + std::to_string(bound_port(control_listen_));
  return j.dump();
}

void Simulator::run() {
  threads_.emplace_back([this] { world_loop(); });
  threads_.emplace_back([this] { modbus_loop(); });
  threads_.emplace_back([this] { probe_loop(); });
  control_loop();
  stop_ = true;
  threads_.clear();  // joins
}

// ---------------------------------------------------------------- the clock
void Simulator::world_loop() {
  auto start = Clock::now();
  const double dt = world_.sample_period();
  double scale = time_scale_.load();
  std::uint64_t produced = 0, produced_at_start = 0;
  while (!stop_) {
    if (const double s = time_scale_.load(); s != scale) {  // `time-scale X`: the clock goes on from here at X
      start = Clock::now();
      produced_at_start = produced;
      scale = s;
    }
    const auto now = Clock::now();
    const auto due = produced_at_start +
                     static_cast<std::uint64_t>(std::chrono::duration<double>(now - start).count() * scale / dt);
    for (int n = 0; produced < due && n < 2000; ++n, ++produced) {
      std::lock_guard lock(lock_);
      const Frame f = world_.next_frame();
      stand_.tick(now);
      emit_frame(f);
    }
    const auto next = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                                  static_cast<double>(produced + 1 - produced_at_start) * dt / scale));
    std::this_thread::sleep_until(std::min(next, Clock::now() + std::chrono::milliseconds(10)));
  }
}

// ---------------------------------------------------------------- the probe
void Simulator::emit_frame(const Frame& f) {
  std::lock_guard lock(probe_mutex_);
  for (int i = 0; i < 3; ++i) sums_[i] += f.gyro_counts[i];
  for (int i = 0; i < 3; ++i) sums_[3 + i] += f.accel_counts[i];
  temperature_sum_ += f.temperature;
  if (++accumulated_ < base_per_output_) return;
  probe::DataFrame out;
  out.sequence = output_sequence_++;
  out.time_us = static_cast<std::uint64_t>(std::llround(f.time * 1e6));
  for (int i = 0; i < 6; ++i) {  // whole counts, the remainder carried (a pulse output)
    const double total = remainders_[i] + sums_[i];
    const double whole = std::floor(total);
    remainders_[i] = total - whole;
    sums_[i] = 0.0;
    (i < 3 ? out.gyro[i] : out.accel[i - 3]) = static_cast<std::int32_t>(whole);
  }
  const auto cdeg = static_cast<std::int16_t>(std::lround(temperature_sum_ / accumulated_ * 100.0));
  out.gyro_temperature_cdeg = out.accel_temperature_cdeg = cdeg;
  out.status = coeff_image_ ? 0 : probe::data_status::kCoefficientsInvalid;
  temperature_sum_ = 0.0;
  accumulated_ = 0;
  // The probe computes its attitude from every frame it makes, streamed or not.
  const std::optional<probe::AttitudeFrame> attitude = attitude_.add(out);
  if (!streaming_) return;
  if (Clock::now() < stall_until_) {
    ++frames_stalled_;
    return;
  }
  auto bytes = probe::encode_data(out);
  if (corrupt_rate_ > 0.0 && std::uniform_real_distribution<double>(0.0, 1.0)(fault_rng_) < corrupt_rate_) {
    const std::size_t at = 2 + fault_rng_() % (bytes.size() - 2);
    bytes[at] = static_cast<std::uint8_t>(bytes[at] ^ (1 + fault_rng_() % 255));
    ++frames_corrupted_;
  }
  ++frames_sent_;
  queue_packet(bytes, true);
  if (attitude) {  // after the data frame that ends its window
    ++attitude_sent_;
    queue_packet(probe::encode_attitude(*attitude), false);
  }
}

void Simulator::queue_packet(const std::vector<std::uint8_t>& packet, bool is_frame) {
  bool overrun = false;
  for (auto& o : probe_outputs_) {
    if (o->fd < 0) continue;  // the pty while unplugged
    if (o->out.size() + packet.size() > kMaxBacklog) {
      overrun = true;
      continue;
    }
    o->out.insert(o->out.end(), packet.begin(), packet.end());
  }
  if (overrun && is_frame) ++frames_overrun_;
  wake_probe();
}

void Simulator::wake_probe() {
  const char c = 1;
  [[maybe_unused]] auto n = ::write(wake_[1], &c, 1);
}

void Simulator::probe_command(Output& from, const probe::Packet& p) {
  const auto type = static_cast<probe::Type>(p.type);
  auto reply = [&](const std::vector<std::uint8_t>& bytes) {
    if (from.out.size() + bytes.size() <= kMaxBacklog) from.out.insert(from.out.end(), bytes.begin(), bytes.end());
  };
  auto ack = [&](probe::Result r) { reply(probe::encode_ack(p.type, r)); };
  switch (type) {
    case probe::Type::Identify: {
      probe::Identity id;
      id.base_rate_hz = static_cast<std::uint16_t>(std::lround(world_.config().probe.sample_rate));
      id.sample_rate_hz = static_cast<std::uint16_t>(id.base_rate_hz / base_per_output_);
      id.serial_number = serial();
      id.firmware = std::string("fogcal-sim ") + FOGCAL_VERSION;
      id.protocol_minor = probe::kProtocolMinor;  // 1.1: which coefficient file it runs
      probe::StoredCoefficientFile f;
      if (coeff_image_) {
        f.valid = true;
        f.length = static_cast<std::uint32_t>(coeff_file_.size());
        f.crc32 = wire::coeff::file_crc32(coeff_file_);
        f.image_major = coeff_image_->major;
        f.image_minor = coeff_image_->minor;
        f.source_sha256 = coeff_image_->source_sha256;
      }
      id.coefficient_file = f;
      reply(probe::encode_identity(id));
      return;
    }
    case probe::Type::StartStream:
      if (!p.payload.empty()) return ack(probe::Result::BadLength);
      streaming_ = true;
      return ack(probe::Result::Ok);
    case probe::Type::StopStream:
      if (!p.payload.empty()) return ack(probe::Result::BadLength);
      streaming_ = false;
      return ack(probe::Result::Ok);
    case probe::Type::SetRate: {
      if (p.payload.size() != 2) return ack(probe::Result::BadLength);
      const int rate = probe::get_u16(p.payload.data());
      const int base = static_cast<int>(std::lround(world_.config().probe.sample_rate));
      if (rate <= 0 || rate > base || base % rate != 0) return ack(probe::Result::BadValue);
      base_per_output_ = base / rate;
      accumulated_ = 0;
      sums_.fill(0.0);
      temperature_sum_ = 0.0;
      attitude_.configure(coeff_image_ ? std::optional(coeff_image_->correction) : std::nullopt, rate);
      return ack(probe::Result::Ok);
    }
    case probe::Type::CoeffWrite:
    case probe::Type::CoeffCommit:
    case probe::Type::CoeffRead:
      return coeff_command(from, p);
    default:
      return ack(probe::Result::Unsupported);
  }
}

void Simulator::coeff_command(Output& from, const probe::Packet& p) {
  auto ack = [&](probe::Result r) {
    const auto bytes = probe::encode_ack(p.type, r);
    if (from.out.size() + bytes.size() <= kMaxBacklog) from.out.insert(from.out.end(), bytes.begin(), bytes.end());
  };
  const std::uint8_t* d = p.payload.data();
  const std::size_t n = p.payload.size();
  switch (static_cast<probe::Type>(p.type)) {
    case probe::Type::CoeffWrite: {  // u32 offset, data: into the staging buffer
      if (n < 4) return ack(probe::Result::BadLength);
      const std::uint64_t offset = probe::get_u32(d), end = offset + (n - 4);
      if (end > probe::kCoeffFileMax) return ack(probe::Result::BadValue);
      if (coeff_staging_.size() < end) coeff_staging_.resize(end, 0);
      std::copy(d + 4, d + n, coeff_staging_.begin() + static_cast<std::ptrdiff_t>(offset));
      if (coeff_corrupt_writes_ > 0 && end > offset) {  // fault: the chunk lands damaged (Ack Ok all the same)
        --coeff_corrupt_writes_;
        coeff_staging_[offset] ^= 0x01;
      }
      return ack(probe::Result::Ok);
    }
    case probe::Type::CoeffCommit: {  // u32 length, u32 CRC-32 of staging[0, length)
      if (n != 8) return ack(probe::Result::BadLength);
      const std::uint32_t length = probe::get_u32(d), crc = probe::get_u32(d + 4);
      if (length == 0 || length > probe::kCoeffFileMax) return ack(probe::Result::BadValue);
      if (coeff_staging_.size() < length) coeff_staging_.resize(length, 0);
      const std::span<const std::uint8_t> file(coeff_staging_.data(), length);
      if (probe::crc32(file) != crc) return ack(probe::Result::BadCrc);  // the stored file is unchanged
      try {  // as firmware would: only a valid image for this probe is kept
        coeff_image_ = wire::coeff::decode(file, serial());
      } catch (const wire::coeff::ImageError& e) {
        ++coeff_refused_;
        coeff_last_refusal_ = e.what();
        return ack(probe::Result::BadValue);  // the stored file (and its decoded image) unchanged
      }
      coeff_file_.assign(file.begin(), file.end());
      coeff_staging_.clear();
      attitude_.configure(coeff_image_->correction, output_rate_hz());  // applied from the next frame on
      return ack(probe::Result::Ok);
    }
    case probe::Type::CoeffRead: {  // u32 offset, u8 count: from the stored file
      if (n != 5) return ack(probe::Result::BadLength);
      const std::uint32_t offset = probe::get_u32(d);
      const std::size_t count = d[4];
      if (count == 0 || count > probe::kCoeffChunkMax || offset > coeff_file_.size())
        return ack(probe::Result::BadValue);
      probe::CoeffData out;
      out.offset = offset;
      const auto first = coeff_file_.begin() + static_cast<std::ptrdiff_t>(offset);
      out.bytes.assign(first, first + static_cast<std::ptrdiff_t>(std::min(count, coeff_file_.size() - offset)));
      const auto bytes = probe::encode_coeff_data(out);
      if (from.out.size() + bytes.size() <= kMaxBacklog) from.out.insert(from.out.end(), bytes.begin(), bytes.end());
      return;
    }
    default:
      return ack(probe::Result::Unsupported);
  }
}

// The probe's USB-serial adapter unplugged: the pty's master is closed, so whoever holds the line
// open sees a hang-up (POLLHUP, read() 0, write() EIO), and the stable link goes away, as udev
// removes /dev/serial/by-id/... . Replugged after the given time: a new pty (a new /dev/pts/N, as
// a replugged adapter may come back as ttyUSB1 while ttyUSB0 is still held), the link points at
// it again. The probe itself kept running: its sequence goes on, the host sees a gap.
void Simulator::pty_unplug_and_replug() {
  Output& pty = *probe_outputs_.front();
  const auto now = Clock::now();
  if (pty_hangup_ms_ >= 0) {
    ::unlink(probe_link_.c_str());  // first: whoever sees the hang-up finds no link
    if (pty.fd >= 0) ::close(pty.fd);
    pty.fd = -1;
    pty.out.clear();
    pty.in = probe::StreamDecoder{};
    pty_unplugged_ = true;
    pty_replug_at_ = now + std::chrono::milliseconds(pty_hangup_ms_);
    pty_hangup_ms_ = -1;
  }
  if (pty_unplugged_ && now >= pty_replug_at_) {
    int slave = -1;
    std::string path;
    try {
      pty.fd = open_pty(path, slave);
    } catch (const std::exception&) {
      pty_replug_at_ = now + std::chrono::milliseconds(100);  // try again
      return;
    }
    ::close(slave);
    probe_master_ = pty.fd;
    probe_path_ = path;
    pty_unplugged_ = false;
    ++pty_replugs_;
    try {
      link_probe_tty();
    } catch (const std::exception&) {  // the line works; only its stable name is missing
    }
  }
}

void Simulator::probe_loop() {
  std::vector<pollfd> fds;
  while (!stop_) {
    fds.clear();
    fds.push_back({probe_listen_, POLLIN, 0});
    fds.push_back({wake_[0], POLLIN, 0});
    {
      std::lock_guard lock(probe_mutex_);
      for (auto& o : probe_outputs_) {
        if (o->is_pty && hung_up(o->fd)) {  // nobody on the line: bytes fall on the floor
          o->out.clear();
          fds.push_back({-1, 0, 0});
          continue;
        }
        fds.push_back({o->fd, static_cast<short>(POLLIN | (o->out.empty() ? 0 : POLLOUT)), 0});
      }
    }
    ::poll(fds.data(), fds.size(), 20);
    std::lock_guard lock(probe_mutex_);
    const bool pty_changed = pty_hangup_ms_ >= 0 || pty_unplugged_;
    if (pty_changed) pty_unplug_and_replug();
    if (fds[1].revents & POLLIN) {
      char buf[256];
      while (::read(wake_[0], buf, sizeof buf) > 0) {
      }
    }
    for (std::size_t k = 0; k < probe_outputs_.size() && k + 2 < fds.size(); ++k) {
      Output& o = *probe_outputs_[k];
      const short ev = fds[k + 2].revents;
      if (fds[k + 2].fd < 0 || (o.is_pty && pty_changed)) continue;
      bool dead = !o.is_pty && (ev & (POLLERR | POLLNVAL | POLLHUP));
      if (!dead && (ev & POLLIN)) {
        std::uint8_t buf[512];
        const ssize_t n = ::read(o.fd, buf, sizeof buf);
        if (n > 0) {
          o.in.feed(std::span(buf, static_cast<std::size_t>(n)));
          while (auto p = o.in.next()) probe_command(o, *p);
        } else if (n == 0 || (errno != EAGAIN && errno != EINTR && errno != EIO)) {
          dead = !o.is_pty;
        }
      }
      if (!dead && !o.out.empty()) {
        const ssize_t n = ::write(o.fd, o.out.data(), o.out.size());
        if (n > 0) o.out.erase(o.out.begin(), o.out.begin() + n);
        else if (n < 0 && errno != EAGAIN && errno != EINTR && errno != EIO) dead = !o.is_pty;
      }
      if (dead) o.out.clear(), ::close(o.fd), o.fd = -1;
    }
    if (probe_disconnect_) {
      for (auto& o : probe_outputs_)
        if (!o->is_pty && o->fd >= 0) ::close(o->fd), o->fd = -1;
      probe_disconnect_ = false;
    }
    std::erase_if(probe_outputs_, [](const auto& o) { return o->fd < 0 && !o->is_pty; });
    if (fds[0].revents & POLLIN) {
      const int fd = ::accept4(probe_listen_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd >= 0) {
        const int one = 1;
        ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        auto o = std::make_unique<Output>();
        o->fd = fd;
        probe_outputs_.push_back(std::move(o));
      }
    }
  }
}

// ---------------------------------------------------------------- Modbus
// One poll loop serves every connection. libmodbus decodes each request and encodes its reply;
// the reply is captured (through a socket pair) and written to the connection at once or, when
// `modbus-delay` asks for it, queued with its due time. A connection with a late reply pending
// is not read (the controller answers one request at a time per connection) while the others,
// the probe and the world clock carry on.
void Simulator::modbus_loop() {
  modbus_t* tcp = modbus_new_tcp("127.0.0.1", 0);  // codecs only: the sockets are ours
  modbus_t* rtu = modbus_new_rtu(rtu_path_.c_str(), 115200, 'N', 8, 1);
  int capture[2] = {-1, -1};
  if (!tcp || !rtu) throw std::runtime_error("libmodbus: cannot create a context");
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, capture) != 0) throw std::runtime_error("socketpair failed");
  set_nonblocking(capture[1]);
  modbus_set_slave(rtu, wire::stand::kDefaultUnitId);
  modbus_set_indication_timeout(tcp, 1, 0);
  modbus_set_indication_timeout(rtu, 1, 0);

  struct Pending {
    Clock::time_point due;
    std::vector<std::uint8_t> bytes;
  };
  struct Connection {
    int fd = -1;
    bool is_rtu = false;
    std::deque<Pending> pending;
  };
  Connection line;  // the RTU line (its fd is the pty master while a client holds it open)
  line.is_rtu = true;
  std::vector<Connection> clients;
  Clock::time_point restart_until{};
  std::uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];

  auto send_bytes = [](const Connection& c, const std::vector<std::uint8_t>& bytes) {
    const ssize_t n = c.is_rtu ? ::write(c.fd, bytes.data(), bytes.size())
                               : ::send(c.fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    return n == static_cast<ssize_t>(bytes.size()) || c.is_rtu;  // a pty client may have gone: not fatal
  };
  // Serve one request on `c`; false when the (TCP) connection is gone.
  auto serve = [&](Connection& c) {
    modbus_t* ctx = c.is_rtu ? rtu : tcp;
    modbus_set_socket(ctx, c.fd);
    const int rc = modbus_receive(ctx, query);
    if (rc < 0 && c.is_rtu) modbus_flush(ctx);
    if (rc <= 0) return rc == 0 || c.is_rtu;
    ++mb_requests_;
    const int header = modbus_get_header_length(ctx);
    const int pdu_length = rc - header - (c.is_rtu ? 2 : 0);
    if (mb_drop_count_ > 0) {
      --mb_drop_count_;
      ++mb_dropped_;
      return true;
    }
    const auto now = Clock::now();
    {
      std::lock_guard lock(lock_);
      const int exception = stand_.handle(query + header, pdu_length, now);
      stand_.fill(mapping_->tab_registers);
      modbus_set_socket(ctx, capture[0]);
      if (exception != 0) {
        ++mb_exceptions_;
        modbus_reply_exception(ctx, query, static_cast<unsigned>(exception));
      } else {
        modbus_reply(ctx, query, rc, mapping_);
      }
    }
    Pending reply{now, {}};
    std::uint8_t buf[MODBUS_TCP_MAX_ADU_LENGTH];
    for (ssize_t n; (n = ::read(capture[1], buf, sizeof buf)) > 0;) reply.bytes.insert(reply.bytes.end(), buf, buf + n);
    if (mb_delay_count_ > 0) {
      --mb_delay_count_;
      ++mb_delayed_;
      reply.due += std::chrono::milliseconds(mb_delay_ms_.load());
    }
    if (reply.due > now || !c.pending.empty()) {
      c.pending.push_back(std::move(reply));
      return true;
    }
    return send_bytes(c, reply.bytes);
  };
  auto close_clients = [&] {
    for (auto& c : clients) ::close(c.fd);
    clients.clear();
    line.pending.clear();
  };

  std::vector<pollfd> fds;
  while (!stop_) {
    if (mb_disconnect_.exchange(false)) close_clients();
    if (const int ms = mb_restart_ms_.exchange(-1); ms >= 0) {
      close_clients();
      restart_until = Clock::now() + std::chrono::milliseconds(ms);
    }
    // Wake for the listener, the line, readable connections and the next due reply.
    auto wake = Clock::now() + std::chrono::milliseconds(20);
    line.fd = hung_up(rtu_master_) ? -1 : rtu_master_;
    if (line.fd < 0) line.pending.clear();
    fds.clear();
    fds.push_back({modbus_listen_, POLLIN, 0});
    for (Connection* c : {&line}) {
      fds.push_back({c->fd, static_cast<short>(c->pending.empty() ? POLLIN : 0), 0});
      if (!c->pending.empty()) wake = std::min(wake, c->pending.front().due);
    }
    for (auto& c : clients) {
      fds.push_back({c.fd, static_cast<short>(c.pending.empty() ? POLLIN : 0), 0});
      if (!c.pending.empty()) wake = std::min(wake, c.pending.front().due);
    }
    const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(wake - Clock::now()).count() + 1;
    ::poll(fds.data(), fds.size(), static_cast<int>(std::clamp<long long>(wait, 0, 20)));
    const auto now = Clock::now();
    const bool restarting = now < restart_until;
    // Only the connections that were polled have events in fds; one accepted below waits for the
    // next round (reading fds past its end gave it garbage events and sometimes closed it).
    const std::size_t polled = clients.size();
    if (fds[0].revents & POLLIN) {
      const int fd = ::accept4(modbus_listen_, nullptr, nullptr, SOCK_CLOEXEC);
      if (fd >= 0) {
        if (restarting) {
          ::close(fd);  // still booting
        } else {
          const int one = 1;
          ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
          clients.push_back({fd, false, {}});
          ++mb_connections_;
        }
      }
    }
    // Late replies that are due.
    auto flush_due = [&](Connection& c) {
      while (!c.pending.empty() && c.pending.front().due <= now) {
        if (!send_bytes(c, c.pending.front().bytes)) return false;
        c.pending.pop_front();
      }
      return true;
    };
    if (line.fd >= 0) flush_due(line);
    std::vector<int> gone;
    for (std::size_t k = 0; k < polled; ++k) {
      const short ev = fds[k + 2].revents;
      Connection& c = clients[k];
      if (!flush_due(c) || (ev & (POLLERR | POLLNVAL)) || (!c.pending.empty() && (ev & POLLHUP))) {
        gone.push_back(c.fd);
        continue;
      }
      if (c.pending.empty() && (ev & (POLLIN | POLLHUP)) && !serve(c)) gone.push_back(c.fd);
    }
    if (line.fd >= 0 && (fds[1].revents & POLLIN) && line.pending.empty()) {
      if (restarting) {  // a booting controller hears nothing
        std::uint8_t buf[512];
        while (::read(line.fd, buf, sizeof buf) > 0) {
        }
      } else {
        serve(line);
      }
    }
    for (int fd : gone) {
      ::close(fd);
      std::erase_if(clients, [fd](const Connection& c) { return c.fd == fd; });
    }
  }
  for (auto& c : clients) ::close(c.fd);
  modbus_set_socket(tcp, -1);
  modbus_set_socket(rtu, -1);
  modbus_free(tcp);
  modbus_free(rtu);
  ::close(capture[0]);
  ::close(capture[1]);
}

// ---------------------------------------------------------------- control
std::string Simulator::control(const std::string& line) {
  std::istringstream in(line);
  std::string cmd;
  in >> cmd;
  auto need_axis = [&](int& axis) {
    if (!(in >> axis) || axis < 0 || axis >= stand_.axis_count())
      throw std::invalid_argument("expected an axis 0.." + std::to_string(stand_.axis_count() - 1));
  };
  try {
    if (cmd == "status") {
      nlohmann::json j;
      {
        std::lock_guard lock(lock_);
        j["time"] = world_.time();
        j["time_scale"] = time_scale_.load();
        j["estop"] = stand_.estop_latched();
        for (int a = 0; a < stand_.axis_count(); ++a)
          j["axes"].push_back({{"status", stand_.status(a)}, {"fault", stand_.fault(a)},
                               {"position_deg", world_.encoder(a) / units::kDeg}});
        j["mounted"] = mounted_;
      }
      {
        std::lock_guard lock(probe_mutex_);
        j["frames_sent"] = frames_sent_;
        j["frames_corrupted"] = frames_corrupted_;
        j["frames_stalled"] = frames_stalled_;
        j["frames_overrun"] = frames_overrun_;
        j["streaming"] = streaming_;
        j["probe_tcp_clients"] = probe_outputs_.size() - 1;
        j["probe_tty"] = pty_unplugged_ ? "" : probe_path_;
        j["probe_tty_link"] = probe_link_;
        j["probe_tty_replugs"] = pty_replugs_;
        j["coeff_file_bytes"] = coeff_file_.size();
        j["coeff_valid"] = coeff_image_.has_value();
        j["coeff_refused"] = coeff_refused_;
        j["coeff_last_refusal"] = coeff_last_refusal_;
        j["attitude_frames_sent"] = attitude_sent_;
      }
      j["modbus_requests"] = mb_requests_.load();
      j["modbus_dropped"] = mb_dropped_.load();
      j["modbus_delayed"] = mb_delayed_.load();
      j["modbus_exceptions"] = mb_exceptions_.load();
      j["modbus_connections"] = mb_connections_.load();
      return "ok " + j.dump();
    }
    if (cmd == "modbus-delay") {
      int ms = 0, n = 1;
      if (!(in >> ms) || ms < 0) throw std::invalid_argument("expected a delay in ms");
      in >> n;
      mb_delay_ms_ = ms;
      mb_delay_count_ = n;
      return "ok";
    }
    if (cmd == "modbus-drop") {
      int n = 1;
      in >> n;
      mb_drop_count_ = n;
      return "ok";
    }
    if (cmd == "modbus-disconnect") {
      mb_disconnect_ = true;
      return "ok";
    }
    if (cmd == "modbus-restart") {
      int ms = 500;
      in >> ms;
      {
        std::lock_guard lock(lock_);
        stand_.power_cycle(Clock::now());
      }
      mb_restart_ms_ = std::max(ms, 0);
      return "ok";
    }
    if (cmd == "fault") {
      int axis = 0, code = 0;
      need_axis(axis);
      if (!(in >> code) || code <= 0 || code > 0xFFFF) throw std::invalid_argument("expected a fault code 1..65535");
      std::lock_guard lock(lock_);
      stand_.latch_fault(axis, static_cast<std::uint16_t>(code));
      return "ok";
    }
    if (cmd == "estop") {
      std::lock_guard lock(lock_);
      stand_.estop();
      return "ok";
    }
    if (cmd == "no-settle") {
      int axis = 0;
      need_axis(axis);
      std::lock_guard lock(lock_);
      stand_.never_settle_next_move(axis);
      return "ok";
    }
    if (cmd == "probe-corrupt") {
      double rate = -1;
      if (!(in >> rate) || !(rate >= 0.0 && rate <= 1.0)) throw std::invalid_argument("expected a rate 0..1");
      std::lock_guard lock(probe_mutex_);
      corrupt_rate_ = rate;
      return "ok";
    }
    if (cmd == "coeff-corrupt-write") {
      int n = 1;
      if ((in >> std::ws).peek() != EOF && (!(in >> n) || n < 0)) throw std::invalid_argument("expected a count");
      std::lock_guard lock(probe_mutex_);
      coeff_corrupt_writes_ = n;
      return "ok";
    }
    if (cmd == "probe-stall") {
      int ms = 0;
      if (!(in >> ms) || ms < 0) throw std::invalid_argument("expected a stall in ms");
      std::lock_guard lock(probe_mutex_);
      stall_until_ = Clock::now() + std::chrono::milliseconds(ms);
      return "ok";
    }
    if (cmd == "probe-disconnect") {
      std::lock_guard lock(probe_mutex_);
      probe_disconnect_ = true;
      wake_probe();
      return "ok";
    }
    if (cmd == "probe-hangup") {
      int ms = 500;
      if ((in >> std::ws).peek() != EOF && (!(in >> ms) || ms < 0)) throw std::invalid_argument("expected a replug time in ms");
      std::lock_guard lock(probe_mutex_);
      pty_hangup_ms_ = ms;
      wake_probe();
      return "ok";
    }
    if (cmd == "wrong-flip") {
      std::lock_guard lock(lock_);
      wrong_flip_next_ = true;
      return "ok";
    }
    if (cmd == "flip") {
      std::string up_text;
      in >> up_text;
      auto up = model::parse_up_axis(up_text);
      if (!up) throw std::invalid_argument("expected an up axis such as +X or -Z");
      std::lock_guard lock(lock_);
      if (world_.moving()) throw std::invalid_argument("the stand is moving");
      if (wrong_flip_next_) {  // the operator turned the fixture the wrong way: the next axis round
        const model::UpAxis all[6] = {model::UpAxis::PlusX,  model::UpAxis::PlusY,  model::UpAxis::PlusZ,
                                      model::UpAxis::MinusX, model::UpAxis::MinusY, model::UpAxis::MinusZ};
        up = all[(static_cast<int>(*up) + 1) % 6];
        wrong_flip_next_ = false;
      }
      world_.mount(*up);
      mounted_ = model::to_string(*up);
      return "ok mounted " + mounted_;
    }
    if (cmd == "time-scale") {
      double x = 0.0;
      if (!(in >> x) || !(x >= 0.01 && x <= 10000.0)) throw std::invalid_argument("expected a time scale 0.01..10000");
      time_scale_ = x;
      return "ok";
    }
    if (cmd == "quit") {
      stop_ = true;
      return "ok";
    }
    return "error unknown command '" + cmd + "'";
  } catch (const std::exception& e) {
    return "error " + cmd + ": " + e.what();
  }
}

void Simulator::control_loop() {
  struct Client {
    int fd;
    std::string in;
  };
  std::vector<Client> clients;
  std::vector<pollfd> fds;
  while (!stop_) {
    fds.clear();
    fds.push_back({control_listen_, POLLIN, 0});
    for (auto& c : clients) fds.push_back({c.fd, POLLIN, 0});
    ::poll(fds.data(), fds.size(), 50);
    if (fds[0].revents & POLLIN) {
      const int fd = ::accept4(control_listen_, nullptr, nullptr, SOCK_CLOEXEC);
      if (fd >= 0) clients.push_back({fd, {}});
    }
    for (std::size_t k = 1; k < fds.size(); ++k) {
      if (!(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      Client& c = clients[k - 1];
      char buf[512];
      const ssize_t n = ::read(c.fd, buf, sizeof buf);
      if (n <= 0) {
        ::close(c.fd);
        c.fd = -1;
        continue;
      }
      c.in.append(buf, static_cast<std::size_t>(n));
      for (auto nl = c.in.find('\n'); nl != std::string::npos; nl = c.in.find('\n')) {
        std::string line = c.in.substr(0, nl);
        c.in.erase(0, nl + 1);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        const std::string reply = control(line) + "\n";
        [[maybe_unused]] auto w = ::write(c.fd, reply.data(), reply.size());
      }
    }
    std::erase_if(clients, [](const Client& c) { return c.fd < 0; });
  }
  for (auto& c : clients) ::close(c.fd);
}

}  // namespace fogcal::sim
