#include "fogcal/bench/modbus_chamber.hpp"

#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <sstream>

namespace fogcal::bench {

namespace {

using Kind = ChamberError::Kind;

/// The temperatures a chamber's air can have (a reading outside is a wrong map or a broken sensor).
constexpr double kLowestDegc = -150.0, kHighestDegc = 400.0;

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

std::string name_of(const ChamberConfig& c) {
  return "chamber '" + c.name + "' (modbus " + c.uri + " unit " + std::to_string(c.unit_id) + ")";
}

}  // namespace

ModbusChamber::ModbusChamber(ChamberConfig config)
    : config_(std::move(config)),
      limits_{config_.min_set_point_degc, config_.max_set_point_degc, config_.max_ramp_degc_per_min},
      link_(link_settings(config_, LinkRole::Chamber), name_of(config_), counters_,
            [](ModbusLink::Failure why, const std::string& message) {
              throw ChamberError(why == ModbusLink::Failure::Timeout ? Kind::Timeout : Kind::ConnectionLost, message);
            },
            [this] { establish(true); }) {}

std::string ModbusChamber::describe() const { return "modbus " + config_.uri + " unit " + std::to_string(config_.unit_id); }

std::string ModbusChamber::chamber() const { return link_.device(); }

void ModbusChamber::connect() {
  link_.close();
  establish(link_.ever_connected());
  if (config_.ramp) {
    const auto regs = config_.ramp->encode(config_.max_ramp_degc_per_min);  // checked by the bench file
    write_field(*config_.ramp, *regs, "setting the ramp to " + fmt(config_.max_ramp_degc_per_min) + " °C/min");
  }
}

void ModbusChamber::disconnect() { link_.close(); }

int ModbusChamber::request_read(const wire::RegisterField& f, std::uint16_t* regs) {
  const int rc = f.table == wire::RegisterTable::Input ? modbus_read_input_registers(link_.context(), f.address, f.width(), regs)
                                                       : modbus_read_registers(link_.context(), f.address, f.width(), regs);
  return rc == f.width() ? rc : -1;
}

void ModbusChamber::establish(bool reconnect) {
  // A chamber that accepts the connection but does not answer is not connected: read it once.
  const wire::RegisterField& f = config_.air_temperature;
  link_.establish(reconnect, "reading the air temperature", [&] {
    std::uint16_t r[2];
    link_.bring_up_request([&] { return request_read(f, r); }, [&](int err) {
      throw ChamberError(Kind::Refused, chamber() + ": reading the air temperature at " + f.describe() + ": " +
                                            modbus_exception_name(err) + " (is the bench file's [chamber] map this chamber's?)");
    });
  });
}

void ModbusChamber::transact(const std::string& what, const std::function<int()>& request) {
  link_.transact(what, request, [&](int err) {
    throw ChamberError(Kind::Refused, chamber() + ": " + what + ": refused: " + modbus_exception_name(err));
  });
}

std::vector<std::uint16_t> ModbusChamber::read_field(const wire::RegisterField& f, const std::string& what) {
  std::vector<std::uint16_t> r(static_cast<std::size_t>(f.width()));
  transact(what + " at " + f.describe(), [&] { return request_read(f, r.data()); });
  return r;
}

void ModbusChamber::write_field(const wire::RegisterField& f, const std::vector<std::uint16_t>& regs, const std::string& what) {
  transact(what + " at " + f.describe(), [&] {
    if (regs.size() == 1) return modbus_write_register(link_.context(), f.address, regs[0]) == 1 ? 1 : -1;
    const int n = static_cast<int>(regs.size());
    return modbus_write_registers(link_.context(), f.address, n, regs.data()) == n ? n : -1;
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
  if (!link_.connected()) establish(true);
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
