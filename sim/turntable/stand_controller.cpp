#include "stand_controller.hpp"

#include <modbus/modbus.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "fogcal/model/units.hpp"

namespace fogcal::sim {

namespace reg = wire::stand::reg;
namespace st = wire::stand::status;
namespace ctl = wire::stand::control;
using wire::stand::FaultCode;
using wire::stand::Mode;

namespace {
using units::kArcsec;
using units::kDeg;
constexpr double kTwoPi = 2.0 * units::kPi;
constexpr int kIllegalFunction = MODBUS_EXCEPTION_ILLEGAL_FUNCTION;
constexpr int kIllegalAddress = MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
constexpr int kIllegalValue = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
constexpr int kDeviceFailure = MODBUS_EXCEPTION_SLAVE_OR_SERVER_FAILURE;
constexpr int kBusy = MODBUS_EXCEPTION_SLAVE_OR_SERVER_BUSY;
constexpr std::uint16_t u16(int v) { return static_cast<std::uint16_t>(v); }
constexpr std::uint16_t u16(FaultCode v) { return static_cast<std::uint16_t>(v); }
}  // namespace

StandController::StandController(World& world, const StandOptions& options)
    : world_(world), options_(options), rng_(options.seed ^ 0x5DEECE66Dull) {
  power_cycle(Clock::now());
}

void StandController::power_cycle(Clock::time_point now) {
  std::uniform_real_distribution<double> zero(-units::kPi, units::kPi);
  for (int a = 0; a < 3; ++a) {
    Axis& x = axes_[a];
    if (a < axis_count() && world_.moving(a)) world_.stop(a, 4.0 * max_accel(a));
    x = Axis{};
    x.offset = zero(rng_);  // an incremental encoder's zero is wherever it powered up
  }
  estop_ = false;
  watchdog_tripped_ = false;
  watchdog_ms_ = 0;
  start_ = last_kick_ = now;
}

float StandController::f32(const Axis& a, int offset) const {
  return wire::decode_f32({a.w[offset], a.w[offset + 1]}, options_.word_order);
}

double StandController::reported(int axis) const {
  const double cpr = options_.counts_per_rev;
  const double counts = std::round((world_.encoder(axis) - axes_[axis].offset) / kTwoPi * cpr);
  return counts / cpr * kTwoPi;
}

std::uint16_t StandController::status(int axis) const {
  const Axis& a = axes_.at(static_cast<std::size_t>(axis));
  std::uint16_t s = 0;
  if (a.enabled) s |= st::kEnabled;
  if (world_.moving(axis)) s |= st::kMoving;
  if (a.in_position) s |= st::kInPosition;
  if (a.homed) s |= st::kHomed;
  if (a.fault != 0) s |= st::kFault;
  if (estop_) s |= st::kEStop;
  if (a.at_min) s |= st::kSoftLimitMin;
  if (a.at_max) s |= st::kSoftLimitMax;
  if (a.rate_mode && a.enabled && std::abs(world_.velocity(axis) - f32(a, reg::kRateDemand) * kDeg) < 1e-9)
    s |= st::kRateStable;
  if (watchdog_tripped_) s |= st::kWatchdogTripped;
  if (a.homing) s |= st::kHoming;
  return s;
}

void StandController::fill(std::uint16_t* r) const {
  std::fill(r, r + kRegisterCount, std::uint16_t{0});
  const auto order = options_.word_order;
  auto put32 = [&](int at, wire::RegisterPair p) { r[at] = p[0]; r[at + 1] = p[1]; };
  auto putf = [&](int at, double v) { put32(at, wire::encode_f32(static_cast<float>(v), order)); };
  r[reg::kMagic] = wire::stand::kMagic;
  r[reg::kMapVersion] = wire::stand::kMapVersion;
  r[reg::kAxisCount] = u16(axis_count());
  r[reg::kWordOrder] = static_cast<std::uint16_t>(order);
  r[reg::kHeartbeat] = static_cast<std::uint16_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start_).count() / 100);
  r[reg::kWatchdogMs] = watchdog_ms_;
  r[reg::kGlobalStatus] = u16((estop_ ? wire::stand::global_status::kEStop : 0) |
                              (watchdog_tripped_ ? wire::stand::global_status::kWatchdogTripped : 0));
  put32(reg::kCountsPerRev, wire::encode_u32(options_.counts_per_rev, order));
  for (int a = 0; a < axis_count(); ++a) {
    const Axis& x = axes_[a];
    std::uint16_t* b = r + reg::axis_base(a);
    std::copy(x.w.begin(), x.w.end(), b);
    b[reg::kCommandAck] = x.ack;
    b[reg::kStatus] = status(a);
    b[reg::kFaultCode] = x.fault;
    const double pos = reported(a);
    putf(reg::axis_base(a) + reg::kActualPosition, pos / kDeg);
    putf(reg::axis_base(a) + reg::kActualVelocity, world_.velocity(a) / kDeg);
    const auto counts = static_cast<std::int64_t>(std::llround(pos / kTwoPi * options_.counts_per_rev));
    put32(reg::axis_base(a) + reg::kEncoderCounts,
          wire::encode_u32(static_cast<std::uint32_t>(static_cast<std::uint64_t>(counts)), order));
    putf(reg::axis_base(a) + reg::kSoftLimitMin, options_.limits[a].min_deg);
    putf(reg::axis_base(a) + reg::kSoftLimitMax, options_.limits[a].max_deg);
    putf(reg::axis_base(a) + reg::kMaxVelocity, max_rate(a) / kDeg);
    putf(reg::axis_base(a) + reg::kMaxAcceleration, max_accel(a) / kDeg);
    putf(reg::axis_base(a) + reg::kInPositionWindow, options_.limits[a].window_arcsec);
  }
}

