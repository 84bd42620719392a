#pragma once
// The simulated stand controller: the register map of docs/turntable-modbus.md on top of the
// World's kinematics. Modes, control word, command sequence, faults, e-stop and watchdog live
// here; physics lives in the World. Not thread-safe: the caller holds one mutex around it.

#include <array>
#include <chrono>
#include <cstdint>
#include <random>
#include <vector>

#include "fogcal/sim/world.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"
#include "modbus_server.hpp"

namespace fogcal::sim {

struct StandAxisLimits {
  double min_deg = -3600.0, max_deg = 3600.0;
  double window_arcsec = 30.0;
};

struct StandOptions {
  wire::WordOrder word_order = wire::WordOrder::ABCD;
  std::uint32_t counts_per_rev = 1u << 24;
  std::array<StandAxisLimits, 3> limits{{{-3600.0, 3600.0, 30.0}, {-10.0, 190.0, 30.0}, {-3600.0, 3600.0, 30.0}}};
  double settle_time = 0.2;      // s of stand time inside the window before "in position"
  double settle_timeout = 10.0;  // s of stand time after the profile before fault 1
  std::uint64_t seed = 1;
};

class StandController final : public ModbusDevice {
 public:
  static constexpr int kRegisterCount = 400;

  StandController(World& world, const StandOptions& options);

  /// Handles one Modbus request PDU (function code first). Returns 0 when the request is good
  /// (writes applied), else the Modbus exception code to answer with.
  int handle(const std::uint8_t* pdu, int length, Clock::time_point now) override;
  /// Fills the register image for a reply.
  void fill(std::uint16_t* registers) const override;
  int register_count() const override { return kRegisterCount; }
  using ModbusDevice::fill;
  const StandOptions& options() const { return options_; }
  /// Once per world frame, after the frame.
  void tick(Clock::time_point now);

  // Fault injection and bench actions.
  void power_cycle(Clock::time_point now);  // a restart: disabled, not homed, encoder zero lost
  void estop();
  void latch_fault(int axis, std::uint16_t code);
  void never_settle_next_move(int axis) { axes_.at(static_cast<std::size_t>(axis)).no_settle = true; }
  /// A wrongly wired stand (docs/turntable-modbus.md §Simulator control): `reversed` turns the
  /// axis the other way than its reported position says (a motor and encoder wired the other way
  /// round, or a stand whose positive sense is fogcal's negative); `counts_reversed` makes its
  /// raw encoder counts run against its position. Set before homing (at start, `--fault`).
  void set_wiring(int axis, bool reversed, bool counts_reversed);
  int axis_count() const { return world_.config().stand.axis_count; }
  std::uint16_t status(int axis) const;
  std::uint16_t fault(int axis) const { return axes_.at(static_cast<std::size_t>(axis)).fault; }
  bool estop_latched() const { return estop_; }

 private:
  struct Axis {
    std::array<std::uint16_t, wire::stand::reg::kWritableEnd> w{};  // writable registers +0..+10
    std::uint16_t ack = 0, fault = 0;
    bool enabled = false, homed = false, homing = false, in_position = false;
    bool rate_mode = false, position_move = false, no_settle = false, at_min = false, at_max = false;
    double offset = 0.0;          // rad: reported position = world angle - offset
    double target = 0.0;          // rad, reported frame
    double settled_since = -1.0;  // stand time the encoder entered the window
    double profile_end = 0.0;     // stand time the position profile ends
    double sense = 1.0;           // +1, or −1 for a reversed axis: reported = sense·(world − offset)
    bool counts_reversed = false; // raw encoder counts = −(position in counts)
  };
  float f32(const Axis& a, int offset) const;
  double reported(int axis) const;  // rad, quantised by the encoder
  int check_setpoints(int axis, const Axis& a) const;
  int check_command(int axis, const Axis& a) const;
  void apply_command(int axis, Axis& a);
  void quick_stop(int axis);
  void disable_all_with(std::uint16_t code);
  double max_rate(int axis) const { return world_.config().stand.dynamics[axis].max_rate; }
  double max_accel(int axis) const { return world_.config().stand.dynamics[axis].max_accel; }

  World& world_;
  StandOptions options_;
  std::mt19937_64 rng_;
  std::array<Axis, 3> axes_{};
  bool estop_ = false, watchdog_tripped_ = false;
  std::uint16_t watchdog_ms_ = 0;
  Clock::time_point start_, last_kick_;
};

}  // namespace fogcal::sim
