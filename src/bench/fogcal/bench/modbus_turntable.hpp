#pragma once
// The stand over Modbus TCP or RTU (libmodbus), on fogcal's register map v1 (docs/turntable-
// modbus.md) or on a map the bench file describes (TurntableConfig::map, docs/turntable-maps.md;
// modbus_turntable_mapped.cpp), over the same link handling.
// Robust the way field hardware needs (docs/turntable-driver.md), on the Modbus client the
// chamber's driver uses too (bench::ModbusLink): a response timeout on every request; after a timeout a flush (RTU) or reconnect (TCP) before the next request; after a
// lost link modbus_close + modbus_connect with bounded, doubling backoff; after any reconnect
// the identity, homed state, position and faults are read again before anything moves; every
// command is one FC16 write with a new sequence number, confirmed by the stand's echo, and a
// retry repeats the same number so it can never start a move twice. A described map without a
// sequence number has its starts confirmed by reading back, never repeated; what such a map
// cannot guarantee goes to the event sink at the first connect (limitations()).
//
// Not thread-safe: one ModbusTurntable (one libmodbus context) per thread.

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <vector>
#include <string>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_link.hpp"
#include "fogcal/bench/turntable.hpp"

namespace fogcal::bench {

/// Counters since construction, for logs and tests.
struct ModbusCounters : ModbusLinkCounters {
  std::uint64_t commands = 0;     // commands confirmed by their sequence echo
};

class ModbusTurntable final : public Turntable {
 public:
  /// `config.uri` is `tcp://HOST:PORT` or `rtu:///dev/DEVICE?baud=115200&parity=N&data=8&stop=1`
  /// (bench::parse_link_uri). Throws InputError naming the URI and the field. Does not connect:
  /// call connect().
  explicit ModbusTurntable(TurntableConfig config);
  ~ModbusTurntable() override = default;
  ModbusTurntable(const ModbusTurntable&) = delete;
  ModbusTurntable& operator=(const ModbusTurntable&) = delete;

  std::string describe() const override;
  void connect() override;
  void disconnect() override;
  int axis_count() const override { return config_.axes; }

  TurntableState read_state() override;
  void enable(int axis) override;
  void home(int axis) override;
  void move_to(int axis, double target, double rate = 0.0, double accel = 0.0) override;
  void run_at(int axis, double rate, double accel = 0.0) override;
  void stop(int axis) override;
  void quick_stop_all() noexcept override;
  void reset_fault(int axis) override;
  void kick_watchdog() override;

  /// Presses the e-stop over Modbus (global command 1) / releases it (global command 2; each
  /// axis then needs reset_fault and enable).
  void estop();
  void release_estop() override;

  /// The stand's limits of `axis` as read at connect (rad, rad/s, rad/s²).
  struct AxisLimits {
    double min = 0.0, max = 0.0, max_rate = 0.0, max_accel = 0.0;
  };
  const AxisLimits& limits(int axis) const { return limits_.at(static_cast<std::size_t>(axis)); }
  std::uint32_t counts_per_rev() const { return counts_per_rev_; }
  const ModbusCounters& counters() const { return counters_; }

  /// Receives one line for each thing the driver does about a faulty link: a request that timed
  /// out or lost the link (and whether it is retried), each failed connect attempt, each
  /// reconnect. For the run's log (`fogcal run` sends them to the store's events and STORE.log).
  /// Called on the driver's thread; an exception from it is ignored.
  using EventSink = ModbusLink::EventSink;
  void set_event_sink(EventSink sink) { link_.set_event_sink(std::move(sink)); }
  const TurntableConfig& config() const { return config_; }

  /// What the configured map cannot guarantee (no sequence numbers, no rate mode, no watchdog,
  /// no raw encoder counts …), one line each; empty for map v1. Sent to the event sink at the
  /// first connect.
  const std::vector<std::string>& limitations() const { return limitations_; }

