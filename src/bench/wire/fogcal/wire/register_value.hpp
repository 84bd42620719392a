#pragma once
// Typed values in 16-bit Modbus registers, the one codec of every register value fogcal and
// fogcal-sim read or write: u16, i16, u32, i32, f32 and f64 over 1, 2 or 4 registers in a word
// order (word32.hpp, generalised to n words), and the engineering value = raw × scale + offset.
// The chamber's described fields (register_field.hpp), a stand's described map
// (register_map.hpp) and fogcal-sim's devices all code their values here.

#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "fogcal/wire/word32.hpp"

namespace fogcal::wire {

enum class ValueType : std::uint8_t { U16, I16, U32, I32, F32, F64 };

const char* to_string(ValueType type);                           // "u16" … "f64"
std::optional<ValueType> parse_value_type(std::string_view text);  // "u16" … "f64", any case
int words(ValueType type);                                       // registers a value takes: 1, 2 or 4
bool is_integer(ValueType type);                                 // u16 … i32

/// The registers of `raw` as `type` stores it, rounded to the nearest count for an integer
/// type; nullopt when it is not finite or does not fit the type (nothing is ever written from a
/// value that wrapped or saturated).
std::optional<std::vector<std::uint16_t>> encode_raw(ValueType type, double raw, WordOrder order);
/// The raw value of the registers at `regs` (words(type) of them). NaN stays NaN (f32, f64).
double decode_raw(ValueType type, const std::uint16_t* regs, WordOrder order);

/// The registers of the engineering value `value` (raw = (value − offset) / scale); nullopt
/// when the scale is 0 or the raw value does not fit (encode_raw).
std::optional<std::vector<std::uint16_t>> encode_scaled(ValueType type, double value, double scale, double offset,
                                                        WordOrder order);
/// raw × scale + offset of the registers at `regs`.
double decode_scaled(ValueType type, const std::uint16_t* regs, double scale, double offset, WordOrder order);

}  // namespace fogcal::wire
