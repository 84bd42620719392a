#pragma once
// 32-bit values over two 16-bit Modbus registers, with the word order a parameter (and the word
// order generalised to n registers, for register_value.hpp's 64-bit values).
// docs/turntable-modbus.md. Written here rather than taken from libmodbus: Debian's libmodbus
// 3.1.6 modbus_set_float_* setters produce wrong words on little-endian hosts.
//
// Name the four bytes of the big-endian value A B C D (A most significant). Then
//   ABCD: reg0 = AB, reg1 = CD   (big-endian, "Modbus order")
//   CDAB: reg0 = CD, reg1 = AB   (word swap)
//   BADC: reg0 = BA, reg1 = DC   (byte swap)
//   DCBA: reg0 = DC, reg1 = BA   (little-endian)

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

namespace fogcal::wire {

enum class WordOrder : std::uint16_t { ABCD = 0, CDAB = 1, BADC = 2, DCBA = 3 };

using RegisterPair = std::array<std::uint16_t, 2>;

std::optional<WordOrder> parse_word_order(std::string_view text);  // "ABCD", "cdab", ...
const char* to_string(WordOrder order);

/// The word order over `n` registers (1 … 4): ABCD and BADC put the most significant register
/// first, CDAB and DCBA the least significant; BADC and DCBA swap the bytes of each register.
/// `bits` (its low 16·n bits) into regs[0 … n−1], and back.
void split_words(std::uint64_t bits, int n, WordOrder order, std::uint16_t* regs);
std::uint64_t join_words(const std::uint16_t* regs, int n, WordOrder order);

RegisterPair encode_u32(std::uint32_t value, WordOrder order);
std::uint32_t decode_u32(RegisterPair regs, WordOrder order);
RegisterPair encode_i32(std::int32_t value, WordOrder order);
std::int32_t decode_i32(RegisterPair regs, WordOrder order);
RegisterPair encode_f32(float value, WordOrder order);
float decode_f32(RegisterPair regs, WordOrder order);

/// Convenience for register arrays: the pair starting at regs[0].
inline RegisterPair pair_at(const std::uint16_t* regs) { return {regs[0], regs[1]}; }

}  // namespace fogcal::wire
