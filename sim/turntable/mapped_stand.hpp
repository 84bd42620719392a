#pragma once
// fogcal-sim's stand on a described register map (`fogcal-sim --map FILE`, docs/turntable-
// maps.md): a front for the map-v1 StandController, so the kinematics, settling, faults, e-stop
// and restarts are the same. A write that is a command's start (its start location and value;
// with pulse_ms, only a change to the value: a rising edge) becomes the map-v1 command on the
// controller; every read is the controller's state put where the map says. Setpoints stay as
// written. A start location without pulse_ms reads 0 again once taken (a self-clearing bit).
// Maps with a sequence number are served by the map-v1 controller itself, not here.

#include <map>
#include <set>
#include <vector>

#include "fogcal/wire/register_map.hpp"
#include "stand_controller.hpp"

namespace fogcal::sim {

class MappedStand final : public ModbusDevice {
 public:
  /// Throws std::invalid_argument when the map cannot be served (a sequence number; two commands
  /// with the same start).
  MappedStand(StandController& stand, wire::map::RegisterMap map);

  int handle(const std::uint8_t* pdu, int length, Clock::time_point now) override;
  std::array<int, 4> table_sizes() const override { return sizes_; }
  void fill(modbus_mapping_t* mapping) const override;  // every table, as the map places them
  /// The holding registers alone (the server calls fill(mapping)).
  void fill(std::uint16_t* registers) const override;
  int register_count() const override { return sizes_[2]; }

 private:
  enum class Action { Enable, Home, Move, Rate, Stop, QuickStop, FaultReset, EStop, EStopReset };
  struct Trigger {
    Action action;
    int axis;  // -1: global
    const wire::map::Command* command;
  };
  using Key = std::pair<wire::map::Table, int>;

  void add_trigger(Action action, int axis, const wire::map::Command& c);
  /// The controller's command for `t`; 0 or a Modbus exception code.
  int run(const Trigger& t, Clock::time_point now);
  double setpoint(const std::optional<wire::map::Field>& f, int axis, double fallback) const;
  void put(std::map<Key, std::uint16_t>& image, const wire::map::Field& f, double value) const;
  void put_bit(std::map<Key, std::uint16_t>& image, const std::optional<wire::map::Bit>& b, int offset, bool on) const;

  StandController& stand_;
  wire::map::RegisterMap map_;
  std::array<int, 4> sizes_{};
  std::set<Key> writable_;
  std::map<Key, std::vector<Trigger>> triggers_;  // by start location
  std::map<Key, std::uint16_t> written_;          // what clients wrote (setpoints, levels)
};

}  // namespace fogcal::sim
