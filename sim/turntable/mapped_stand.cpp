#include "mapped_stand.hpp"

#include <modbus/modbus.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fogcal::sim {

namespace {

using namespace wire::map;
namespace reg = wire::stand::reg;
namespace st = wire::stand::status;
namespace ctl = wire::stand::control;
constexpr int kIllegalAddress = MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
constexpr int kIllegalValue = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
constexpr int kIllegalFunction = MODBUS_EXCEPTION_ILLEGAL_FUNCTION;

int index_of(Table t) { return static_cast<int>(t); }  // Coil, Discrete, Holding, Input

std::vector<std::uint16_t> start_words(const Write& w, wire::WordOrder order) {
  if (w.table == Table::Coil) return {static_cast<std::uint16_t>(w.value != 0.0)};
  return *encode_raw(w.type, w.value, order);
}

}  // namespace

MappedStand::MappedStand(StandController& stand, RegisterMap map) : stand_(stand), map_(std::move(map)) {
  const AxisMap& x = map_.axis;
  if (x.sequence)
    throw std::invalid_argument(map_.source + ": fogcal-sim serves a map with a sequence number only as map v1 itself");
  if (static_cast<int>(map_.axis_offsets.size()) < stand_.axis_count())
    throw std::invalid_argument(map_.source + ": axis_offsets gives " + std::to_string(map_.axis_offsets.size()) +
                                " axis, the simulated stand has " + std::to_string(stand_.axis_count()));
  auto extend = [&](Table t, int end) { sizes_[index_of(t)] = std::max(sizes_[index_of(t)], end); };
  auto field = [&](const std::optional<Field>& f, int o) { if (f) extend(f->table, f->address + o + words(f->type)); };
  auto bit = [&](const std::optional<Bit>& b, int o) { if (b) extend(b->table, b->address + o + 1); };
  auto writable = [&](Table t, int address, int n) {
    extend(t, address + n);
    for (int i = 0; i < n; ++i) writable_.insert({t, address + i});
  };
  auto command = [&](const Command& c, int o) {
    if (!c.present) return;
    for (const auto* f : {&c.target, &c.velocity, &c.acceleration, &c.rate})
      if (*f) writable((*f)->table, (*f)->address + o, words((*f)->type));
    for (const Write& w : c.set) writable(w.table, w.address + o, w.table == Table::Coil ? 1 : words(w.type));
    writable(c.start.table, c.start.address + o, c.start.table == Table::Coil ? 1 : words(c.start.type));
  };
  for (int a = 0; a < stand_.axis_count(); ++a) {
    const int o = map_.axis_offsets[static_cast<std::size_t>(a)];
    field(x.position, o);
    for (const auto* f : {&x.velocity, &x.encoder_counts, &x.fault_code}) field(*f, o);
    for (const auto* q : {&x.soft_limit_min, &x.soft_limit_max, &x.max_velocity, &x.max_acceleration}) field(q->field, o);
    for (const auto* b : {&x.enabled, &x.moving, &x.in_position, &x.homed, &x.homing, &x.fault, &x.estop, &x.rate_stable,
                          &x.watchdog_tripped})
      bit(*b, o);
    for (const Command* c : {&x.enable, &x.home, &x.move, &x.rate, &x.stop, &x.quick_stop, &x.fault_reset}) command(*c, o);
    add_trigger(Action::Enable, a, x.enable);
    add_trigger(Action::Home, a, x.home);
    add_trigger(Action::Move, a, x.move);
    add_trigger(Action::Rate, a, x.rate);
    add_trigger(Action::Stop, a, x.stop);
    add_trigger(Action::QuickStop, a, x.quick_stop);
    add_trigger(Action::FaultReset, a, x.fault_reset);
  }
  for (const Identity& id : map_.identity) field(id.field, 0);
  field(map_.counts_per_rev.field, 0);
  bit(map_.estop, 0);
  bit(map_.watchdog_tripped, 0);
  if (map_.watchdog_timeout_ms) writable(Table::Holding, map_.watchdog_timeout_ms->address, words(map_.watchdog_timeout_ms->type));
  if (map_.watchdog_kick) writable(map_.watchdog_kick->table, map_.watchdog_kick->address, 1);
  command(map_.estop_command, 0);
  command(map_.estop_reset, 0);
  add_trigger(Action::EStop, -1, map_.estop_command);
  add_trigger(Action::EStopReset, -1, map_.estop_reset);
}

