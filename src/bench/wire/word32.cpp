#include "fogcal/wire/word32.hpp"

#include <bit>
#include <limits>
#include <cctype>
#include <string>

namespace fogcal::wire {

namespace {
std::uint16_t swap_bytes(std::uint16_t w) { return static_cast<std::uint16_t>((w >> 8) | (w << 8)); }
}  // namespace

std::optional<WordOrder> parse_word_order(std::string_view text) {
  std::string up;
  for (char c : text) up += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (up == "ABCD") return WordOrder::ABCD;
  if (up == "CDAB") return WordOrder::CDAB;
  if (up == "BADC") return WordOrder::BADC;
  if (up == "DCBA") return WordOrder::DCBA;
  return std::nullopt;
}

const char* to_string(WordOrder order) {
  switch (order) {
    case WordOrder::ABCD: return "ABCD";
    case WordOrder::CDAB: return "CDAB";
    case WordOrder::BADC: return "BADC";
    case WordOrder::DCBA: return "DCBA";
  }
  return "?";
}

RegisterPair encode_u32(std::uint32_t value, WordOrder order) {
  const auto ab = static_cast<std::uint16_t>(value >> 16);
  const auto cd = static_cast<std::uint16_t>(value & 0xFFFFu);
  switch (order) {
    case WordOrder::ABCD: return {ab, cd};
    case WordOrder::CDAB: return {cd, ab};
    case WordOrder::BADC: return {swap_bytes(ab), swap_bytes(cd)};
    case WordOrder::DCBA: return {swap_bytes(cd), swap_bytes(ab)};
  }
  return {ab, cd};
}

std::uint32_t decode_u32(RegisterPair r, WordOrder order) {
  std::uint16_t ab = r[0], cd = r[1];
  switch (order) {
    case WordOrder::ABCD: break;
    case WordOrder::CDAB: ab = r[1]; cd = r[0]; break;
    case WordOrder::BADC: ab = swap_bytes(r[0]); cd = swap_bytes(r[1]); break;
    case WordOrder::DCBA: ab = swap_bytes(r[1]); cd = swap_bytes(r[0]); break;
  }
  return (static_cast<std::uint32_t>(ab) << 16) | cd;
}

RegisterPair encode_i32(std::int32_t value, WordOrder order) {
  return encode_u32(std::bit_cast<std::uint32_t>(value), order);
}
std::int32_t decode_i32(RegisterPair regs, WordOrder order) {
  return std::bit_cast<std::int32_t>(decode_u32(regs, order));
}
RegisterPair encode_f32(float value, WordOrder order) {
  static_assert(sizeof(float) == 4 && std::numeric_limits<float>::is_iec559);
  return encode_u32(std::bit_cast<std::uint32_t>(value), order);
}
float decode_f32(RegisterPair regs, WordOrder order) { return std::bit_cast<float>(decode_u32(regs, order)); }

}  // namespace fogcal::wire
