#include "fogcal/wire/register_field.hpp"

#include <sstream>

#include "fogcal/wire/enum_names.hpp"

namespace fogcal::wire {

namespace {
constexpr EnumName<RegisterAccess> kAccessNames[] = {
    {RegisterAccess::Read, "r"}, {RegisterAccess::Write, "w"}, {RegisterAccess::ReadWrite, "rw"}};
constexpr EnumName<RegisterTable> kTableNames[] = {{RegisterTable::Holding, "holding"}, {RegisterTable::Input, "input"}};
}  // namespace

std::optional<RegisterType> parse_register_type(std::string_view text) {
  const std::optional<ValueType> t = parse_value_type(text);
  if (t == ValueType::F64) return std::nullopt;  // no chamber keeps a value in four registers
  return t;
}
std::optional<RegisterAccess> parse_register_access(std::string_view text) { return value_named(text, kAccessNames); }
std::optional<RegisterTable> parse_register_table(std::string_view text) { return value_named(text, kTableNames); }
const char* to_string(RegisterAccess access) { return name_of(access, kAccessNames); }
const char* to_string(RegisterTable table) { return name_of(table, kTableNames); }

double RegisterField::decode(const std::uint16_t* regs) const {
  return decode_scaled(type, regs, scale, offset, word_order);
}

std::optional<std::vector<std::uint16_t>> RegisterField::encode(double value) const {
  return encode_scaled(type, value, scale, offset, word_order);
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
