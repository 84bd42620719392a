#pragma once
// One value in a device's Modbus registers, described rather than hard-coded: where it is (an
// address in the holding or the input registers), how it is coded (u16, i16, u32, i32 or f32;
// 32-bit values over two registers in a word order) and how the register's number becomes an
// engineering value (value = raw × scale + offset), and whether it may be read, written or both.
// Vendors' controllers each have their own layout, so a bench file describes it
// (docs/bench-file.md §[chamber]); the application's driver and fogcal-sim's device share it.
// The values are coded by register_value.hpp, as a stand's described map's are.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fogcal/wire/register_value.hpp"

namespace fogcal::wire {

enum class RegisterTable : std::uint8_t { Holding, Input };  // FC 03/06/16 or FC 04 (read only)
/// A field's value type: u16, i16, u32, i32 or f32 (a bench file refuses f64 for a field).
using RegisterType = ValueType;
enum class RegisterAccess : std::uint8_t { Read, Write, ReadWrite };

std::optional<RegisterType> parse_register_type(std::string_view text);      // "u16", "i16", "u32", "i32", "f32"
std::optional<RegisterAccess> parse_register_access(std::string_view text);  // "r", "w", "rw"
std::optional<RegisterTable> parse_register_table(std::string_view text);    // "holding", "input"
const char* to_string(RegisterAccess access);
const char* to_string(RegisterTable table);

struct RegisterField {
  int address = 0;                              // 0 … 65535 − width + 1
  RegisterTable table = RegisterTable::Holding;
  RegisterType type = RegisterType::U16;
  WordOrder word_order = WordOrder::ABCD;       // of 32-bit types
  double scale = 1.0;                           // engineering value per count (nonzero)
  double offset = 0.0;                          // engineering value at raw 0
  RegisterAccess access = RegisterAccess::ReadWrite;

  /// Registers the value occupies: 1 (16-bit types) or 2.
  int width() const { return words(type); }
  bool readable() const { return access != RegisterAccess::Write; }
  bool writable() const { return access != RegisterAccess::Read && table == RegisterTable::Holding; }

  /// The engineering value of the registers at `regs` (width() of them). NaN stays NaN (f32).
  double decode(const std::uint16_t* regs) const;
  /// The registers that carry `value`, rounded to the nearest count; nullopt if it is not finite
  /// or does not fit the type (nothing is ever written from a value that wrapped or saturated).
  std::optional<std::vector<std::uint16_t>> encode(double value) const;
  /// "holding 100 (i16 × 0.1)", for messages.
  std::string describe() const;
};

}  // namespace fogcal::wire
