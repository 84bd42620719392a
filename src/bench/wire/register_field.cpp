#include "fogcal/wire/register_field.hpp"

#include <cmath>
#include <limits>
#include <sstream>

namespace fogcal::wire {

namespace {
std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}
}  // namespace

std::optional<RegisterType> parse_register_type(std::string_view text) {
  const std::string t = lower(text);
  if (t == "u16") return RegisterType::U16;
  if (t == "i16") return RegisterType::I16;
  if (t == "u32") return RegisterType::U32;
  if (t == "i32") return RegisterType::I32;
  if (t == "f32") return RegisterType::F32;
  return std::nullopt;
}

std::optional<RegisterAccess> parse_register_access(std::string_view text) {
  const std::string t = lower(text);
  if (t == "r") return RegisterAccess::Read;
  if (t == "w") return RegisterAccess::Write;
  if (t == "rw") return RegisterAccess::ReadWrite;
  return std::nullopt;
}

std::optional<RegisterTable> parse_register_table(std::string_view text) {
  const std::string t = lower(text);
  if (t == "holding") return RegisterTable::Holding;
  if (t == "input") return RegisterTable::Input;
  return std::nullopt;
}

const char* to_string(RegisterType type) {
  switch (type) {
    case RegisterType::U16: return "u16";
    case RegisterType::I16: return "i16";
    case RegisterType::U32: return "u32";
    case RegisterType::I32: return "i32";
    case RegisterType::F32: return "f32";
  }
  return "?";
}
const char* to_string(RegisterAccess access) {
  switch (access) {
    case RegisterAccess::Read: return "r";
    case RegisterAccess::Write: return "w";
    case RegisterAccess::ReadWrite: return "rw";
  }
  return "?";
}
const char* to_string(RegisterTable table) { return table == RegisterTable::Input ? "input" : "holding"; }

double RegisterField::decode(const std::uint16_t* regs) const {
  double raw = 0.0;
  switch (type) {
    case RegisterType::U16: raw = regs[0]; break;
    case RegisterType::I16: raw = static_cast<std::int16_t>(regs[0]); break;
    case RegisterType::U32: raw = decode_u32(pair_at(regs), word_order); break;
    case RegisterType::I32: raw = decode_i32(pair_at(regs), word_order); break;
    case RegisterType::F32: raw = static_cast<double>(decode_f32(pair_at(regs), word_order)); break;
  }
  return raw * scale + offset;
}

std::optional<std::vector<std::uint16_t>> RegisterField::encode(double value) const {
  if (!std::isfinite(value) || scale == 0.0) return std::nullopt;
  const double raw = (value - offset) / scale;
  if (!std::isfinite(raw)) return std::nullopt;
  auto whole = [&](double lo, double hi) -> std::optional<double> {
    const double r = std::round(raw);
    if (r < lo || r > hi) return std::nullopt;
    return r;
  };
  switch (type) {
    case RegisterType::U16:
      if (auto r = whole(0.0, 65535.0)) return std::vector<std::uint16_t>{static_cast<std::uint16_t>(*r)};
      return std::nullopt;
    case RegisterType::I16:
      if (auto r = whole(-32768.0, 32767.0))
        return std::vector<std::uint16_t>{static_cast<std::uint16_t>(static_cast<std::int16_t>(*r))};
      return std::nullopt;
    case RegisterType::U32:
      if (auto r = whole(0.0, 4294967295.0)) {
        const RegisterPair p = encode_u32(static_cast<std::uint32_t>(*r), word_order);
        return std::vector<std::uint16_t>{p[0], p[1]};
      }
      return std::nullopt;
    case RegisterType::I32:
      if (auto r = whole(-2147483648.0, 2147483647.0)) {
        const RegisterPair p = encode_i32(static_cast<std::int32_t>(*r), word_order);
        return std::vector<std::uint16_t>{p[0], p[1]};
      }
      return std::nullopt;
    case RegisterType::F32: {
      if (std::abs(raw) > static_cast<double>(std::numeric_limits<float>::max())) return std::nullopt;
      const RegisterPair p = encode_f32(static_cast<float>(raw), word_order);
      return std::vector<std::uint16_t>{p[0], p[1]};
    }
  }
  return std::nullopt;
}

std::string RegisterField::describe() const {
  std::ostringstream s;
  s << to_string(table) << " " << address << " (" << to_string(type);
  if (width() == 2) s << " " << to_string(word_order);
  if (scale != 1.0) s << " × " << scale;
  if (offset != 0.0) s << " + " << offset;
  s << ")";
  return s.str();
}

}  // namespace fogcal::wire
