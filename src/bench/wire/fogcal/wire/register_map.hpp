#pragma once
// A stand's Modbus register map described as data (docs/turntable-maps.md): where each function
// the `Turntable` interface needs lives, in which table, as which type, word order and scale.
// fogcal's own map v1 (docs/turntable-modbus.md) is the built-in default; a described map is
// read from TOML by bench::load_turntable_map and executed by bench::ModbusTurntable; fogcal-sim
// serves one with `--map FILE`. Shared by the application and the simulator.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/wire/register_value.hpp"

namespace fogcal::wire::map {

/// The four Modbus tables. Coils and holding registers can be written.
enum class Table { Coil, Discrete, Holding, Input };
/// The value types and their codec: register_value.hpp's.
using Type = ValueType;
using wire::decode_raw;
using wire::encode_raw;
using wire::to_string;
using wire::words;

const char* to_string(Table t);   // "coil", "discrete", "holding", "input"
bool writable(Table t);
bool is_bit_table(Table t);

/// A number in registers: engineering value = raw × scale + offset (for angles degrees, deg/s,
/// deg/s²; for counts and codes the raw value).
struct Field {
  Table table = Table::Holding;
  int address = 0;
  Type type = Type::U16;
  double scale = 1.0;
  double offset = 0.0;
  int end() const { return address + words(type); }
};

/// One bit: a coil or discrete input, or bit `bit` (0 = least significant) of a register.
/// `invert`: the function is true when the bit is 0.
struct Bit {
  Table table = Table::Discrete;
  int address = 0;
  int bit = 0;
  bool invert = false;
};

/// A constant written: a coil (value 0 or 1) or a register of `type` (raw value).
struct Write {
  Table table = Table::Holding;
  int address = 0;
  Type type = Type::U16;
  double value = 0.0;
};

/// How one command is given: its setpoints (move: target, velocity, acceleration; rate: rate,
/// acceleration), then the `set` writes in order, then `start` (the write that makes it happen).
/// With `pulse_ms` the start location is written back to 0 that long after the start (a rising
/// edge the stand acts on). Present when the map describes the command.
struct Command {
  bool present = false;
  std::optional<Field> target, velocity, acceleration, rate;
  std::vector<Write> set;
  Write start;
  std::optional<int> pulse_ms;
};

/// A number the stand reports (a field) or that the map states (a constant).
struct Quantity {
  std::optional<Field> field;
  double constant = 0.0;
};

struct AxisMap {
  // State.
  Field position;                        // deg
  std::optional<Field> velocity;         // deg/s
  std::optional<Field> encoder_counts;   // raw counts (u32 or i32)
  std::optional<Field> fault_code;
  std::optional<Bit> enabled, moving, in_position, homed, homing, fault, estop, rate_stable, watchdog_tripped;
  // Limits: soft limits (deg), maximum velocity (deg/s) and acceleration (deg/s²).
  Quantity soft_limit_min, soft_limit_max, max_velocity, max_acceleration;
  // Optional idempotent commands: a new number written to `sequence` with each command, echoed
  // by `ack` when accepted (as in map v1).
  std::optional<Field> sequence, ack;
  Command enable, home, move, rate, stop, quick_stop, fault_reset;
};

struct Identity {
  Field field;
  double value = 0.0;  // the raw value the stand must report
};

struct RegisterMap {
  std::string name;     // "plc-indexer"
  std::string source;   // the file it was read from (or "the bench file's [turntable.map]")
  WordOrder word_order = WordOrder::ABCD;  // of every value of two or four registers
  std::vector<Identity> identity;          // checked at connect
  Quantity counts_per_rev;                 // of the encoder counts; 0: not given
  std::optional<Field> watchdog_timeout_ms;
  std::optional<Write> watchdog_kick;
  std::optional<Bit> estop, watchdog_tripped;
  Command estop_command, estop_reset;
  std::vector<int> axis_offsets{0};        // added to every [axis] address for axis a
  AxisMap axis;
  int confirm_timeout_ms = 500;            // how long a start is confirmed by reading back
};

/// The field or bit of axis `a` (its address moved by the axis' offset).
Field at_axis(Field f, int offset);
Bit at_axis(Bit b, int offset);
Write at_axis(Write w, int offset);

/// Raw registers of `value` (engineering units) as `f` stores it; nullopt when it does not fit
/// the type (out of range or not finite).
std::optional<std::vector<std::uint16_t>> encode(const Field& f, double value, WordOrder order);
/// The engineering value of the registers `regs` (words(f.type) of them).
double decode(const Field& f, const std::uint16_t* regs, WordOrder order);

}  // namespace fogcal::wire::map