void MappedStand::add_trigger(Action action, int axis, const Command& c) {
  if (!c.present) return;
  const int o = axis >= 0 ? map_.axis_offsets[static_cast<std::size_t>(axis)] : 0;
  const Key key{c.start.table, c.start.address + o};
  for (const Trigger& t : triggers_[key])
    if (t.command->start.value == c.start.value)
      throw std::invalid_argument(map_.source + ": fogcal-sim cannot serve two commands with the same start (" +
                                  to_string(key.first) + " " + std::to_string(key.second) + " = " +
                                  std::to_string(c.start.value) + ")");
  triggers_[key].push_back({action, axis, &c});
}

double MappedStand::setpoint(const std::optional<Field>& f, int axis, double fallback) const {
  if (!f) return fallback;
  const Field g = at_axis(*f, map_.axis_offsets[static_cast<std::size_t>(axis)]);
  std::vector<std::uint16_t> w;
  for (int i = 0; i < words(g.type); ++i) {
    const auto it = written_.find({g.table, g.address + i});
    w.push_back(it == written_.end() ? 0 : it->second);
  }
  return decode(g, w.data(), map_.word_order);
}

int MappedStand::run(const Trigger& t, Clock::time_point now) {
  const auto order = stand_.options().word_order;
  if (t.action == Action::EStop || t.action == Action::EStopReset) {
    const std::uint16_t value = t.action == Action::EStop ? 1 : 2;
    const std::uint8_t pdu[5] = {0x06, 0, static_cast<std::uint8_t>(reg::kGlobalCommand), 0, static_cast<std::uint8_t>(value)};
    return stand_.handle(pdu, 5, now);
  }
  std::array<std::uint16_t, StandController::kRegisterCount> r{};
  stand_.fill(r.data());
  const int b = reg::axis_base(t.axis);
  std::array<std::uint16_t, reg::kWritableEnd> w{};
  std::copy(r.begin() + b, r.begin() + b + reg::kWritableEnd, w.begin());
  const bool enabled = r[static_cast<std::size_t>(b + reg::kStatus)] & st::kEnabled;
  auto putf = [&](int at, double v) {
    const auto p = wire::encode_f32(static_cast<float>(v), order);
    w[static_cast<std::size_t>(at)] = p[0];
    w[static_cast<std::size_t>(at + 1)] = p[1];
  };
  const Command& c = *t.command;
  auto mode = [&](wire::stand::Mode m) { w[reg::kMode] = static_cast<std::uint16_t>(m); };
  switch (t.action) {
    case Action::Move:
      putf(reg::kTarget, setpoint(c.target, t.axis, 0.0));
      putf(reg::kVelocity, setpoint(c.velocity, t.axis, 0.0));
      putf(reg::kAcceleration, setpoint(c.acceleration, t.axis, 0.0));
      putf(reg::kRateDemand, 0.0);
      mode(wire::stand::Mode::Position);
      w[reg::kControl] = ctl::kEnable | ctl::kExecute;
      break;
    case Action::Rate:
      putf(reg::kRateDemand, setpoint(c.rate, t.axis, 0.0));
      putf(reg::kAcceleration, setpoint(c.acceleration, t.axis, 0.0));
      mode(wire::stand::Mode::Rate);
      w[reg::kControl] = ctl::kEnable | ctl::kExecute;
      break;
    case Action::Home:
      mode(wire::stand::Mode::Home);
      w[reg::kControl] = ctl::kEnable | ctl::kExecute;
      break;
    case Action::Enable: w[reg::kControl] = ctl::kEnable; break;
    case Action::Stop: w[reg::kControl] = static_cast<std::uint16_t>((enabled ? ctl::kEnable : 0) | ctl::kStop); break;
    case Action::QuickStop:
      w[reg::kControl] = static_cast<std::uint16_t>((enabled ? ctl::kEnable : 0) | ctl::kQuickStop);
      break;
    case Action::FaultReset: w[reg::kControl] = ctl::kFaultReset; break;
    case Action::EStop:
    case Action::EStopReset: break;
  }
  w[reg::kCommandSeq] = static_cast<std::uint16_t>(r[static_cast<std::size_t>(b + reg::kCommandAck)] + 1);
  std::vector<std::uint8_t> pdu{0x10, static_cast<std::uint8_t>(b >> 8), static_cast<std::uint8_t>(b & 0xFF), 0,
                                static_cast<std::uint8_t>(reg::kWritableEnd), static_cast<std::uint8_t>(2 * reg::kWritableEnd)};
  for (std::uint16_t v : w) {
    pdu.push_back(static_cast<std::uint8_t>(v >> 8));
    pdu.push_back(static_cast<std::uint8_t>(v & 0xFF));
  }
  return stand_.handle(pdu.data(), static_cast<int>(pdu.size()), now);
}

