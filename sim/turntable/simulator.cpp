#include "fogcal/bench/probe_frame.hpp"
#include "simulator.hpp"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <algorithm>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <optional>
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
    : options_(o), time_scale_(o.time_scale), world_(o.world), stand_(world_, o.stand),
      mapped_(o.map ? std::make_unique<MappedStand>(stand_, *o.map) : nullptr),
      modbus_(lock_, mapped_ ? static_cast<ModbusDevice&>(*mapped_) : stand_, o.host, o.modbus_port,
              wire::stand::kDefaultUnitId),
      chamber_(o.chamber), chamber_modbus_(lock_, chamber_, o.host, o.chamber_port, o.chamber.map.unit_id) {
  world_.set_probe_temperature(chamber_.block_degc());
  const double base = world_.config().probe.sample_rate;
  const double ratio = base / o.output_rate_hz;
  if (o.output_rate_hz <= 0 || std::abs(ratio - std::round(ratio)) > 1e-9 || ratio < 1.0)
    throw std::invalid_argument("probe output rate " + std::to_string(o.output_rate_hz) +
                                " Hz must divide the base rate " + std::to_string(base) + " Hz");
  base_per_output_ = static_cast<int>(std::lround(ratio));
  probe_listen_ = listen_tcp(o.host, o.probe_port);
  control_listen_ = listen_tcp(o.host, o.control_port);
  probe_master_ = open_pty(probe_path_, probe_slave_);
  ::close(probe_slave_);  // without a client the master then reports a hang-up
  if (::pipe(wake_) != 0) throw std::runtime_error("pipe failed");
  set_nonblocking(wake_[0]);
  set_nonblocking(wake_[1]);
  auto pty = std::make_unique<Output>();
  pty->fd = probe_master_;
  pty->is_pty = true;
  probe_outputs_.push_back(std::move(pty));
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
  for (int fd : {probe_listen_, control_listen_, wake_[0], wake_[1]})
    if (fd >= 0) ::close(fd);
  if (!link_dir_.empty()) {
    ::unlink(probe_link_.c_str());
    ::unlink((probe_link_ + ".new").c_str());
    ::rmdir(link_dir_.c_str());
  }
}

std::string Simulator::endpoints_json() const {
  nlohmann::json j;
  j["modbus_tcp"] = options_.host + ":" + std::to_string(modbus_.tcp_port());
  j["modbus_rtu"] = modbus_.rtu_path();
  j["chamber_tcp"] = options_.host + ":" + std::to_string(chamber_modbus_.tcp_port());
  j["chamber_rtu"] = chamber_modbus_.rtu_path();
  j["probe_tty"] = probe_path_;
  j["probe_tty_link"] = probe_link_;
  j["probe_tcp"] = options_.host + ":" + std::to_string(bound_port(probe_listen_));
  j["control"] = options_.host + ":" + std::to_string(bound_port(control_listen_));
  return j.dump();
}

