#pragma once
// A thermal chamber over Modbus TCP or RTU (libmodbus), on the register layout the bench file's
// [chamber] describes (docs/bench-file.md). The stand's reliability rules (docs/reliability.md,
// docs/turntable-driver.md), on the same ModbusLink as the stand: a response timeout on every
// request; after a timeout a flush (RTU) or a reconnect (TCP) before the next request; after a
// lost link modbus_close + modbus_connect with bounded, doubling backoff; nothing written from an
// invalid value (a set point outside the bench's limits, or one that does not fit its register,
// is refused before any request); every value read checked (a temperature that is not finite or
// not one a chamber can have is BadValue); a set point written is read back where the map can.
//
// Not thread-safe: one ModbusChamber (one libmodbus context) per thread.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_link.hpp"
#include "fogcal/bench/thermal_chamber.hpp"

namespace fogcal::bench {

class ModbusChamber final : public ThermalChamber {
 public:
  /// `config.uri` as for the stand (bench::parse_link_uri). Throws InputError naming the URI and
  /// the field. Does not connect: call connect().
  explicit ModbusChamber(ChamberConfig config);
  ~ModbusChamber() override = default;
  ModbusChamber(const ModbusChamber&) = delete;
  ModbusChamber& operator=(const ModbusChamber&) = delete;

  std::string describe() const override;
  void connect() override;
  void disconnect() override;
  const ChamberLimits& limits() const override { return limits_; }
  ChamberState read_state() override;
  void set_set_point(double degc) override;
  void run() override;
  void stop() override;

  struct Counters : ModbusLinkCounters {
    std::uint64_t writes = 0;
  };
  const Counters& counters() const { return counters_; }
  /// One line for each timeout, retry, failed connect and reconnect (for the run's log).
  using EventSink = ModbusLink::EventSink;
  void set_event_sink(EventSink sink) { link_.set_event_sink(std::move(sink)); }
  const ChamberConfig& config() const { return config_; }

 private:
  std::string chamber() const;
  void establish(bool reconnect);
  /// Runs `request` (libmodbus' rc, < 0 on error) on the link. Throws ChamberError.
  void transact(const std::string& what, const std::function<int()>& request);
  /// Reads `f` once (`regs`: f.width() of them); returns libmodbus' rc, or -1 when fewer came.
  int request_read(const wire::RegisterField& f, std::uint16_t* regs);
  std::vector<std::uint16_t> read_field(const wire::RegisterField& f, const std::string& what);
  void write_field(const wire::RegisterField& f, const std::vector<std::uint16_t>& regs, const std::string& what);
  double temperature(const wire::RegisterField& f, const std::string& what);
  ChamberState read_values();

  ChamberConfig config_;
  ChamberLimits limits_;
  Counters counters_;
  ModbusLink link_;
};

}  // namespace fogcal::bench