int MappedStand::handle(const std::uint8_t* pdu, int length, Clock::time_point now) {
  if (length < 5) return kIllegalValue;
  const int function = pdu[0];
  const int address = (pdu[1] << 8) | pdu[2];
  const int count = (pdu[3] << 8) | pdu[4];
  const Table read_table[5] = {Table::Coil, Table::Coil, Table::Discrete, Table::Holding, Table::Input};
  if (function >= 1 && function <= 4) {
    const Table t = read_table[function];
    if (count < 1 || count > (function <= 2 ? 2000 : 125)) return kIllegalValue;
    return address + count <= sizes_[index_of(t)] ? 0 : kIllegalAddress;
  }
  std::vector<std::pair<Key, std::uint16_t>> writes;
  switch (function) {
    case 0x05:
      if (count != 0xFF00 && count != 0) return kIllegalValue;
      writes.push_back({{Table::Coil, address}, static_cast<std::uint16_t>(count != 0)});
      break;
    case 0x06: writes.push_back({{Table::Holding, address}, static_cast<std::uint16_t>(count)}); break;
    case 0x0F:
      if (count < 1 || count > 1968 || length < 6 + (count + 7) / 8) return kIllegalValue;
      for (int i = 0; i < count; ++i)
        writes.push_back({{Table::Coil, address + i}, static_cast<std::uint16_t>((pdu[6 + i / 8] >> (i % 8)) & 1)});
      break;
    case 0x10:
      if (count < 1 || count > 123 || length < 6 + 2 * count) return kIllegalValue;
      for (int i = 0; i < count; ++i)
        writes.push_back({{Table::Holding, address + i}, static_cast<std::uint16_t>((pdu[6 + 2 * i] << 8) | pdu[7 + 2 * i])});
      break;
    default: return kIllegalFunction;
  }
  for (const auto& [key, value] : writes)
    if (!writable_.contains(key)) return kIllegalAddress;
  const std::map<Key, std::uint16_t> before = written_;
  for (const auto& [key, value] : writes) written_[key] = value;
  // The commands this request starts: a start location now holding its start value (with
  // pulse_ms, only if it did not before).
  std::vector<std::pair<Key, const Trigger*>> fired;
  for (const auto& [key, list] : triggers_) {
    const bool hit = std::any_of(writes.begin(), writes.end(), [&](const auto& w) { return w.first.first == key.first &&
                                 w.first.second >= key.second && w.first.second < key.second + 4; });
    if (!hit) continue;
    for (const Trigger& t : list) {
      const std::vector<std::uint16_t> want = start_words(t.command->start, map_.word_order);
      bool now_set = true, was_set = true;
      for (std::size_t i = 0; i < want.size(); ++i) {
        const Key k{key.first, key.second + static_cast<int>(i)};
        const auto n = written_.find(k);
        const auto b = before.find(k);
        now_set = now_set && n != written_.end() && n->second == want[i];
        was_set = was_set && b != before.end() && b->second == want[i];
      }
      if (now_set && !(t.command->pulse_ms && was_set)) fired.push_back({key, &t});
    }
  }
  for (const auto& [key, t] : fired) {
    if (const int e = run(*t, now)) {
      written_ = before;  // refused: nothing of the request is kept
      return e;
    }
    if (!t->command->pulse_ms) written_[key] = 0;  // taken: a self-clearing start
  }
  return 0;
}

void MappedStand::put(std::map<Key, std::uint16_t>& image, const Field& f, double value) const {
  const auto w = encode(f, value, map_.word_order);
  if (!w) return;  // does not fit the field: the stand would saturate; leave the last value
  for (std::size_t i = 0; i < w->size(); ++i) image[{f.table, f.address + static_cast<int>(i)}] = (*w)[i];
}

void MappedStand::put_bit(std::map<Key, std::uint16_t>& image, const std::optional<Bit>& b, int offset, bool on) const {
  if (!b) return;
  const Key k{b->table, b->address + offset};
  const bool v = on != b->invert;
  if (is_bit_table(b->table)) {
    image[k] = v;
  } else {
    const auto mask = static_cast<std::uint16_t>(1u << b->bit);
    image[k] = static_cast<std::uint16_t>(v ? (image[k] | mask) : (image[k] & ~mask));
  }
}

