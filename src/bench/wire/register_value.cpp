#include "fogcal/wire/register_value.hpp"

#include <bit>
#include <cmath>
#include <limits>

#include "fogcal/wire/enum_names.hpp"

namespace fogcal::wire {

namespace {
constexpr EnumName<ValueType> kValueTypeNames[] = {{ValueType::U16, "u16"}, {ValueType::I16, "i16"},
                                                   {ValueType::U32, "u32"}, {ValueType::I32, "i32"},
                                                   {ValueType::F32, "f32"}, {ValueType::F64, "f64"}};
}  // namespace

const char* to_string(ValueType type) { return name_of(type, kValueTypeNames); }
std::optional<ValueType> parse_value_type(std::string_view text) { return value_named(text, kValueTypeNames); }

int words(ValueType type) {
  switch (type) {
    case ValueType::U16:
    case ValueType::I16: return 1;
    case ValueType::U32:
    case ValueType::I32:
    case ValueType::F32: return 2;
    case ValueType::F64: return 4;
  }
  return 1;
}

bool is_integer(ValueType type) { return type != ValueType::F32 && type != ValueType::F64; }

std::optional<std::vector<std::uint16_t>> encode_raw(ValueType type, double raw, WordOrder order) {
  if (!std::isfinite(raw)) return std::nullopt;
  const int n = words(type);
  std::vector<std::uint16_t> out(static_cast<std::size_t>(n));
  auto integer = [&](double lo, double hi, auto as) -> std::optional<std::vector<std::uint16_t>> {
    const double r = std::round(raw);
    if (r < lo || r > hi) return std::nullopt;
    // The two's complement bits of a signed value, zero-extended from its own width.
    split_words(static_cast<std::uint64_t>(static_cast<decltype(as)>(static_cast<std::int64_t>(r))), n, order, out.data());
    return out;
  };
  switch (type) {
    case ValueType::U16: return integer(0.0, 65535.0, std::uint16_t{});
    case ValueType::I16: return integer(-32768.0, 32767.0, std::uint16_t{});
    case ValueType::U32: return integer(0.0, 4294967295.0, std::uint32_t{});
    case ValueType::I32: return integer(-2147483648.0, 2147483647.0, std::uint32_t{});
    case ValueType::F32:
      if (std::abs(raw) > static_cast<double>(std::numeric_limits<float>::max())) return std::nullopt;
      split_words(std::bit_cast<std::uint32_t>(static_cast<float>(raw)), n, order, out.data());
      return out;
    case ValueType::F64:
      split_words(std::bit_cast<std::uint64_t>(raw), n, order, out.data());
      return out;
  }
  return std::nullopt;
}

double decode_raw(ValueType type, const std::uint16_t* regs, WordOrder order) {
  const std::uint64_t bits = join_words(regs, words(type), order);
  switch (type) {
    case ValueType::U16: return static_cast<double>(static_cast<std::uint16_t>(bits));
    case ValueType::I16: return static_cast<double>(static_cast<std::int16_t>(static_cast<std::uint16_t>(bits)));
    case ValueType::U32: return static_cast<double>(static_cast<std::uint32_t>(bits));
    case ValueType::I32: return static_cast<double>(static_cast<std::int32_t>(static_cast<std::uint32_t>(bits)));
    case ValueType::F32: return static_cast<double>(std::bit_cast<float>(static_cast<std::uint32_t>(bits)));
    case ValueType::F64: return std::bit_cast<double>(bits);
  }
  return 0.0;
}

std::optional<std::vector<std::uint16_t>> encode_scaled(ValueType type, double value, double scale, double offset,
                                                        WordOrder order) {
  if (!std::isfinite(value) || scale == 0.0) return std::nullopt;
  return encode_raw(type, (value - offset) / scale, order);
}

double decode_scaled(ValueType type, const std::uint16_t* regs, double scale, double offset, WordOrder order) {
  return decode_raw(type, regs, order) * scale + offset;
}

}  // namespace fogcal::wire
