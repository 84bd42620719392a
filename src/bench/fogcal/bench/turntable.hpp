#pragma once
// The calibration stand as the sequencer sees it: one to three axes that move, turn at a rate,
// stop and report their state. Protocol adapters (Modbus first, docs/turntable-modbus.md) live
// behind this interface, so SCPI-like or vendor ASCII controllers can be added later.
// Angles rad, rates rad/s, accelerations rad/s² (SI inside; the adapter converts at the wire).

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fogcal/bench/device_error.hpp"

namespace fogcal::bench {

/// Why a stand call failed. `kind` lets the sequencer decide: retry, reconnect, hold or abort.
class TurntableError : public DeviceError {
 public:
  enum class Kind {
    Timeout,         // no reply within the response timeout (the link was flushed afterwards)
    ConnectionLost,  // reset, refused or closed; reconnect() may bring it back
    Refused,         // the stand answered with an exception (bad value, busy, device failure)
    Fault,           // the stand reports a latched fault or e-stop
    BadValue,        // a value read from the stand is not finite or out of range
    Protocol,        // not the stand we expect (magic, map version, axis count)
    NotHomed,        // the axis is not homed (e.g. found so after a reconnect: the controller
                     // restarted and lost its encoder zero); home it before moving
  };
  TurntableError(Kind kind, const std::string& what) : DeviceError(what), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

struct AxisState {
  bool enabled = false;
  bool moving = false;
  bool in_position = false;
  bool homed = false;
  bool homing = false;
  bool fault = false;
  bool estop = false;
  bool rate_stable = false;
  bool watchdog_tripped = false;
  std::uint16_t fault_code = 0;
  double position = 0.0;  // rad, multi-turn, from the encoder
  double velocity = 0.0;  // rad/s
  std::int32_t encoder_counts = 0;  // raw encoder counts, wraps modulo 2^32 (exact, for turns)
};

struct TurntableState {
  std::vector<AxisState> axes;  // axis_count() entries: 0 azimuth, 1 inclination, 2 toolface
  bool estop = false;
  bool watchdog_tripped = false;
  std::uint32_t counts_per_rev = 0;  // of the raw encoder counts; 0 if the stand does not say
};

class Turntable {
 public:
  virtual ~Turntable() = default;

  /// "modbus tcp://127.0.0.1:1502 unit 1", for messages and the run header.
  virtual std::string describe() const = 0;
  /// Connects (or reconnects) and checks the stand is the one configured. Throws TurntableError.
  virtual void connect() = 0;
  virtual void disconnect() = 0;
  virtual int axis_count() const = 0;

  virtual TurntableState read_state() = 0;
  /// Enables the drive of `axis` (a no-op if enabled).
  virtual void enable(int axis) = 0;
  /// Starts homing; poll read_state() until homed.
  virtual void home(int axis) = 0;
  /// Starts a move to `target` (rad) with peak `rate` and `accel` (0: the axis maximum).
  virtual void move_to(int axis, double target, double rate = 0.0, double accel = 0.0) = 0;
  /// Starts continuous rotation at `rate` (signed) reached at `accel`.
  virtual void run_at(int axis, double rate, double accel = 0.0) = 0;
  /// Decelerates `axis` to rest at its profile acceleration.
  virtual void stop(int axis) = 0;
  /// Quick stop of every axis. Must not throw: called on the way to Held/Faulted.
  virtual void quick_stop_all() noexcept = 0;
  /// Clears a latched fault (not an e-stop) on `axis`.
  virtual void reset_fault(int axis) = 0;
  /// Feeds the stand's client watchdog; the sequencer calls it at least every 100 ms.
  virtual void kick_watchdog() = 0;
  /// Resets the controller's latched e-stop once the operator has made the stand safe and said
  /// so (each axis then needs reset_fault and enable). A stand whose e-stop resets only by hand
  /// keeps this default, which does nothing.
  virtual void release_estop() {}
};

}  // namespace fogcal::bench