void Simulator::run() {
  threads_.emplace_back([this] { world_loop(); });
  threads_.emplace_back([this] { modbus_.run(stop_); });
  threads_.emplace_back([this] { chamber_modbus_.run(stop_); });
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
      chamber_.tick(dt);
      world_.set_probe_temperature(chamber_.block_degc());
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
  const double block_degc = temperature_sum_ / accumulated_;
  const auto cdeg = static_cast<std::int16_t>(std::lround(block_degc * 100.0));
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
  // What goes on the wire: the type's channels (the probe's firmware maps them back before it
  // applies its coefficients, as the attitude above did on the probe-frame counts).
  const probe::DataFrame sent =
      options_.probe_type.is_canonical_form() ? out : bench::to_channel_frame(out, block_degc, block_degc, options_.probe_type);
  auto bytes = probe::encode_data(sent);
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
      id.protocol_minor = identify_minor_;  // 1.1: which coefficient file it runs; 1.2: its type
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
      if (id.protocol_minor >= 2) id.probe_type = bench::reported_type(options_.probe_type);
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

// ---------------------------------------------------------------- control
namespace {

/// The next argument of a command, a number lo … hi; `fallback` when the line ends before it
/// (none: the argument is required). Throws std::invalid_argument(`what`).
template <class T>
T argument(std::istringstream& in, std::optional<T> fallback, T lo, T hi, const char* what) {
  if ((in >> std::ws).peek() == EOF) {
    if (fallback) return *fallback;
    throw std::invalid_argument(what);
  }
  T v{};
  if (!(in >> v) || !(v >= lo && v <= hi)) throw std::invalid_argument(what);
  return v;
}
constexpr int kMaxMs = 3'600'000;
constexpr int kMaxCount = 1'000'000;

}  // namespace

const std::vector<Simulator::ControlCommand>& Simulator::control_commands() {
  using In = std::istringstream;
  static const auto axis = [](Simulator& s, In& in) {  // static: the handlers use it without a capture
    int a = -1;
    if (!(in >> a) || a < 0 || a >= s.stand_.axis_count())
      throw std::invalid_argument("expected an axis 0.." + std::to_string(s.stand_.axis_count() - 1));
    return a;
  };
  static const std::vector<ControlCommand> commands = {
      {"help", "", "`ok [{\"name\", \"arguments\", \"effect\"}, …]`: these commands",
       [](Simulator&, In&) {
         nlohmann::json j = nlohmann::json::array();
         for (const ControlCommand& c : control_commands())
           j.push_back({{"name", c.name}, {"arguments", c.arguments}, {"effect", c.effect}});
         return "ok " + j.dump();
       }},
      {"status", "",
       "`ok {json}`: stand time, axis status and faults, frame and Modbus counters (requests, dropped, delayed, "
       "exceptions, TCP connections accepted), the probe's pty path and link, replugs, stored coefficient-file size "
       "(`coeff_file_bytes`), whether it is a valid image (`coeff_valid`), commits refused for an invalid image "
       "(`coeff_refused`) and why the last was (`coeff_last_refusal`), attitude frames sent (`attitude_frames_sent`), "
        "the time scale (`time_scale`), and the chamber (`chamber`: air, block and set point in °C, running, alarm "
        "bits, its Modbus counters)",
       [](Simulator& s, In&) {
         nlohmann::json j;
         {
           std::lock_guard lock(s.lock_);
           j["time"] = s.world_.time();
           j["estop"] = s.stand_.estop_latched();
           for (int a = 0; a < s.stand_.axis_count(); ++a)
             j["axes"].push_back({{"status", s.stand_.status(a)}, {"fault", s.stand_.fault(a)},
                                  {"position_deg", s.world_.encoder(a) / units::kDeg}});
           j["mounted"] = s.mounted_;
         }
         {
           std::lock_guard lock(s.probe_mutex_);
           j["frames_sent"] = s.frames_sent_;
           j["frames_corrupted"] = s.frames_corrupted_;
           j["frames_stalled"] = s.frames_stalled_;
           j["frames_overrun"] = s.frames_overrun_;
           j["streaming"] = s.streaming_;
           j["probe_tcp_clients"] = s.probe_outputs_.size() - 1;
           j["probe_tty"] = s.pty_unplugged_ ? "" : s.probe_path_;
           j["probe_tty_link"] = s.probe_link_;
           j["probe_tty_replugs"] = s.pty_replugs_;
           j["coeff_file_bytes"] = s.coeff_file_.size();
           j["coeff_valid"] = s.coeff_image_.has_value();
           j["coeff_refused"] = s.coeff_refused_;
           j["coeff_last_refusal"] = s.coeff_last_refusal_;
          j["attitude_frames_sent"] = s.attitude_sent_;
         }
         const ModbusServer::Counters mb = s.modbus_.counters();
         j["modbus_requests"] = mb.requests;
         j["modbus_dropped"] = mb.dropped;
         j["modbus_delayed"] = mb.delayed;
         j["modbus_exceptions"] = mb.exceptions;
         j["modbus_connections"] = mb.connections;
         {
           std::lock_guard lock(s.lock_);
           j["chamber"] = {{"air_degC", s.chamber_.air_degc()}, {"block_degC", s.chamber_.block_degc()},
                           {"set_point_degC", s.chamber_.set_point_degc()}, {"running", s.chamber_.running()},
                           {"alarm", s.chamber_.alarm_bits()}};
         }
         const ModbusServer::Counters cm = s.chamber_modbus_.counters();
         j["chamber"]["modbus_requests"] = cm.requests;
         j["chamber"]["modbus_dropped"] = cm.dropped;
         j["chamber"]["modbus_exceptions"] = cm.exceptions;
         return "ok " + j.dump();
       }},
      {"modbus-delay", "MS [N]",
       "the next N replies (default 1) are sent MS ms late (the request is applied at once). Per connection: that "
       "connection is not read until its late reply is out; other connections, the RTU line, the probe and the world "
       "clock carry on",
       [](Simulator& s, In& in) {
         const int ms = argument<int>(in, std::nullopt, 0, kMaxMs, "expected a delay in ms");
         s.modbus_.delay_replies(ms, argument<int>(in, 1, 0, kMaxCount, "expected a count of replies"));
         return std::string("ok");
       }},
      {"modbus-drop", "[N]", "the next N requests (default 1) get no reply (and are not applied)",
       [](Simulator& s, In& in) {
         s.modbus_.drop_requests(argument<int>(in, 1, 0, kMaxCount, "expected a count of requests"));
         return std::string("ok");
       }},
      {"modbus-disconnect", "", "close every Modbus TCP connection",
       [](Simulator& s, In&) {
         s.modbus_.disconnect_clients();
         return std::string("ok");
       }},
      {"modbus-restart", "[MS]",
       "power-cycle the controller: connections closed, refused for MS ms (500), axes disabled and not homed, encoder "
       "zero lost",
       [](Simulator& s, In& in) {
         const int ms = argument<int>(in, 500, 0, kMaxMs, "expected a restart time in ms");
         {
           std::lock_guard lock(s.lock_);
           s.stand_.power_cycle(Clock::now());
         }
         s.modbus_.restart(ms);
         return std::string("ok");
       }},
      {"fault", "AXIS CODE", "latch fault CODE on AXIS (quick stop, disabled)",
       [](Simulator& s, In& in) {
         const int a = axis(s, in);
         const int code = argument<int>(in, std::nullopt, 1, 0xFFFF, "expected a fault code 1..65535");
         std::lock_guard lock(s.lock_);
         s.stand_.latch_fault(a, static_cast<std::uint16_t>(code));
         return std::string("ok");
       }},
      {"estop", "", "press the e-stop",
       [](Simulator& s, In&) {
         std::lock_guard lock(s.lock_);
         s.stand_.estop();
         return std::string("ok");
       }},
      {"no-settle", "AXIS", "the next position move on AXIS stops 3 windows off target: never in position, fault 1",
       [](Simulator& s, In& in) {
         const int a = axis(s, in);
         std::lock_guard lock(s.lock_);
         s.stand_.never_settle_next_move(a);
         return std::string("ok");
       }},
      {"chamber-no-reply", "[N]",
       "the chamber's next N requests (default 1000000: until `chamber-no-reply 0`) get no reply and are not applied",
       [](Simulator& s, In& in) {
         s.chamber_modbus_.drop_requests(argument<int>(in, 1000000, 0, 1000000, "expected a count of requests"));
         return std::string("ok");
       }},
      {"chamber-alarm", "BITS",
       "raise the chamber's alarm bits (0 clears them); while any is set the chamber stops and its air drifts back "
       "to ambient",
       [](Simulator& s, In& in) {
         const int bits = argument<int>(in, std::nullopt, 0, 0xFFFF, "expected alarm bits 0..65535");
         std::lock_guard lock(s.lock_);
         s.chamber_.set_alarm(static_cast<std::uint32_t>(bits));
         return std::string("ok");
       }},
      {"chamber-refuse", "on/off", "every set-point write is answered with ILLEGAL DATA VALUE (exception 03) while on",
       [](Simulator& s, In& in) {
         std::string v;
         in >> v;
         if (v != "on" && v != "off") throw std::invalid_argument("expected on or off");
         std::lock_guard lock(s.lock_);
         s.chamber_.refuse_set_points(v == "on");
         return std::string("ok");
       }},
      {"chamber-unstable", "AMPLITUDE [PERIOD_S]",
       "the chamber's air oscillates ±AMPLITUDE °C (0 stops it) around its target with a period of PERIOD_S s of world "
       "time (600): the probe's block never settles",
       [](Simulator& s, In& in) {
         const double a = argument<double>(in, std::nullopt, 0.0, 50.0, "expected an amplitude 0..50 degC");
         const double p = argument<double>(in, 600.0, 1.0, 1e6, "expected a period 1..1e6 s");
         std::lock_guard lock(s.lock_);
         s.chamber_.oscillate(a, p);
         return std::string("ok");
       }},
      {"wiring", "AXIS HOW",
       "wire AXIS as HOW says (give it at start, `--fault \"wiring 0 reversed\"`, or before homing): `reversed` turns the "
       "axis the other way than its position says (its motor and encoder wired the other way round, or a stand whose "
       "positive sense is fogcal's negative); `counts-reversed` makes its raw encoder counts run against its "
       "position; `normal` as built",
       [](Simulator& s, In& in) {
         const int a = axis(s, in);
         std::string how;
         in >> how;
         if (how != "normal" && how != "reversed" && how != "counts-reversed")
           throw std::invalid_argument("expected normal, reversed or counts-reversed");
         std::lock_guard lock(s.lock_);
         s.stand_.set_wiring(a, how == "reversed", how == "counts-reversed");
         return std::string("ok");
       }},
      {"probe-corrupt", "RATE", "flip one byte (after the sync) in this fraction of data frames",
       [](Simulator& s, In& in) {
         const double rate = argument<double>(in, std::nullopt, 0.0, 1.0, "expected a rate 0..1");
         std::lock_guard lock(s.probe_mutex_);
         s.corrupt_rate_ = rate;
         return std::string("ok");
       }},
      {"coeff-corrupt-write", "[N]",
       "the next N (1) CoeffWrite chunks land in the probe's staging buffer with their first byte flipped "
       "(acknowledged Ok all the same), so the commit's CRC-32 does not match: BadCrc",
       [](Simulator& s, In& in) {
         const int n = argument<int>(in, 1, 0, kMaxCount, "expected a count");
         std::lock_guard lock(s.probe_mutex_);
         s.coeff_corrupt_writes_ = n;
         return std::string("ok");
       }},
      {"probe-identify-minor", "N",
       "the probe answers Identify as a probe of protocol 1.N (0, 1 or 2, the default): 1.0 without the coefficient "
       "file, 1.1 without its type",
       [](Simulator& s, In& in) {
         const int n = argument<int>(in, std::nullopt, 0, wire::probe::kProtocolMinor, "expected a minor version 0..2");
         std::lock_guard lock(s.probe_mutex_);
         s.identify_minor_ = static_cast<std::uint8_t>(n);
         return std::string("ok");
       }},
      {"probe-stall", "MS", "the probe sends nothing for MS ms (its sequence goes on: a gap)",
       [](Simulator& s, In& in) {
         const int ms = argument<int>(in, std::nullopt, 0, kMaxMs, "expected a stall in ms");
         std::lock_guard lock(s.probe_mutex_);
         s.stall_until_ = Clock::now() + std::chrono::milliseconds(ms);
         return std::string("ok");
       }},
      {"probe-disconnect", "", "close every probe TCP connection (the reader sees end of file; connect again)",
       [](Simulator& s, In&) {
         std::lock_guard lock(s.probe_mutex_);
         s.probe_disconnect_ = true;
         s.wake_probe();
         return std::string("ok");
       }},
      {"probe-hangup", "[MS]",
       "unplug the probe's pty: its link goes, the reader sees a hang-up; after MS ms (500) a new pty, the link points "
       "at it (docs/probe-protocol.md)",
       [](Simulator& s, In& in) {
         const int ms = argument<int>(in, 500, 0, kMaxMs, "expected a replug time in ms");
         std::lock_guard lock(s.probe_mutex_);
         s.pty_hangup_ms_ = ms;
         s.wake_probe();
         return std::string("ok");
       }},
      {"flip", "UP", "the hand flip of the fixture (`+X` … `-Z`)",
       [](Simulator& s, In& in) {
         std::string up_text;
         in >> up_text;
         auto up = model::parse_up_axis(up_text);
         if (!up) throw std::invalid_argument("expected an up axis such as +X or -Z");
         std::lock_guard lock(s.lock_);
         if (s.world_.moving()) throw std::invalid_argument("the stand is moving");
         if (s.wrong_flip_next_) {  // the operator turned the fixture the wrong way: the next axis round
           const model::UpAxis all[6] = {model::UpAxis::PlusX,  model::UpAxis::PlusY,  model::UpAxis::PlusZ,
                                         model::UpAxis::MinusX, model::UpAxis::MinusY, model::UpAxis::MinusZ};
           up = all[(static_cast<int>(*up) + 1) % 6];
           s.wrong_flip_next_ = false;
         }
         s.world_.mount(*up);
         s.mounted_ = model::to_string(*up);
         return "ok mounted " + s.mounted_;
       }},
      {"wrong-flip", "", "the next `flip` mounts the next axis round instead (the reply names what was mounted)",
       [](Simulator& s, In&) {
         std::lock_guard lock(s.lock_);
         s.wrong_flip_next_ = true;
         return std::string("ok");
       }},
      {"time-scale", "X", "the world clock runs at X (0.01 … 10000) times wall time from now on (`--time-scale` at start)",
        [](Simulator& s, In& in) {
          s.time_scale_ = argument<double>(in, std::nullopt, 0.01, 10000.0, "expected a time scale 0.01..10000");
          return std::string("ok");
        }},
       {"quit", "", "stop",
       [](Simulator& s, In&) {
         s.stop_ = true;
         return std::string("ok");
       }},
  };
  return commands;
}

std::string Simulator::control(const std::string& line) {
  std::istringstream in(line);
  std::string name;
  in >> name;
  const auto& commands = control_commands();
  const auto c = std::find_if(commands.begin(), commands.end(), [&](const ControlCommand& k) { return name == k.name; });
  if (c == commands.end()) return "error unknown command '" + name + "' (help lists the commands)";
  try {
    return c->run(*this, in);
  } catch (const std::exception& e) {
    return "error " + name + ": " + e.what();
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
