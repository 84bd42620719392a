#include "fogcal/bench/modbus_chamber.hpp"

#include <modbus/modbus.h>
#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <sstream>
#include <thread>

namespace fogcal::bench {

namespace {

using Clock = std::chrono::steady_clock;
using Kind = ChamberError::Kind;

/// The temperatures a chamber's air can have (a reading outside is a wrong map or a broken sensor).
constexpr double kLowestDegc = -150.0, kHighestDegc = 400.0;

bool is_exception(int err) { return err >= EMBXILFUN && err <= EMBXGTAR; }

std::string exception_name(int err) {
  switch (err) {
    case EMBXILFUN: return "ILLEGAL FUNCTION (exception 01)";
    case EMBXILADD: return "ILLEGAL DATA ADDRESS (exception 02)";
    case EMBXILVAL: return "ILLEGAL DATA VALUE (exception 03)";
    case EMBXSFAIL: return "SERVER DEVICE FAILURE (exception 04)";
    case EMBXSBUSY: return "SERVER DEVICE BUSY (exception 06)";
    default: return modbus_strerror(err);
  }
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

}  // namespace

ModbusChamber::ModbusChamber(ChamberConfig config) : config_(std::move(config)) {
  limits_ = {config_.min_set_point_degc, config_.max_set_point_degc, config_.max_ramp_degc_per_min};
  link_ = parse_link_uri(config_.uri, LinkRole::Chamber);
  if (link_.is_tcp()) link_.host = ipv4_address(link_);
  ctx_ = link_.is_tcp() ? modbus_new_tcp(link_.host.c_str(), link_.port)
                        : modbus_new_rtu(link_.device.c_str(), link_.baud, link_.parity, link_.data_bits, link_.stop_bits);
  if (!ctx_) throw InputError(config_.uri + ": libmodbus cannot make a context: " + modbus_strerror(errno));
  modbus_set_slave(ctx_, config_.unit_id);
  modbus_set_error_recovery(ctx_, MODBUS_ERROR_RECOVERY_NONE);  // never ..._LINK: it retries forever
  const auto ms = config_.timeout.count();
  modbus_set_response_timeout(ctx_, static_cast<std::uint32_t>(ms / 1000), static_cast<std::uint32_t>(ms % 1000) * 1000);
  if (!link_.is_tcp()) modbus_set_byte_timeout(ctx_, 0, 50'000);
}

ModbusChamber::~ModbusChamber() {
  modbus_close(ctx_);
  modbus_free(ctx_);
}

std::string ModbusChamber::describe() const { return "modbus " + config_.uri + " unit " + std::to_string(config_.unit_id); }

std::string ModbusChamber::chamber() const { return "chamber '" + config_.name + "' (" + describe() + ")"; }

void ModbusChamber::event(const std::string& line) noexcept {
  if (!events_) return;
  try {
    events_(line);
  } catch (...) {  // reporting must never stop a request or a recovery
  }
}

ModbusChamber::Link ModbusChamber::classify(int err) const {
  if (is_exception(err)) return Link::Exception;
  switch (err) {
    case ETIMEDOUT:
    case EMBBADCRC:
    case EMBBADDATA:
    case EMBBADEXC:
    case EMBUNKEXC:
    case EMBMDATA:
    case EMBBADSLAVE:
      return Link::Timeout;
    default:
      return Link::Lost;
  }
}

void ModbusChamber::recover(Link why) {
  if (why == Link::Timeout) ++counters_.timeouts;
  if (!link_.is_tcp() && why == Link::Timeout && connected_) {
    // A late reply must not be taken for the next one: discard input until the line is quiet
    // for one response timeout (at most four).
    const int fd = modbus_get_socket(ctx_);
    const auto deadline = Clock::now() + 4 * config_.timeout;
    for (;;) {
      modbus_flush(ctx_);
      pollfd p{fd, POLLIN, 0};
      if (fd < 0 || ::poll(&p, 1, static_cast<int>(config_.timeout.count())) <= 0 || Clock::now() > deadline) break;
    }
    modbus_flush(ctx_);
    return;
  }
  modbus_close(ctx_);  // TCP after a timeout, or any lost link: a fresh connection
  connected_ = false;
}

void ModbusChamber::connect() {
  if (connected_) modbus_close(ctx_);
  connected_ = false;
  establish(ever_connected_);
  if (config_.ramp) {
    const auto regs = config_.ramp->encode(config_.max_ramp_degc_per_min);  // checked by the bench file
    write_field(*config_.ramp, *regs, "setting the ramp to " + fmt(config_.max_ramp_degc_per_min) + " °C/min");
  }
}

void ModbusChamber::disconnect() {
  modbus_close(ctx_);
  connected_ = false;
}

void ModbusChamber::establish(bool reconnect) {
  auto backoff = config_.backoff;
  std::string last;
  for (int attempt = 1; attempt <= config_.reconnect_attempts; ++attempt) {
    modbus_close(ctx_);
    if (modbus_connect(ctx_) == 0) {
      // A chamber that accepts the connection but does not answer is not connected: read it once.
      std::uint16_t r[2];
      const wire::RegisterField& f = config_.air_temperature;
      ++counters_.requests;
      const int rc = f.table == wire::RegisterTable::Input ? modbus_read_input_registers(ctx_, f.address, f.width(), r)
                                                           : modbus_read_registers(ctx_, f.address, f.width(), r);
      if (rc == f.width()) {
        connected_ = true;
        ever_connected_ = true;
        if (reconnect) {
          ++counters_.reconnects;
          event(chamber() + ": reconnected (connect attempt " + std::to_string(attempt) + ")");
        }
        return;
      }
      const int err = errno;
      if (is_exception(err))
        throw ChamberError(Kind::Refused, chamber() + ": reading the air temperature at " + f.describe() +
                                              ": " + exception_name(err) + " (is the bench file's [chamber] map this chamber's?)");
      if (classify(err) == Link::Timeout) ++counters_.timeouts;
      last = std::string("connected, but reading the air temperature failed: ") + modbus_strerror(err);
    } else {
      last = modbus_strerror(errno);
    }
    modbus_close(ctx_);
    connected_ = false;
    event(chamber() + ": " + (reconnect ? "reconnect" : "connect") + " attempt " + std::to_string(attempt) + " of " +
          std::to_string(config_.reconnect_attempts) + " failed (" + last + ")" +
          (attempt < config_.reconnect_attempts ? "; next in " + std::to_string(backoff.count()) + " ms" : ""));
    if (attempt < config_.reconnect_attempts) {
      std::this_thread::sleep_for(backoff);
      backoff = std::min(backoff * 2, std::chrono::milliseconds(5000));
    }
  }
  throw ChamberError(Kind::ConnectionLost, chamber() + ": no working connection after " +
                                               std::to_string(config_.reconnect_attempts) + " attempts; the last: " + last);
}

void ModbusChamber::transact(const std::string& what, const std::function<int()>& request) {
  int err = 0;
  Link last = Link::Timeout;
  for (int attempt = 0; attempt <= config_.retries; ++attempt) {
    if (attempt > 0) ++counters_.retries;
    if (!connected_) establish(true);
    ++counters_.requests;
    if (request() >= 0) return;
    err = errno;
    last = classify(err);
    if (last == Link::Exception)
      throw ChamberError(Kind::Refused, chamber() + ": " + what + ": refused: " + exception_name(err));
    recover(last);
    event(chamber() + ": " + what + ": " +
          (last == Link::Timeout ? "no reply within " + std::to_string(config_.timeout.count()) + " ms" : std::string("link lost")) +
          " (" + modbus_strerror(err) + "), attempt " + std::to_string(attempt + 1) + " of " +
          std::to_string(config_.retries + 1) + (attempt < config_.retries ? "; retrying" : "; giving up"));
  }
  throw ChamberError(last == Link::Timeout ? Kind::Timeout : Kind::ConnectionLost,
                     chamber() + ": " + what + ": " +
                         (last == Link::Timeout ? "no reply within " + std::to_string(config_.timeout.count()) + " ms"
                                                : std::string("link lost")) +
                         " after " + std::to_string(config_.retries + 1) + " attempts (" + modbus_strerror(err) + ")");
}

std::vector<std::uint16_t> ModbusChamber::read_field(const wire::RegisterField& f, const std::string& what) {
  std::vector<std::uint16_t> r(static_cast<std::size_t>(f.width()));
  transact(what + " at " + f.describe(), [&] {
    const int rc = f.table == wire::RegisterTable::Input ? modbus_read_input_registers(ctx_, f.address, f.width(), r.data())
                                                         : modbus_read_registers(ctx_, f.address, f.width(), r.data());
    return rc == f.width() ? rc : -1;
  });
  return r;
}

void ModbusChamber::write_field(const wire::RegisterField& f, const std::vector<std::uint16_t>& regs, const std::string& what) {
  transact(what + " at " + f.describe(), [&] {
    if (regs.size() == 1) return modbus_write_register(ctx_, f.address, regs[0]) == 1 ? 1 : -1;
    const int n = static_cast<int>(regs.size());
    return modbus_write_registers(ctx_, f.address, n, regs.data()) == n ? n : -1;
  });
  ++counters_.writes;
}

double ModbusChamber::temperature(const wire::RegisterField& f, const std::string& what) {
  const double v = f.decode(read_field(f, "reading the " + what).data());
  if (!std::isfinite(v) || v < kLowestDegc || v > kHighestDegc)
    throw ChamberError(Kind::BadValue, chamber() + ": the " + what + " read at " + f.describe() + " is " + fmt(v) +
                                           " °C: not a temperature a chamber can have (check the bench file's [chamber] map)");
  return v;
}

ChamberState ModbusChamber::read_values() {
  ChamberState s;
  s.air_degc = temperature(config_.air_temperature, "air temperature");
  s.set_point_degc = config_.set_point.readable() ? temperature(config_.set_point, "set point") : std::nan("");
  if (config_.run.readable())
    s.running = config_.run.decode(read_field(config_.run, "reading the run state").data()) == static_cast<double>(config_.run_value);
  const double bits = config_.alarm.decode(read_field(config_.alarm, "reading the alarm").data());
  // The alarm register is an integer type (the bench file refuses f32): its raw bits, as unsigned.
  s.alarm_bits = static_cast<std::uint32_t>(static_cast<std::int64_t>(bits));
  s.alarm = (s.alarm_bits & config_.alarm_mask) != 0;
  return s;
}

ChamberState ModbusChamber::read_state() {
  if (!connected_) establish(true);
  return read_values();
}

void ModbusChamber::set_set_point(double degc) {
  const std::string what = "set point " + fmt(degc) + " °C";
  if (!std::isfinite(degc) || degc < limits_.min_set_point_degc || degc > limits_.max_set_point_degc)
    throw ChamberError(Kind::Refused, chamber() + ": " + what + ": outside the bench file's limits " +
                                          fmt(limits_.min_set_point_degc) + "…" + fmt(limits_.max_set_point_degc) +
                                          " °C (chamber.min_set_point_degc, chamber.max_set_point_degc); nothing written");
  const std::optional<std::vector<std::uint16_t>> regs = config_.set_point.encode(degc);
  if (!regs)
    throw ChamberError(Kind::Refused, chamber() + ": " + what + ": does not fit the set point register " +
                                          config_.set_point.describe() + "; nothing written");
  write_field(config_.set_point, *regs, "writing the " + what);
  if (!config_.set_point.readable()) return;
  const double kept = temperature(config_.set_point, "set point");
  if (std::abs(kept - degc) > 0.5 * std::abs(config_.set_point.scale) + 1e-6 * std::max(1.0, std::abs(degc)))
    throw ChamberError(Kind::Refused, chamber() + ": " + what + ": the chamber kept " + fmt(kept) + " °C (it limits or refuses the value)");
}

void ModbusChamber::run() {
  write_field(config_.run, *config_.run.encode(static_cast<double>(config_.run_value)), "run");
}

void ModbusChamber::stop() {
  write_field(config_.run, *config_.run.encode(static_cast<double>(config_.stop_value)), "stop");
}

}  // namespace fogcal::bench
