// Fuzz target: the stand's 32-bit register codecs (fogcal/wire/word32.hpp, docs/turntable-modbus.md)
// and the word-order names of the bench file. Input: bytes 0..3 are two registers as read from a
// stand (big-endian each), the rest a word-order name as a bench file might spell it.
//
// Properties, for each of the four word orders:
//  1. The registers carry the value's bytes A B C D (A most significant) exactly as the table in
//     word32.hpp and the register-map page say (checked against a byte-level definition here).
//  2. decode(encode(v)) == v and encode(decode(r)) == r for u32, i32 and f32 (bit for bit, NaN
//     payloads and signed zeros included): no value is lost or changed on the wire.
//  3. parse_word_order accepts exactly the four names in any letter case, and to_string gives the
//     name back.
#include <array>
#include <bit>
#include <cctype>
#include <cstdint>
#include <string>
#include <string_view>

#include "fogcal/wire/word32.hpp"
#include "fuzz_check.hpp"

namespace wire = fogcal::wire;

namespace {

constexpr std::array<wire::WordOrder, 4> kOrders = {wire::WordOrder::ABCD, wire::WordOrder::CDAB,
                                                    wire::WordOrder::BADC, wire::WordOrder::DCBA};

// Register 0 and 1 for a value whose big-endian bytes are A B C D: each order names the bytes of
// register 0 then register 1.
wire::RegisterPair by_definition(std::uint32_t v, wire::WordOrder order) {
  const std::uint8_t b[4] = {static_cast<std::uint8_t>(v >> 24), static_cast<std::uint8_t>(v >> 16),
                             static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v)};  // A B C D
  const char* name = wire::to_string(order);
  auto byte = [&](char letter) { return b[letter - 'A']; };
  return {static_cast<std::uint16_t>(byte(name[0]) << 8 | byte(name[1])),
          static_cast<std::uint16_t>(byte(name[2]) << 8 | byte(name[3]))};
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 4) return 0;
  const wire::RegisterPair regs = {static_cast<std::uint16_t>(data[0] << 8 | data[1]),
                                   static_cast<std::uint16_t>(data[2] << 8 | data[3])};
  const std::uint32_t value = std::uint32_t{data[0]} << 24 | std::uint32_t{data[1]} << 16 |
                              std::uint32_t{data[2]} << 8 | data[3];
  for (wire::WordOrder o : kOrders) {
    FUZZ_CHECK(wire::encode_u32(value, o) == by_definition(value, o), wire::to_string(o));
    FUZZ_CHECK(wire::decode_u32(wire::encode_u32(value, o), o) == value, wire::to_string(o));
    FUZZ_CHECK(wire::encode_u32(wire::decode_u32(regs, o), o) == regs, wire::to_string(o));

    const auto i = std::bit_cast<std::int32_t>(value);
    FUZZ_CHECK(wire::encode_i32(i, o) == wire::encode_u32(value, o), wire::to_string(o));
    FUZZ_CHECK(wire::decode_i32(wire::encode_i32(i, o), o) == i, wire::to_string(o));
    FUZZ_CHECK(wire::decode_i32(regs, o) == std::bit_cast<std::int32_t>(wire::decode_u32(regs, o)));

    const auto f = std::bit_cast<float>(value);
    FUZZ_CHECK(wire::encode_f32(f, o) == wire::encode_u32(value, o), wire::to_string(o));
    FUZZ_CHECK(std::bit_cast<std::uint32_t>(wire::decode_f32(wire::encode_f32(f, o), o)) == value, wire::to_string(o));
    FUZZ_CHECK(std::bit_cast<std::uint32_t>(wire::decode_f32(regs, o)) == wire::decode_u32(regs, o));
    FUZZ_CHECK(wire::pair_at(regs.data()) == regs);
  }

  const std::string_view text(reinterpret_cast<const char*>(data + 4), size - 4);
  std::string upper;
  for (char c : text) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  const bool is_name = upper == "ABCD" || upper == "CDAB" || upper == "BADC" || upper == "DCBA";
  const auto parsed = wire::parse_word_order(text);
  FUZZ_CHECK(parsed.has_value() == is_name, "'" + std::string(text) + "'");
  if (parsed) FUZZ_CHECK(upper == wire::to_string(*parsed));
  return 0;
}
