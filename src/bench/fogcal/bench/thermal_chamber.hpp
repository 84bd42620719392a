#pragma once
// The thermal chamber around the probe as the sequencer sees it: a set point, the air temperature
// it reaches, run and stop, and an alarm. Protocol adapters live behind this interface like the
// stand's (`turntable.hpp`); the first is Modbus with a register layout the bench file describes
// (`modbus_chamber.hpp`, docs/bench-file.md §[chamber]). Temperatures °C, ramps °C/min: the
// units every chamber controller and the probe's temperature channel use.

#include <cstdint>
#include <stdexcept>
#include <string>

#include "fogcal/bench/device_error.hpp"

namespace fogcal::bench {

/// Why a chamber call failed; `kind` lets the sequencer decide: retry, reconnect or hold.
class ChamberError : public DeviceError {
 public:
  enum class Kind {
    Timeout,         // no reply within the response timeout (after the driver's retries)
    ConnectionLost,  // reset, refused or closed; connect() may bring it back
    Refused,         // the chamber answered with an exception, kept another set point than written,
                     // or the set point is outside the bench file's limits (then nothing was written)
    Alarm,           // the chamber reports an alarm
    BadValue,        // a value read is not finite or not a temperature a chamber can have
    NotStable,       // the probe's block did not stabilise at a set point within the plan's timeout
                     // (raised by the sequencer's soak, not by a driver)
  };
  ChamberError(Kind kind, const std::string& what) : DeviceError(what), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

struct ChamberState {
  double air_degc = 0.0;         // the chamber's air temperature, as its controller measures it
  double set_point_degc = 0.0;   // as read back (NaN if the map's set point is write-only)
  bool running = false;          // the run register holds the run value
  bool alarm = false;            // (alarm register & mask) != 0
  std::uint32_t alarm_bits = 0;  // the alarm register's raw value, for messages
};

/// The bench's limits of the chamber (docs/bench-file.md): a set point outside them is refused
/// before anything is written; the ramp is the fastest the air changes (for the run's ETA, and
/// written to the chamber if its map has a ramp register).
struct ChamberLimits {
  double min_set_point_degc = 0.0, max_set_point_degc = 0.0;
  double max_ramp_degc_per_min = 0.0;
};

class ThermalChamber {
 public:
  virtual ~ThermalChamber() = default;

  /// "modbus tcp://127.0.0.1:1503 unit 1", for messages and the run header.
  virtual std::string describe() const = 0;
  /// Connects (or reconnects) and reads the chamber once (its values checked). Throws ChamberError.
  virtual void connect() = 0;
  virtual void disconnect() = 0;
  virtual const ChamberLimits& limits() const = 0;

  virtual ChamberState read_state() = 0;
  /// Writes `degc` as the set point. Outside limits() (or not finite): ChamberError Refused, and
  /// nothing is written. A chamber that refuses or keeps another value: Refused.
  virtual void set_set_point(double degc) = 0;
  /// Starts / stops the chamber's control (its run register).
  virtual void run() = 0;
  virtual void stop() = 0;
};

}  // namespace fogcal::bench
