#include "fogcal/wire/register_map.hpp"

#include <bit>
#include <cmath>
#include <cstring>

namespace fogcal::wire::map {

const char* to_string(Table t) {
  switch (t) {
    case Table::Coil: return "coil";
    case Table::Discrete: return "discrete";
    case Table::Holding: return "holding";
    case Table::Input: return "input";
  }
  return "?";
}

const char* to_string(Type t) {
  switch (t) {
    case Type::U16: return "u16";
    case Type::I16: return "i16";
    case Type::U32: return "u32";
    case Type::I32: return "i32";
    case Type::F32: return "f32";
    case Type::F64: return "f64";
  }
  return "?";
}

int words(Type t) {
  switch (t) {
    case Type::U16:
    case Type::I16: return 1;
    case Type::U32:
    case Type::I32:
    case Type::F32: return 2;
    case Type::F64: return 4;
  }
  return 1;
}

bool writable(Table t) { return t == Table::Coil || t == Table::Holding; }
bool is_bit_table(Table t) { return t == Table::Coil || t == Table::Discrete; }

Field at_axis(Field f, int offset) {
  f.address += offset;
  return f;
}
Bit at_axis(Bit b, int offset) {
  b.address += offset;
  return b;
}
Write at_axis(Write w, int offset) {
  w.address += offset;
  return w;
}

namespace {

// The word order generalised to n words: ABCD and BADC put the most significant word first,
// CDAB and DCBA the least significant; BADC and DCBA swap the bytes of each word.
bool msw_first(WordOrder o) { return o == WordOrder::ABCD || o == WordOrder::BADC; }
bool byte_swapped(WordOrder o) { return o == WordOrder::BADC || o == WordOrder::DCBA; }

std::vector<std::uint16_t> to_words(std::uint64_t bits, int n, WordOrder order) {
  std::vector<std::uint16_t> out(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const int significance = msw_first(order) ? n - 1 - i : i;  // 0 = least significant word
    auto w = static_cast<std::uint16_t>(bits >> (16 * significance));
    if (byte_swapped(order)) w = static_cast<std::uint16_t>((w >> 8) | (w << 8));
    out[static_cast<std::size_t>(i)] = w;
  }
  return out;
}

std::uint64_t from_words(const std::uint16_t* regs, int n, WordOrder order) {
  std::uint64_t bits = 0;
  for (int i = 0; i < n; ++i) {
    const int significance = msw_first(order) ? n - 1 - i : i;
    std::uint16_t w = regs[i];
    if (byte_swapped(order)) w = static_cast<std::uint16_t>((w >> 8) | (w << 8));
    bits |= static_cast<std::uint64_t>(w) << (16 * significance);
  }
  return bits;
}

}  // namespace

std::optional<std::vector<std::uint16_t>> encode_raw(Type type, double raw, WordOrder order) {
  if (!std::isfinite(raw)) return std::nullopt;
  const int n = words(type);
  auto integer = [&](double lo, double hi) -> std::optional<std::int64_t> {
    const double r = std::round(raw);
    if (r < lo || r > hi) return std::nullopt;
    return static_cast<std::int64_t>(r);
  };
  switch (type) {
    case Type::U16:
      if (auto v = integer(0, 65535)) return to_words(static_cast<std::uint64_t>(*v), n, order);
      return std::nullopt;
    case Type::I16:
      if (auto v = integer(-32768, 32767)) return to_words(static_cast<std::uint16_t>(*v), n, order);
      return std::nullopt;
    case Type::U32:
      if (auto v = integer(0, 4294967295.0)) return to_words(static_cast<std::uint64_t>(*v), n, order);
      return std::nullopt;
    case Type::I32:
      if (auto v = integer(-2147483648.0, 2147483647.0)) return to_words(static_cast<std::uint32_t>(*v), n, order);
      return std::nullopt;
    case Type::F32: {
      if (std::abs(raw) > 3.4e38) return std::nullopt;
      return to_words(std::bit_cast<std::uint32_t>(static_cast<float>(raw)), n, order);
    }
    case Type::F64: return to_words(std::bit_cast<std::uint64_t>(raw), n, order);
  }
  return std::nullopt;
}

std::optional<std::vector<std::uint16_t>> encode(const Field& f, double value, WordOrder order) {
  if (f.scale == 0.0) return std::nullopt;
  return encode_raw(f.type, (value - f.offset) / f.scale, order);
}

double decode_raw(Type type, const std::uint16_t* regs, WordOrder order) {
  const std::uint64_t bits = from_words(regs, words(type), order);
  switch (type) {
    case Type::U16: return static_cast<double>(static_cast<std::uint16_t>(bits));
    case Type::I16: return static_cast<double>(static_cast<std::int16_t>(static_cast<std::uint16_t>(bits)));
    case Type::U32: return static_cast<double>(static_cast<std::uint32_t>(bits));
    case Type::I32: return static_cast<double>(static_cast<std::int32_t>(static_cast<std::uint32_t>(bits)));
    case Type::F32: return static_cast<double>(std::bit_cast<float>(static_cast<std::uint32_t>(bits)));
    case Type::F64: return std::bit_cast<double>(bits);
  }
  return 0.0;
}

double decode(const Field& f, const std::uint16_t* regs, WordOrder order) {
  return decode_raw(f.type, regs, order) * f.scale + f.offset;
}

}  // namespace fogcal::wire::map
