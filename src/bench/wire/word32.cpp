#include "fogcal/wire/word32.hpp"

#include <bit>
#include <limits>

#include "fogcal/wire/enum_names.hpp"

namespace fogcal::wire {

namespace {
std::uint16_t swap_bytes(std::uint16_t w) { return static_cast<std::uint16_t>((w >> 8) | (w << 8)); }
bool msw_first(WordOrder o) { return o == WordOrder::ABCD || o == WordOrder::BADC; }
bool byte_swapped(WordOrder o) { return o == WordOrder::BADC || o == WordOrder::DCBA; }

constexpr EnumName<WordOrder> kWordOrderNames[] = {
    {WordOrder::ABCD, "ABCD"}, {WordOrder::CDAB, "CDAB"}, {WordOrder::BADC, "BADC"}, {WordOrder::DCBA, "DCBA"}};

}  // namespace

std::optional<WordOrder> parse_word_order(std::string_view text) { return value_named(text, kWordOrderNames); }
const char* to_string(WordOrder order) { return name_of(order, kWordOrderNames); }

void split_words(std::uint64_t bits, int n, WordOrder order, std::uint16_t* regs) {
  for (int i = 0; i < n; ++i) {
    const int significance = msw_first(order) ? n - 1 - i : i;  // 0 = least significant register
    const auto w = static_cast<std::uint16_t>(bits >> (16 * significance));
    regs[i] = byte_swapped(order) ? swap_bytes(w) : w;
  }
}

std::uint64_t join_words(const std::uint16_t* regs, int n, WordOrder order) {
  std::uint64_t bits = 0;
  for (int i = 0; i < n; ++i) {
    const int significance = msw_first(order) ? n - 1 - i : i;
    const std::uint16_t w = byte_swapped(order) ? swap_bytes(regs[i]) : regs[i];
    bits |= static_cast<std::uint64_t>(w) << (16 * significance);
  }
  return bits;
}

RegisterPair encode_u32(std::uint32_t value, WordOrder order) {
  RegisterPair r;
  split_words(value, 2, order, r.data());
  return r;
}

std::uint32_t decode_u32(RegisterPair r, WordOrder order) {
  return static_cast<std::uint32_t>(join_words(r.data(), 2, order));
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
