#include "fogcal/bench/modbus_turntable.hpp"

#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <exception>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "fogcal/model/units.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"
#include "modbus_turntable_detail.hpp"

namespace fogcal::bench {

namespace {

namespace reg = wire::stand::reg;
namespace st = wire::stand::status;
namespace ctl = wire::stand::control;
using Mode = wire::stand::Mode;
using units::kDeg;
using detail::fmt;

const char* kAxisNames[3] = {"azimuth", "inclination", "toolface"};

}  // namespace

TurntableConfig ModbusTurntable::checked(TurntableConfig config) {
  if (config.axes != 1 && config.axes != 3)
    throw std::invalid_argument("turntable '" + config.name + "': axes must be 1 or 3");
  return config;
}

ModbusTurntable::ModbusTurntable(TurntableConfig config)
    : config_(checked(std::move(config))),
      link_(link_settings(config_, LinkRole::Stand), "stand '" + config_.name + "' (" + describe() + ")", counters_,
            [](ModbusLink::Failure why, const std::string& message) {
              throw TurntableError(why == ModbusLink::Failure::Timeout ? TurntableError::Kind::Timeout
                                                                       : TurntableError::Kind::ConnectionLost,
                                   message);
            },
            [this] { establish(true); }) {
  if (config_.map) limitations_ = limitations_of(*config_.map);
}

std::string ModbusTurntable::describe() const {
  return "modbus " + config_.uri + " unit " + std::to_string(config_.unit_id) +
         (config_.map ? " map '" + config_.map->name + "'" : "");
}

std::string ModbusTurntable::stand() const { return link_.device(); }

std::string ModbusTurntable::on_axis(int axis, const std::string& what) const {
  return (axis >= 0 ? axis_name(axis) + ": " : "") + what;
}

std::string ModbusTurntable::axis_name(int axis) const {
  return "axis " + std::to_string(axis) + " (" + kAxisNames[axis] + ")";
}

void ModbusTurntable::check_axis(int axis, const char* what) const {
  if (axis < 0 || axis >= config_.axes)
    throw TurntableError(TurntableError::Kind::Refused, stand() + ": " + what + ": no axis " + std::to_string(axis) +
                                                            " on a " + std::to_string(config_.axes) + "-axis stand");
}

float ModbusTurntable::to_reg_angle(double rad) const {
  return static_cast<float>(rad / kDeg * config_.units_per_deg);
}
double ModbusTurntable::from_reg_angle(float value) const {
  return static_cast<double>(value) / config_.units_per_deg * kDeg;
}

void ModbusTurntable::connect() {
  link_.close();
  establish(link_.ever_connected());
}

void ModbusTurntable::disconnect() { link_.close(); }

void ModbusTurntable::establish(bool reconnect) {
  const bool first = !link_.ever_connected();
  // Found not homed at a reconnect: connected all the same (the caller re-homes), then thrown.
  std::exception_ptr not_homed;
  link_.establish(reconnect, "reading its identity", [&] {
    try {
      read_identity_and_axes(reconnect);
    } catch (const TurntableError& e) {
      if (e.kind() != TurntableError::Kind::NotHomed) throw;
      not_homed = std::current_exception();
    }
  });
  if (first)
    for (const std::string& l : limitations_)
      link_.event(stand() + ": map '" + config_.map->name + "' (" + config_.map->source + "): " + l);
  if (not_homed) std::rethrow_exception(not_homed);
}

void ModbusTurntable::set_limits(int axis, const AxisLimits& lim, const char* what) {
  if (!std::isfinite(lim.min) || !std::isfinite(lim.max) || !(lim.min < lim.max) || !std::isfinite(lim.max_rate) ||
      !(lim.max_rate > 0.0) || !std::isfinite(lim.max_accel) || !(lim.max_accel > 0.0))
    throw TurntableError(TurntableError::Kind::BadValue,
                         stand() + ": " + axis_name(axis) + ": " + what + " are not usable (soft limits " +
                             fmt(lim.min / kDeg) + "…" + fmt(lim.max / kDeg) + "°, max rate " + fmt(lim.max_rate / kDeg) +
                             "°/s, max accel " + fmt(lim.max_accel / kDeg) + "°/s²)");
  limits_[static_cast<std::size_t>(axis)] = lim;
}

void ModbusTurntable::note_homed(int axis, bool homed, bool reconnect, std::vector<int>& lost) {
  const auto a = static_cast<std::size_t>(axis);
  if (reconnect && homed_[a] && !homed) lost.push_back(axis);
  homed_[a] = homed;
}

void ModbusTurntable::check_homing_kept(const std::vector<int>& lost) const {
  if (lost.empty()) return;
  std::string which;
  for (int a : lost) which += (which.empty() ? "" : ", ") + axis_name(a);
  throw TurntableError(TurntableError::Kind::NotHomed, stand() + ": after reconnecting, " + which +
                                                           " is no longer homed (the controller restarted?): home it before moving");
}

void ModbusTurntable::read_identity_and_axes(bool reconnect) {
  if (config_.map) return mapped_bring_up(reconnect);
  using Kind = TurntableError::Kind;
  modbus_t* const ctx = link_.context();
  auto raw_read = [&](int addr, int count, std::uint16_t* out, const std::string& what) {
    link_.bring_up_request([&] { return modbus_read_registers(ctx, addr, count, out) == count ? count : -1; }, [&](int err) {
      // Say what was read and, for an address refused, which one: the first the stand refuses alone.
      std::string refused;
      if (err == EMBXILADD && count > 1)
        for (int a = addr; a < addr + count; ++a) {
          std::uint16_t one = 0;
          ++counters_.requests;
          if (modbus_read_registers(ctx, a, 1, &one) == 1) continue;
          if (errno == EMBXILADD) refused = ", the stand refused address " + std::to_string(a);
          break;
        }
      throw TurntableError(Kind::Protocol, stand() + ": not the configured stand: " + what + " at " +
                                               std::to_string(addr) + ": read " + std::to_string(count) +
                                               " registers" + refused + " (" + modbus_exception_name(err) + ")");
    });
  };
  std::uint16_t g[reg::kGlobalEnd];
  raw_read(config_.global_base, reg::kGlobalEnd, g, "the global block");
  if (g[reg::kMagic] != wire::stand::kMagic) {
    std::ostringstream m;
    m << stand() << ": not the configured stand: magic 0x" << std::hex << g[reg::kMagic] << ", expected 0xf0ca";
    throw TurntableError(Kind::Protocol, m.str());
  }
  if (g[reg::kMapVersion] != wire::stand::kMapVersion)
    throw TurntableError(Kind::Protocol, stand() + ": register map version " + std::to_string(g[reg::kMapVersion]) +
                                             ", this fogcal speaks version 1");
  if (g[reg::kAxisCount] != config_.axes)
    throw TurntableError(Kind::Protocol, stand() + ": the stand has " + std::to_string(g[reg::kAxisCount]) +
                                             " axes, the bench file says " + std::to_string(config_.axes));
  if (g[reg::kWordOrder] != static_cast<std::uint16_t>(config_.word_order)) {
    const std::string found = g[reg::kWordOrder] <= 3 ? wire::to_string(static_cast<wire::WordOrder>(g[reg::kWordOrder]))
                                                      : std::to_string(g[reg::kWordOrder]);
    throw TurntableError(Kind::Protocol, stand() + ": the stand's word order is " + found +
                                             ", the bench file says " + wire::to_string(config_.word_order));
  }
  counts_per_rev_ = wire::decode_u32(wire::pair_at(g + reg::kCountsPerRev), config_.word_order);
  if (config_.watchdog_ms > 0)
    link_.bring_up_request(
        [&] { return modbus_write_register(ctx, config_.global_base + reg::kWatchdogMs, config_.watchdog_ms) == 1 ? 1 : -1; },
        [&](int err) {
          throw TurntableError(Kind::Refused, stand() + ": setting the watchdog to " +
                                                  std::to_string(config_.watchdog_ms) + " ms: " + modbus_exception_name(err));
        });
  std::vector<int> lost;
  for (int a = 0; a < config_.axes; ++a) {
    std::uint16_t r[reg::kAxisBlockSize];
    raw_read(config_.axis_base[a], reg::kAxisBlockSize, r, axis_name(a) + " block");
    auto f32 = [&](int off) { return wire::decode_f32(wire::pair_at(r + off), config_.word_order); };
    AxisLimits lim;
    lim.min = from_reg_angle(f32(reg::kSoftLimitMin));
    lim.max = from_reg_angle(f32(reg::kSoftLimitMax));
    lim.max_rate = from_reg_angle(f32(reg::kMaxVelocity));
    lim.max_accel = from_reg_angle(f32(reg::kMaxAcceleration));
    set_limits(a, lim, "limits read");
    const AxisState s = decode_axis(a, r + reg::kCommandAck, true);
    ack_[a] = r[reg::kCommandAck];
    note_homed(a, s.homed, reconnect, lost);
    Setpoints sp;
    sp.target = to_reg_angle(std::clamp(s.position, lim.min, lim.max));
    sp.mode = r[reg::kMode] <= static_cast<std::uint16_t>(Mode::Home) ? r[reg::kMode] : 0;
    setpoints_[a] = sp;
  }
  check_homing_kept(lost);
}

void ModbusTurntable::check_plausible(int axis, const AxisState& s, double pos, double vel) const {
  // `pos` and `vel` as read (register units), for the message.
  const AxisLimits& lim = limits_[axis];
  // Past a soft limit by more than the stopping distance at full speed is not a position. Before
  // homing the encoder zero is arbitrary, so only finiteness is checked then.
  const double margin = lim.max_rate * lim.max_rate / (2.0 * lim.max_accel) + 1.0 * kDeg;
  const bool beyond = s.homed && (s.position < lim.min - margin || s.position > lim.max + margin);
  if (!std::isfinite(pos) || beyond)
    throw TurntableError(TurntableError::Kind::BadValue,
                         stand() + ": " + axis_name(axis) + ": actual position read " + fmt(pos) +
                             " is not finite or beyond the soft limits " + fmt(lim.min / kDeg) + "…" +
                             fmt(lim.max / kDeg) + "°");
  if (!std::isfinite(vel) || std::abs(s.velocity) > 1.5 * lim.max_rate + 0.1 * kDeg)
    throw TurntableError(TurntableError::Kind::BadValue,
                         stand() + ": " + axis_name(axis) + ": actual velocity read " + fmt(vel) +
                             " is not finite or beyond the axis maximum " + fmt(lim.max_rate / kDeg) + "°/s");
}

AxisState ModbusTurntable::decode_axis(int axis, const std::uint16_t* r, bool check_values) {
  // r points at +11: ack, status, fault, position (2), velocity (2), encoder (2).
  AxisState s;
  const std::uint16_t status = r[1];
  s.enabled = status & st::kEnabled;
  s.moving = status & st::kMoving;
  s.in_position = status & st::kInPosition;
  s.homed = status & st::kHomed;
  s.homing = status & st::kHoming;
  s.fault = status & st::kFault;
  s.estop = status & st::kEStop;
  s.rate_stable = status & st::kRateStable;
  s.watchdog_tripped = status & st::kWatchdogTripped;
  s.fault_code = r[2];
  const float pos = wire::decode_f32(wire::pair_at(r + 3), config_.word_order);
  const float vel = wire::decode_f32(wire::pair_at(r + 5), config_.word_order);
  s.position = from_reg_angle(pos);
  s.velocity = from_reg_angle(vel);
  s.encoder_counts = wire::decode_i32(wire::pair_at(r + 7), config_.word_order);
  if (check_values) check_plausible(axis, s, pos, vel);
  return s;
}

int ModbusTurntable::transact(int axis, const std::string& what, const std::function<int()>& request) {
  return link_.transact(on_axis(axis, what), request, [&](int err) { throw_exception(axis, what, err); });
}

void ModbusTurntable::throw_exception(int axis, const std::string& what, int err) {
  using Kind = TurntableError::Kind;
  const std::string where = stand() + ": " + on_axis(axis, what) + ": refused: " + modbus_exception_name(err);
  if (err == EMBXSFAIL && axis >= 0 && config_.map) {
    std::optional<AxisState> s;
    try {
      s = mapped_axis(axis, mapped_axis_snapshot(axis, true), false);
    } catch (const LinkFailure&) {
    } catch (const TurntableError&) {  // the state cannot be read: the refusal alone is said
    }
    if (s) {
      homed_[axis] = s->homed;
      if (s->estop) throw TurntableError(Kind::Fault, where + "; the e-stop is latched");
      if (s->fault) throw TurntableError(Kind::Fault, where + "; a fault is latched (code " + std::to_string(s->fault_code) + ")");
      if (!s->homed && what.rfind("move", 0) == 0) throw TurntableError(Kind::NotHomed, where + "; the axis is not homed");
      if (!s->enabled) throw TurntableError(Kind::Refused, where + "; the axis is not enabled");
    }
  } else if (err == EMBXSFAIL && axis >= 0) {
    // Say why, from the axis' status, so the sequencer can act: reset, re-home or abort.
    std::uint16_t r[3];
    ++counters_.requests;
    if (modbus_read_registers(link_.context(), config_.axis_base[axis] + reg::kCommandAck, 3, r) == 3) {
      homed_[axis] = r[1] & st::kHomed;
      if (r[1] & st::kEStop) throw TurntableError(Kind::Fault, where + "; the e-stop is latched");
      if (r[1] & st::kFault)
        throw TurntableError(Kind::Fault, where + "; fault code " + std::to_string(r[2]) + " (" +
                                            wire::stand::fault_code_name(r[2]) + ") is latched");
      if (!(r[1] & st::kHomed) && what.rfind("move", 0) == 0)
        throw TurntableError(Kind::NotHomed, where + "; the axis is not homed");
      if (!(r[1] & st::kEnabled)) throw TurntableError(Kind::Refused, where + "; the axis is not enabled");
    }
  }
  throw TurntableError(Kind::Refused, where);
}

void ModbusTurntable::read_regs(int addr, int count, std::uint16_t* out, int axis, const std::string& what) {
  transact(axis, what, [&] { return modbus_read_registers(link_.context(), addr, count, out) == count ? count : -1; });
}

void ModbusTurntable::write_reg(int addr, std::uint16_t value, int axis, const std::string& what) {
  transact(axis, what, [&] { return modbus_write_register(link_.context(), addr, value) == 1 ? 1 : -1; });
}

void ModbusTurntable::sequenced_write(int axis, const std::string& what, std::uint16_t before,
                                      const std::function<int()>& send, const std::function<std::uint16_t()>& read_ack) {
  using Kind = TurntableError::Kind;
  const auto seq = static_cast<std::uint16_t>(before + 1);
  using Failure = ModbusLink::Failure;
  const int retries = link_.settings().retries;
  int err = 0;
  Failure last = Failure::Timeout;
  bool accepted = false;
  for (int attempt = 0; attempt <= retries && !accepted; ++attempt) {
    if (attempt > 0) ++counters_.retries;
    if (!link_.connected()) establish(true);  // NotHomed etc. abort the command: the stand changed
    ++counters_.requests;
    if (send() >= 0) {
      accepted = true;
      break;
    }
    err = errno;
    last = link_.classify(err);
    if (last == Failure::Exception) throw_exception(axis, what, err);
    link_.recover(last);
    link_.report_failure(on_axis(axis, what), last, err, attempt);
    // Was it accepted before the reply was lost? The echo says; the same number again is a no-op.
    const std::uint16_t ack = read_ack();
    if (ack == seq) {
      accepted = true;
      break;
    }
    if (ack != before)
      throw TurntableError(Kind::ConnectionLost, stand() + ": " + axis_name(axis) + ": " + what +
                                                     ": the acknowledge changed from " + std::to_string(before) +
                                                     " to " + std::to_string(ack) +
                                                     " while reconnecting (the controller restarted or another "
                                                     "client commands it); read the state again");
  }
  if (!accepted)
    throw TurntableError(last == Failure::Timeout ? Kind::Timeout : Kind::ConnectionLost,
                         stand() + ": " + axis_name(axis) + ": " + what + ": not acknowledged after " +
                             std::to_string(retries + 1) + " attempts (" + modbus_strerror(err) + ")");
  // Confirm by the echo.
  if (const std::uint16_t ack = read_ack(); ack != seq)
    throw TurntableError(Kind::Protocol, stand() + ": " + axis_name(axis) + ": " + what + ": the stand replied but " +
                                             "acknowledges " + std::to_string(ack) + ", not " + std::to_string(seq));
}

void ModbusTurntable::command(int axis, const Setpoints& sp, std::uint16_t control, const std::string& what) {
  if (!link_.connected()) establish(true);
  const int base = config_.axis_base[axis];
  const std::uint16_t before = ack_[axis];
  const std::uint16_t seq = static_cast<std::uint16_t>(before + 1);
  std::uint16_t w[reg::kWritableEnd];
  auto put = [&](int at, float v) {
    const auto p = wire::encode_f32(v, config_.word_order);
    w[at] = p[0];
    w[at + 1] = p[1];
  };
  put(reg::kTarget, sp.target);
  put(reg::kVelocity, sp.velocity);
  put(reg::kAcceleration, sp.accel);
  put(reg::kRateDemand, sp.rate);
  w[reg::kMode] = sp.mode;
  w[reg::kControl] = control;
  w[reg::kCommandSeq] = seq;

  sequenced_write(
      axis, what, before,
      [&] { return modbus_write_registers(link_.context(), base, reg::kWritableEnd, w) == reg::kWritableEnd ? 1 : -1; },
      [&] {
        std::uint16_t ack = 0;
        read_regs(base + reg::kCommandAck, 1, &ack, axis, what + " (reading the acknowledge)");
        return ack;
      });
  ack_[axis] = seq;
  setpoints_[axis] = sp;
  ++counters_.commands;
}

TurntableState ModbusTurntable::read_state() {
  if (!link_.connected()) establish(true);
  if (config_.map) return mapped_read_state();
  TurntableState out;
  out.counts_per_rev = counts_per_rev_;
  std::uint16_t g = 0;
  read_regs(config_.global_base + reg::kGlobalStatus, 1, &g, -1, "reading the global status");
  out.estop = g & wire::stand::global_status::kEStop;
  out.watchdog_tripped = g & wire::stand::global_status::kWatchdogTripped;
  for (int a = 0; a < config_.axes; ++a) {
    std::uint16_t r[9];
    read_regs(config_.axis_base[a] + reg::kCommandAck, 9, r, a, "reading the state");
    out.axes.push_back(decode_axis(a, r, true));
    homed_[a] = out.axes.back().homed;
  }
  return out;
}

void ModbusTurntable::enable(int axis) {
  check_axis(axis, "enable");
  if (config_.map) {
    if (config_.map->axis.enable.present) mapped_command(axis, config_.map->axis.enable, "enable", 0, 0, 0, false);
    return;  // a map without an enable command: the drive is always enabled
  }
  command(axis, setpoints_[axis], ctl::kEnable, "enable");
}

void ModbusTurntable::home(int axis) {
  check_axis(axis, "home");
  if (config_.map) {
    if (config_.map->axis.home.present) return mapped_command(axis, config_.map->axis.home, "home", 0, 0, 0, true);
    if (config_.map->axis.homed)
      throw TurntableError(TurntableError::Kind::Refused,
                           stand() + ": " + axis_name(axis) + ": home: the map has no home command; home the axis at the stand");
    return;  // no homed bit: absolute encoders, always homed
  }
  Setpoints sp = setpoints_[axis];
  sp.mode = static_cast<std::uint16_t>(Mode::Home);
  command(axis, sp, ctl::kEnable | ctl::kExecute, "home");
}

void ModbusTurntable::move_to(int axis, double target, double rate, double accel) {
  check_axis(axis, "move");
  const std::string what = "move to " + fmt(target / kDeg) + "°";
  if (!std::isfinite(target) || !std::isfinite(rate) || rate < 0.0 || !std::isfinite(accel) || accel < 0.0)
    throw TurntableError(TurntableError::Kind::Refused, stand() + ": " + axis_name(axis) + ": " + what + " at " +
                                                            fmt(rate / kDeg) + "°/s, " + fmt(accel / kDeg) +
                                                            "°/s²: not a finite target and non-negative rate and "
                                                            "acceleration");
  const AxisTravel& travel = config_.travel[axis];
  if (target < travel.min || target > travel.max)
    throw TurntableError(TurntableError::Kind::Refused, stand() + ": " + axis_name(axis) + ": " + what +
                                                            ": outside the bench file's travel " +
                                                            fmt(travel.min / kDeg) + "…" + fmt(travel.max / kDeg) + "°");
  if (config_.map) return mapped_command(axis, config_.map->axis.move, what, target, rate, accel, true);
  Setpoints sp;
  sp.target = to_reg_angle(target);
  sp.velocity = to_reg_angle(rate);
  sp.accel = to_reg_angle(accel);
  sp.rate = 0.0f;
  sp.mode = static_cast<std::uint16_t>(Mode::Position);
  command(axis, sp, ctl::kEnable | ctl::kExecute, what);
}

void ModbusTurntable::run_at(int axis, double rate, double accel) {
  check_axis(axis, "turn");
  const std::string what = "turn at " + fmt(rate / kDeg) + "°/s";
  if (!std::isfinite(rate) || !std::isfinite(accel) || accel < 0.0)
    throw TurntableError(TurntableError::Kind::Refused,
                         stand() + ": " + axis_name(axis) + ": " + what + ": not a finite rate and acceleration");
  if (config_.map) {
    if (!config_.map->axis.rate.present)
      throw TurntableError(TurntableError::Kind::Refused, stand() + ": " + axis_name(axis) + ": " + what +
                                                              ": the map has no rate mode (turns are position moves)");
    return mapped_command(axis, config_.map->axis.rate, what, 0.0, rate, accel, true);
  }
  Setpoints sp = setpoints_[axis];
  sp.rate = to_reg_angle(rate);
  sp.accel = to_reg_angle(accel);
  sp.velocity = 0.0f;
  sp.mode = static_cast<std::uint16_t>(Mode::Rate);
  command(axis, sp, ctl::kEnable | ctl::kExecute, what);
}

void ModbusTurntable::stop(int axis) {
  check_axis(axis, "stop");
  if (config_.map) return mapped_command(axis, config_.map->axis.stop, "stop", 0, 0, 0, false);
  try {
    command(axis, setpoints_[axis], ctl::kEnable | ctl::kStop, "stop");
  } catch (const TurntableError& e) {
    if (e.kind() != TurntableError::Kind::Fault) throw;
    // A faulted or e-stopped axis is already quick-stopped and disabled: stop without enable.
    command(axis, setpoints_[axis], ctl::kStop, "stop");
  }
}

void ModbusTurntable::quick_stop_all() noexcept {
  // On the way to Held: fail fast. One attempt per request and per connect, and give up on the
  // first link failure (the stand's own watchdog is the backstop then).
  ModbusLinkSettings& link = link_.settings();
  const int retries = link.retries, attempts = link.reconnect_attempts;
  link.retries = 0;
  link.reconnect_attempts = 1;
  for (int a = 0; a < config_.axes; ++a) {
    if (config_.map) {
      const auto& x = config_.map->axis;
      try {
        mapped_command(a, x.quick_stop.present ? x.quick_stop : x.stop, "quick stop", 0, 0, 0, false);
        continue;
      } catch (const TurntableError& e) {
        if (e.kind() == TurntableError::Kind::Timeout || e.kind() == TurntableError::Kind::ConnectionLost) break;
        continue;
      } catch (...) {
        continue;
      }
    }
    try {
      command(a, setpoints_[a], ctl::kEnable | ctl::kQuickStop, "quick stop");
    } catch (const TurntableError& e) {
      if (e.kind() == TurntableError::Kind::Timeout || e.kind() == TurntableError::Kind::ConnectionLost) break;
      try {  // refused with ENABLE (faulted, e-stopped): quick stop without it
        command(a, setpoints_[a], ctl::kQuickStop, "quick stop");
      } catch (...) {
      }
    } catch (...) {
    }
  }
  link.retries = retries;
  link.reconnect_attempts = attempts;
}

void ModbusTurntable::reset_fault(int axis) {
  check_axis(axis, "reset fault");
  if (config_.map) {
    if (!config_.map->axis.fault_reset.present)
      throw TurntableError(TurntableError::Kind::Refused, stand() + ": " + axis_name(axis) +
                                                              ": fault reset: the map has none; reset the fault at the stand");
    return mapped_command(axis, config_.map->axis.fault_reset, "fault reset", 0, 0, 0, false);
  }
  command(axis, setpoints_[axis], ctl::kFaultReset, "fault reset");
}

void ModbusTurntable::kick_watchdog() {
  static_assert(reg::kWatchdogKick == 6);
  if (config_.map) {
    if (config_.map->watchdog_kick) mapped_write({*config_.map->watchdog_kick}, -1, "feeding the watchdog");
    return;
  }
  write_reg(config_.global_base + reg::kWatchdogKick, static_cast<std::uint16_t>(counters_.requests), -1,
            "feeding the watchdog");
}

void ModbusTurntable::estop() {
  if (config_.map) {
    if (!config_.map->estop_command.present)
      throw TurntableError(TurntableError::Kind::Refused, stand() + ": e-stop: the map has no e-stop command");
    return mapped_command(-1, config_.map->estop_command, "e-stop", 0, 0, 0, false);
  }
  write_reg(config_.global_base + reg::kGlobalCommand, static_cast<std::uint16_t>(wire::stand::GlobalCommand::EStop),
            -1, "e-stop");
}

void ModbusTurntable::release_estop() {
  if (config_.map) {
    if (config_.map->estop_reset.present) mapped_command(-1, config_.map->estop_reset, "e-stop reset", 0, 0, 0, false);
    return;  // no e-stop reset in the map: it resets by hand
  }
  write_reg(config_.global_base + reg::kGlobalCommand,
            static_cast<std::uint16_t>(wire::stand::GlobalCommand::EStopReset), -1, "e-stop reset");
}

}  // namespace fogcal::bench