int StandController::check_setpoints(int axis, const Axis& a) const {
  const auto& lim = options_.limits[axis];
  const float target = f32(a, reg::kTarget), vel = f32(a, reg::kVelocity), acc = f32(a, reg::kAcceleration),
              rate = f32(a, reg::kRateDemand);
  if (!std::isfinite(target) || target < lim.min_deg || target > lim.max_deg) return kIllegalValue;
  if (!std::isfinite(vel) || vel < 0.0f || vel > max_rate(axis) / kDeg * (1 + 1e-6)) return kIllegalValue;
  if (!std::isfinite(acc) || acc < 0.0f || acc > max_accel(axis) / kDeg * (1 + 1e-6)) return kIllegalValue;
  if (!std::isfinite(rate) || std::abs(rate) > max_rate(axis) / kDeg * (1 + 1e-6)) return kIllegalValue;
  if (a.w[reg::kMode] > static_cast<std::uint16_t>(Mode::Home)) return kIllegalValue;
  if ((a.w[reg::kControl] & ~ctl::kAll) != 0) return kIllegalValue;
  return 0;
}

int StandController::check_command(int axis, const Axis& a) const {
  const std::uint16_t c = a.w[reg::kControl];
  const bool fault_after = a.fault != 0 && !((c & ctl::kFaultReset) && a.fault != u16(FaultCode::EStop));
  if (!(c & ctl::kEnable)) return (c & ctl::kExecute) ? kDeviceFailure : 0;
  if (estop_ || fault_after) return kDeviceFailure;
  if (!(c & ctl::kExecute) || (c & (ctl::kStop | ctl::kQuickStop))) return 0;
  const auto mode = static_cast<Mode>(a.w[reg::kMode]);
  const bool moving = world_.moving(axis);
  switch (mode) {
    case Mode::Off: return 0;
    case Mode::Position:
      if (!a.homed) return kDeviceFailure;
      if (moving) return kBusy;
      return 0;
    case Mode::Rate:
      if (a.homing || a.position_move) return moving ? kBusy : 0;
      return 0;
    case Mode::Home:
      return moving ? kBusy : 0;
  }
  return kIllegalValue;
}

void StandController::quick_stop(int axis) {
  if (world_.moving(axis)) world_.stop(axis, 4.0 * max_accel(axis));
  Axis& a = axes_[axis];
  a.rate_mode = a.position_move = a.homing = false;
  a.in_position = false;
}