 private:
  struct Setpoints {
    float target = 0.0f, velocity = 0.0f, accel = 0.0f, rate = 0.0f;  // register units
    std::uint16_t mode = 0;
  };
  using LinkFailure = ModbusLink::BringUpFailure;

  static TurntableConfig checked(TurntableConfig config);
  void check_axis(int axis, const char* what) const;
  std::string axis_name(int axis) const;
  std::string stand() const;
  [[noreturn]] void throw_exception(int axis, const std::string& what, int err);
  // Connects until the identity reads back; bounded attempts with backoff. Throws.
  void establish(bool reconnect);
  void read_identity_and_axes(bool reconnect);
  /// Keeps `lim` as axis `axis`' limits; BadValue when they are not usable (`what`: "limits read", …).
  void set_limits(int axis, const AxisLimits& lim, const char* what);
  /// At a reconnect: notes axis `axis`' homed state as read, and whether it lost its homing.
  void note_homed(int axis, bool homed, bool reconnect, std::vector<int>& lost);
  /// Throws NotHomed naming the axes that lost their homing at a reconnect (if any).
  void check_homing_kept(const std::vector<int>& lost) const;
  /// `what` for messages after the stand's name: "axis 1 (inclination): what" (axis < 0: `what`).
  std::string on_axis(int axis, const std::string& what) const;
  // Runs `request` (returns libmodbus' rc, < 0 on error) with retries and recovery.
  int transact(int axis, const std::string& what, const std::function<int()>& request);
  void read_regs(int addr, int count, std::uint16_t* out, int axis, const std::string& what);
  void write_reg(int addr, std::uint16_t value, int axis, const std::string& what);
  void command(int axis, const Setpoints& sp, std::uint16_t control, const std::string& what);
  /// A sequence-numbered command (number `before` + 1) sent by `send` (< 0: failed), retried
  /// with the same number and confirmed by `read_ack`'s echo (map v1, and maps with `sequence`).
  void sequenced_write(int axis, const std::string& what, std::uint16_t before, const std::function<int()>& send,
                       const std::function<std::uint16_t()>& read_ack);
  AxisState decode_axis(int axis, const std::uint16_t* r, bool check_values);
  void check_plausible(int axis, const AxisState& s, double pos_units, double vel_units) const;
  float to_reg_angle(double rad) const;
  double from_reg_angle(float units) const;

  // Described maps (modbus_turntable_mapped.cpp).
  using Snapshot = std::map<std::pair<wire::map::Table, int>, std::uint16_t>;
  void mapped_bring_up(bool reconnect);
  void mapped_read(const std::vector<std::pair<wire::map::Table, std::pair<int, int>>>& spans, Snapshot& out,
                   int axis, const std::string& what, bool raw);
  Snapshot mapped_axis_snapshot(int axis, bool raw);
  AxisState mapped_axis(int axis, const Snapshot& snap, bool check_values);
  TurntableState mapped_read_state();
  void mapped_write(const std::vector<wire::map::Write>& writes, int axis, const std::string& what);
  void mapped_command(int axis, const wire::map::Command& c, const std::string& what, double target, double rate,
                      double accel, bool starts_motion);
  void mapped_sequence_write(int axis, const std::vector<wire::map::Write>& writes, const std::string& what);
  static std::vector<std::string> limitations_of(const wire::map::RegisterMap& map);
  std::vector<std::string> limitations_;
  std::array<std::optional<std::uint16_t>, 3> mapped_ack_{};

  TurntableConfig config_;
  ModbusCounters counters_;
  ModbusLink link_;  // connected: modbus_connect succeeded and the identity matched

  std::uint32_t counts_per_rev_ = 0;
  std::array<AxisLimits, 3> limits_{};
  std::array<Setpoints, 3> setpoints_{};
  std::array<std::uint16_t, 3> ack_{};      // the last acknowledged sequence number
  std::array<bool, 3> homed_{};             // as last read
};

}  // namespace fogcal::bench