void MappedStand::fill(modbus_mapping_t* m) const {
  const auto order = stand_.options().word_order;
  std::array<std::uint16_t, StandController::kRegisterCount> r{};
  stand_.fill(r.data());
  auto f32 = [&](int at) { return static_cast<double>(wire::decode_f32({r[static_cast<std::size_t>(at)], r[static_cast<std::size_t>(at + 1)]}, order)); };
  std::map<Key, std::uint16_t> image = written_;
  const AxisMap& x = map_.axis;
  for (int a = 0; a < stand_.axis_count(); ++a) {
    const int o = map_.axis_offsets[static_cast<std::size_t>(a)];
    const int b = reg::axis_base(a);
    const std::uint16_t s = r[static_cast<std::size_t>(b + reg::kStatus)];
    put(image, at_axis(x.position, o), f32(b + reg::kActualPosition));
    if (x.velocity) put(image, at_axis(*x.velocity, o), f32(b + reg::kActualVelocity));
    if (x.fault_code) put(image, at_axis(*x.fault_code, o), r[static_cast<std::size_t>(b + reg::kFaultCode)]);
    if (x.encoder_counts) {
      const Field f = at_axis(*x.encoder_counts, o);
      const std::int32_t counts = wire::decode_i32({r[static_cast<std::size_t>(b + reg::kEncoderCounts)], r[static_cast<std::size_t>(b + reg::kEncoderCounts + 1)]}, order);
      const double raw = f.type == Type::U32 ? static_cast<double>(static_cast<std::uint32_t>(counts)) : counts;
      put(image, f, raw * f.scale + f.offset);
    }
    const std::pair<const Quantity*, int> limits[4] = {{&x.soft_limit_min, reg::kSoftLimitMin},
                                                       {&x.soft_limit_max, reg::kSoftLimitMax},
                                                       {&x.max_velocity, reg::kMaxVelocity},
                                                       {&x.max_acceleration, reg::kMaxAcceleration}};
    for (const auto& [q, at] : limits)
      if (q->field) put(image, at_axis(*q->field, o), f32(b + at));
    put_bit(image, x.enabled, o, s & st::kEnabled);
    put_bit(image, x.moving, o, s & st::kMoving);
    put_bit(image, x.in_position, o, s & st::kInPosition);
    put_bit(image, x.homed, o, s & st::kHomed);
    put_bit(image, x.homing, o, s & st::kHoming);
    put_bit(image, x.fault, o, s & st::kFault);
    put_bit(image, x.estop, o, s & st::kEStop);
    put_bit(image, x.rate_stable, o, s & st::kRateStable);
    put_bit(image, x.watchdog_tripped, o, s & st::kWatchdogTripped);
  }
  for (const Identity& id : map_.identity) put(image, id.field, id.value * id.field.scale + id.field.offset);
  if (map_.counts_per_rev.field)
    put(image, *map_.counts_per_rev.field, wire::decode_u32({r[reg::kCountsPerRev], r[reg::kCountsPerRev + 1]}, order));
  if (map_.watchdog_timeout_ms) put(image, *map_.watchdog_timeout_ms, r[reg::kWatchdogMs]);
  put_bit(image, map_.estop, 0, r[reg::kGlobalStatus] & wire::stand::global_status::kEStop);
  put_bit(image, map_.watchdog_tripped, 0, r[reg::kGlobalStatus] & wire::stand::global_status::kWatchdogTripped);

  std::fill(m->tab_bits, m->tab_bits + m->nb_bits, std::uint8_t{0});
  std::fill(m->tab_input_bits, m->tab_input_bits + m->nb_input_bits, std::uint8_t{0});
  std::fill(m->tab_registers, m->tab_registers + m->nb_registers, std::uint16_t{0});
  std::fill(m->tab_input_registers, m->tab_input_registers + m->nb_input_registers, std::uint16_t{0});
  for (const auto& [key, value] : image) {
    const int i = key.second;
    switch (key.first) {
      case Table::Coil: if (i < m->nb_bits) m->tab_bits[i] = static_cast<std::uint8_t>(value != 0); break;
      case Table::Discrete: if (i < m->nb_input_bits) m->tab_input_bits[i] = static_cast<std::uint8_t>(value != 0); break;
      case Table::Holding: if (i < m->nb_registers) m->tab_registers[i] = value; break;
      case Table::Input: if (i < m->nb_input_registers) m->tab_input_registers[i] = value; break;
    }
  }
}

void MappedStand::fill(std::uint16_t* registers) const {
  std::vector<std::uint8_t> coils(static_cast<std::size_t>(sizes_[0]) + 1), discrete(static_cast<std::size_t>(sizes_[1]) + 1);
  std::vector<std::uint16_t> input(static_cast<std::size_t>(sizes_[3]) + 1);
  modbus_mapping_t m{};
  m.nb_bits = sizes_[0];
  m.nb_input_bits = sizes_[1];
  m.nb_registers = sizes_[2];
  m.nb_input_registers = sizes_[3];
  m.tab_bits = coils.data();
  m.tab_input_bits = discrete.data();
  m.tab_registers = registers;
  m.tab_input_registers = input.data();
  fill(&m);
}

}  // namespace fogcal::sim