void StandController::apply_command(int axis, Axis& a) {
  const std::uint16_t c = a.w[reg::kControl];
  if ((c & ctl::kFaultReset) && a.fault != u16(FaultCode::EStop) && !estop_) {
    a.fault = 0;
    watchdog_tripped_ = false;
  }
  if (c & ctl::kQuickStop) {
    quick_stop(axis);
  } else if (c & ctl::kStop) {
    const double acc = f32(a, reg::kAcceleration) > 0.0f ? f32(a, reg::kAcceleration) * kDeg : max_accel(axis);
    if (world_.moving(axis)) world_.stop(axis, acc);
    a.rate_mode = a.position_move = a.homing = false;
  }
  if (!(c & ctl::kEnable)) {
    if (a.enabled) quick_stop(axis);
    a.enabled = false;
    return;
  }
  a.enabled = true;
  if (!(c & ctl::kExecute) || (c & (ctl::kStop | ctl::kQuickStop))) return;
  const double vel = f32(a, reg::kVelocity) > 0.0f ? f32(a, reg::kVelocity) * kDeg : max_rate(axis);
  const double acc = f32(a, reg::kAcceleration) > 0.0f ? f32(a, reg::kAcceleration) * kDeg : max_accel(axis);
  switch (static_cast<Mode>(a.w[reg::kMode])) {
    case Mode::Off: break;
    case Mode::Position: {
      a.target = f32(a, reg::kTarget) * kDeg;
      double world_target = a.target + a.offset;
      if (a.no_settle) {  // stuck off target: it never comes into the window
        world_target += 3.0 * options_.limits[axis].window_arcsec * kArcsec;
        a.no_settle = false;
      }
      world_.move_by(axis, world_target - world_.encoder(axis), vel, acc);
      a.position_move = true;
      a.rate_mode = false;
      a.in_position = false;
      a.settled_since = -1.0;
      a.profile_end = world_.time();  // refined in tick when the profile ends
      break;
    }
    case Mode::Rate:
      world_.run_at(axis, f32(a, reg::kRateDemand) * kDeg, acc);
      a.rate_mode = true;
      a.position_move = false;
      a.in_position = false;
      break;
    case Mode::Home:
      // The index mark is the World's zero; homing drives onto it and zeroes the encoder there.
      world_.move_by(axis, -world_.encoder(axis), vel, acc);
      a.homing = true;
      a.homed = false;
      a.rate_mode = a.position_move = false;
      a.in_position = false;
      break;
  }
}

int StandController::handle(const std::uint8_t* pdu, int length, Clock::time_point now) {
  if (length < 5) return kIllegalValue;
  const int function = pdu[0];
  const int address = (pdu[1] << 8) | pdu[2];
  auto readable = [&](int addr) {
    if (addr >= 0 && addr < reg::kGlobalEnd) return true;
    for (int a = 0; a < axis_count(); ++a)
      if (addr >= reg::axis_base(a) && addr < reg::axis_base(a) + reg::kAxisBlockSize) return true;
    return false;
  };
  if (function == 0x03) {
    const int count = (pdu[3] << 8) | pdu[4];
    if (count < 1 || count > 125) return kIllegalValue;
    for (int i = 0; i < count; ++i)
      if (!readable(address + i)) return kIllegalAddress;
    return 0;
  }
  std::map<int, std::uint16_t> writes;
  if (function == 0x06) {
    writes[address] = static_cast<std::uint16_t>((pdu[3] << 8) | pdu[4]);
  } else if (function == 0x10) {
    const int count = (pdu[3] << 8) | pdu[4];
    if (count < 1 || count > 123 || length < 6 + 2 * count || pdu[5] != 2 * count) return kIllegalValue;
    for (int i = 0; i < count; ++i)
      writes[address + i] = static_cast<std::uint16_t>((pdu[6 + 2 * i] << 8) | pdu[7 + 2 * i]);
  } else {
    return kIllegalFunction;
  }
  // Check addresses: writable, and 32-bit pairs whole.
  std::array<Axis, 3> next = axes_;
  std::array<bool, 3> touched{}, new_command{};
  std::optional<std::uint16_t> watchdog, global_command;
  for (const auto& [addr, value] : writes) {
    if (addr == reg::kWatchdogMs) { watchdog = value; continue; }
    if (addr == reg::kWatchdogKick) continue;
    if (addr == reg::kGlobalCommand) { global_command = value; continue; }
    bool ok = false;
    for (int a = 0; a < axis_count(); ++a) {
      const int off = addr - reg::axis_base(a);
      if (off < 0 || off >= reg::kWritableEnd) continue;
      if (off < reg::kMode && !writes.contains(addr ^ 1)) return kIllegalAddress;  // half a pair
      next[a].w[off] = value;
      touched[a] = true;
      ok = true;
    }
    if (!ok) return kIllegalAddress;
  }
  if (global_command && *global_command > static_cast<std::uint16_t>(wire::stand::GlobalCommand::EStopReset))
    return kIllegalValue;
  for (int a = 0; a < axis_count(); ++a) {
    if (!touched[a]) continue;
    if (int e = check_setpoints(a, next[a])) return e;
    new_command[a] = next[a].w[reg::kCommandSeq] != axes_[a].ack;
    if (new_command[a])
      if (int e = check_command(a, next[a])) return e;
  }
  // Accepted: apply.
  last_kick_ = now;
  if (watchdog) watchdog_ms_ = *watchdog;
  if (global_command == static_cast<std::uint16_t>(wire::stand::GlobalCommand::EStop)) estop();
  if (global_command == static_cast<std::uint16_t>(wire::stand::GlobalCommand::EStopReset)) {
    estop_ = false;
    for (int a = 0; a < axis_count(); ++a)
      if (axes_[a].fault == u16(FaultCode::EStop)) next[a].fault = axes_[a].fault = 0;
  }
  for (int a = 0; a < axis_count(); ++a) {
    if (!touched[a]) continue;
    axes_[a].w = next[a].w;
    if (new_command[a]) {
      apply_command(a, axes_[a]);
      axes_[a].ack = axes_[a].w[reg::kCommandSeq];
    }
  }
  return 0;
}

