#pragma once
// fogcal-sim's thermal chamber: a controller on the register map a bench file's [chamber]
// describes (or the default map of docs/chamber-modbus.md), and the physics of the air and of
// the probe's block. The air's target ramps towards the set point at the chamber's ramp limit
// and the air follows it with a first-order lag; the probe's block follows the air with a slower
// lag. Time is world time (it runs at the simulator's time scale like everything else). Faults
// the control port injects: an alarm (the chamber stops controlling), set points refused, and an
// air that never settles (an oscillating controller). Not thread-safe: the caller holds the
// simulator's mutex.

#include <cstdint>
#include <vector>

#include "fogcal/bench/bench_file.hpp"
#include "modbus_server.hpp"

namespace fogcal::sim {

struct ChamberOptions {
  bench::ChamberConfig map = default_chamber_map();
  double ambient_degc = 25.0;   // the air and the block at start, and where an idle chamber drifts
  double ramp_degc_per_min = 2.0;  // until the client writes the map's ramp register
  double air_lag_s = 120.0;     // the air's first-order time constant, s of world time
  double block_lag_s = 1200.0;  // the probe block's behind the air (tens of minutes)
  double min_set_point_degc = -70.0, max_set_point_degc = 180.0;  // the controller's own range

  /// The map of docs/chamber-modbus.md (holding registers, 0.1 °C i16 temperatures).
  static bench::ChamberConfig default_chamber_map();
};

class ChamberController final : public ModbusDevice {
 public:
  explicit ChamberController(const ChamberOptions& options);

  int handle(const std::uint8_t* pdu, int length, Clock::time_point now) override;
  void fill(std::uint16_t* registers) const override;
  int register_count() const override { return register_count_; }

  /// Advances the air and the block by `dt` s of world time.
  void tick(double dt);
  double air_degc() const { return air_; }
  double block_degc() const { return block_; }
  double set_point_degc() const { return set_point_; }
  bool running() const { return running_; }

  // Faults (the control port).
  /// Raises the alarm bits (0 clears them). While any is set the chamber does not control: its
  /// air drifts back to ambient, and it stops running.
  void set_alarm(std::uint32_t bits);
  std::uint32_t alarm_bits() const { return alarm_; }
  /// Every set-point write is answered with ILLEGAL DATA VALUE while on.
  void refuse_set_points(bool on) { refuse_ = on; }
  /// The air oscillates ±amplitude around its target with this period (0 amplitude: off).
  void oscillate(double amplitude_degc, double period_s);

 private:
  void put(std::vector<std::uint16_t>& image, const wire::RegisterField& f, double value) const;
  int apply(const std::vector<std::pair<int, std::uint16_t>>& writes);

  ChamberOptions options_;
  int register_count_ = 0;
  double set_point_, ramp_, target_, air_, block_;
  bool running_ = false, refuse_ = false;
  std::uint32_t alarm_ = 0;
  double amplitude_ = 0.0, period_ = 600.0, time_ = 0.0;
};

}  // namespace fogcal::sim
