#include "fogcal/wire/register_map.hpp"

#include "fogcal/wire/enum_names.hpp"

namespace fogcal::wire::map {

namespace {
constexpr EnumName<Table> kTableNames[] = {
    {Table::Coil, "coil"}, {Table::Discrete, "discrete"}, {Table::Holding, "holding"}, {Table::Input, "input"}};
}  // namespace

const char* to_string(Table t) { return name_of(t, kTableNames); }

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

std::optional<std::vector<std::uint16_t>> encode(const Field& f, double value, WordOrder order) {
  return encode_scaled(f.type, value, f.scale, f.offset, order);
}

double decode(const Field& f, const std::uint16_t* regs, WordOrder order) {
  return decode_scaled(f.type, regs, f.scale, f.offset, order);
}

}  // namespace fogcal::wire::map