void StandController::estop() {
  estop_ = true;
  disable_all_with(u16(FaultCode::EStop));
}

void StandController::disable_all_with(std::uint16_t code) {
  for (int a = 0; a < axis_count(); ++a) {
    quick_stop(a);
    axes_[a].enabled = false;
    axes_[a].fault = code;
  }
}

void StandController::latch_fault(int axis, std::uint16_t code) {
  quick_stop(axis);
  axes_.at(static_cast<std::size_t>(axis)).enabled = false;
  axes_.at(static_cast<std::size_t>(axis)).fault = code;
}

void StandController::tick(Clock::time_point now) {
  if (watchdog_ms_ > 0 && !watchdog_tripped_ && now - last_kick_ > std::chrono::milliseconds(watchdog_ms_)) {
    watchdog_tripped_ = true;
    disable_all_with(u16(FaultCode::Watchdog));
  }
  const double t = world_.time();
  for (int a = 0; a < axis_count(); ++a) {
    Axis& x = axes_[a];
    const bool moving = world_.moving(a);
    const double pos = reported(a) / kDeg;
    const auto& lim = options_.limits[a];
    x.at_min = x.homed && pos <= lim.min_deg;
    x.at_max = x.homed && pos >= lim.max_deg;
    if (x.homing && !moving) {
      x.homing = false;
      x.homed = true;
      x.offset = 0.0;  // the encoder is zeroed on the index mark
    }
    if (x.rate_mode && moving && x.homed) {
      const double v = world_.velocity(a);
      if ((v < 0.0 && pos <= lim.min_deg) || (v > 0.0 && pos >= lim.max_deg)) {
        latch_fault(a, u16(FaultCode::SoftLimit));
      }
    }
    if (x.position_move) {
      if (moving) {
        x.profile_end = t;
        continue;
      }
      const bool inside = std::abs(reported(a) - x.target) <= lim.window_arcsec * kArcsec;
      if (inside) {
        if (x.settled_since < 0.0) x.settled_since = t;
        if (t - x.settled_since >= options_.settle_time - 1e-9) {
          x.in_position = true;
          x.position_move = false;
        }
      } else {
        x.settled_since = -1.0;
        if (t - x.profile_end > options_.settle_timeout) {
          x.position_move = false;
          latch_fault(a, u16(FaultCode::SettleTimeout));
        }
      }
    }
  }
}

}  // namespace fogcal::sim
