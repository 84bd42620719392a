#include "fogcal/bench/turntable_map.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <set>
#include <utility>

#include "fogcal/bench/text_file.hpp"
#include "turntable_map_toml.hpp"

namespace fogcal::bench {

namespace {

using namespace wire::map;
using detail::TomlReader;

/// Reads one map; every error names the dotted field ("turntable.map.axis.position.type").
class MapReader {
 public:
  MapReader(const TomlReader& r, std::string where) : r_(r), where_(std::move(where)) {}

  std::string name(const std::string& key) const { return where_.empty() ? key : where_ + "." + key; }

  const toml::table* table(const toml::table& parent, const std::string& key, const std::string& at) const {
    const toml::node* n = parent.get(key);
    if (!n) return nullptr;
    if (!n->is_table()) r_.fail(n, name(at + key), "must be a table");
    return n->as_table();
  }

  std::int64_t integer(const toml::node* n, const std::string& field, std::int64_t min, std::int64_t max) const {
    if (!n->is_integer()) r_.fail(n, name(field), "must be an integer");
    const std::int64_t v = *n->value<std::int64_t>();
    if (v < min || v > max)
      r_.fail(n, name(field), "must be an integer from " + std::to_string(min) + " to " + std::to_string(max) +
                                  ", got " + std::to_string(v));
    return v;
  }

  double number(const toml::node* n, const std::string& field) const {
    if (!(n->is_integer() || n->is_floating_point())) r_.fail(n, name(field), "must be a number");
    const double v = *n->value<double>();
    if (!std::isfinite(v)) r_.fail(n, name(field), "must be finite");
    return v;
  }

  Table table_of(const toml::table& t, const std::string& field, Table fallback) const {
    const toml::node* n = t.get("table");
    if (!n) return fallback;
    const auto s = n->value<std::string>();
    if (s == "holding") return Table::Holding;
    if (s == "input") return Table::Input;
    if (s == "coil") return Table::Coil;
    if (s == "discrete") return Table::Discrete;
    r_.fail(n, name(field + ".table"), "must be \"holding\", \"input\", \"coil\" or \"discrete\"");
  }

  Type type_of(const toml::table& t, const std::string& field) const {
    const toml::node* n = t.get("type");
    if (!n) return Type::U16;
    const auto s = n->value<std::string>();
    for (Type x : {Type::U16, Type::I16, Type::U32, Type::I32, Type::F32, Type::F64})
      if (s == to_string(x)) return x;
    r_.fail(n, name(field + ".type"), "must be u16, i16, u32, i32, f32 or f64");
  }

  const toml::table& inline_table(const toml::node* n, const std::string& field, const char* shape) const {
    if (!n->is_table()) r_.fail(n, name(field), std::string("must be a table ") + shape);
    return *n->as_table();
  }

  /// An inline table with these keys, any of them optional, and no others; the keys, in this
  /// order, are the shape the message names ("must be a table { table, address, bit, invert }").
  const toml::table& entry(const toml::node* n, const std::string& field, std::initializer_list<const char*> keys) const {
    std::string shape;
    for (const char* k : keys) shape += (shape.empty() ? "{ " : ", ") + std::string(k);
    const toml::table& t = inline_table(n, field, (shape + " }").c_str());
    r_.only_keys(t, name(field), std::set<std::string>(keys.begin(), keys.end()));
    return t;
  }

  int address(const toml::table& t, const std::string& field, int words) const {
    const toml::node* n = t.get("address");
    if (!n) r_.fail(&t, name(field + ".address"), "missing");
    const int a = static_cast<int>(integer(n, field + ".address", 0, 65536 - words));
    max_end_ = std::max(max_end_, a + words);
    return a;
  }
  /// One past the highest address read since the last reset (for the axis offsets' check).
  int reset_max_end() const { return std::exchange(max_end_, 0); }

  /// { table = "holding", address = N, type = "i32", scale = 0.001, offset = 0 }
  Field field(const toml::node* n, const std::string& f) const {
    const toml::table& t = entry(n, f, {"table", "address", "type", "scale", "offset"});
    Field x;
    x.table = table_of(t, f, Table::Holding);
    if (is_bit_table(x.table))
      r_.fail(t.get("table"), name(f + ".table"), "a number lives in holding or input registers, not in " +
                                                      std::string(to_string(x.table)) + "s");
    x.type = type_of(t, f);
    x.address = address(t, f, words(x.type));
    if (const toml::node* s = t.get("scale")) x.scale = number(s, f + ".scale");
    if (x.scale == 0.0) r_.fail(t.get("scale"), name(f + ".scale"), "must not be 0");
    if (const toml::node* o = t.get("offset")) x.offset = number(o, f + ".offset");
    return x;
  }

  /// { table = "discrete", address = N } or { table = "holding", address = N, bit = B }, invert.
  Bit bit(const toml::node* n, const std::string& f) const {
    const toml::table& t = entry(n, f, {"table", "address", "bit", "invert"});
    Bit b;
    b.table = table_of(t, f, Table::Discrete);
    b.address = address(t, f, 1);
    const toml::node* bit = t.get("bit");
    if (is_bit_table(b.table) && bit)
      r_.fail(bit, name(f + ".bit"), std::string("a ") + to_string(b.table) + " is one bit: no bit number");
    if (!is_bit_table(b.table)) {
      if (!bit) r_.fail(&t, name(f + ".bit"), std::string("missing: which bit (0-15) of the ") + to_string(b.table) +
                                                  " register");
      b.bit = static_cast<int>(integer(bit, f + ".bit", 0, 15));
    }
    if (const toml::node* inv = t.get("invert")) {
      if (!inv->is_boolean()) r_.fail(inv, name(f + ".invert"), "must be true or false");
      b.invert = *inv->value<bool>();
    }
    return b;
  }

  /// { table = "holding", address = N, type = "u16", value = V } or { table = "coil", address = N, value = 1 }
  Write write(const toml::node* n, const std::string& f) const {
    const toml::table& t = entry(n, f, {"table", "address", "type", "value"});
    Write w;
    w.table = table_of(t, f, Table::Holding);
    if (!writable(w.table))
      r_.fail(t.get("table"), name(f + ".table"), std::string("a ") + to_string(w.table) + " cannot be written");
    if (w.table == Table::Coil && t.get("type")) r_.fail(t.get("type"), name(f + ".type"), "a coil has no type");
    w.type = w.table == Table::Coil ? Type::U16 : type_of(t, f);
    w.address = address(t, f, words(w.type));
    const toml::node* v = t.get("value");
    if (!v) r_.fail(&t, name(f + ".value"), "missing");
    w.value = number(v, f + ".value");
    if (w.table == Table::Coil && w.value != 0.0 && w.value != 1.0)
      r_.fail(v, name(f + ".value"), "a coil is written 0 or 1");
    if (w.table == Table::Holding && (!encode_raw(w.type, w.value, wire::WordOrder::ABCD) ||
                                      (w.type != Type::F32 && w.type != Type::F64 && w.value != std::round(w.value))))
      r_.fail(v, name(f + ".value"), "does not fit a " + std::string(to_string(w.type)));
    return w;
  }

  Quantity quantity(const toml::node* n, const std::string& f) const {
    Quantity q;
    if (n->is_table())
      q.field = field(n, f);
    else
      q.constant = number(n, f);
    return q;
  }

  void setpoint(const toml::table& t, const char* key, const std::string& at, std::optional<Field>& out) const {
    const toml::node* n = t.get(key);
    if (!n) return;
    out = field(n, at + key);
    if (out->table != Table::Holding) r_.fail(n, name(at + key + ".table"), "a setpoint must be a holding register");
  }

  Command command(const toml::table& axis, const char* key, const std::string& at) const {
    Command c;
    const toml::table* t = table(axis, key, at);
    if (!t) return c;
    const std::string f = at + key + ".";
    r_.only_keys(*t, name(at + key), {"target", "velocity", "acceleration", "rate", "set", "start", "pulse_ms"});
    c.present = true;
    setpoint(*t, "target", f, c.target);
    setpoint(*t, "velocity", f, c.velocity);
    setpoint(*t, "acceleration", f, c.acceleration);
    setpoint(*t, "rate", f, c.rate);
    if (const toml::node* s = t->get("set")) {
      const toml::array* a = s->as_array();
      if (!a) r_.fail(s, name(f + "set"), "must be an array of writes { table, address, type, value }");
      for (const toml::node& w : *a) c.set.push_back(write(&w, f + "set"));
    }
    const toml::node* start = t->get("start");
    if (!start) r_.fail(t, name(f + "start"), "missing: the write that makes the command happen");
    c.start = write(start, f + "start");
    if (const toml::node* p = t->get("pulse_ms")) c.pulse_ms = static_cast<int>(integer(p, f + "pulse_ms", 0, 10000));
    return c;
  }

 private:
  const TomlReader& r_;
  std::string where_;
  mutable int max_end_ = 0;
};

void check_offsets(const TomlReader& r, const MapReader& m, const toml::table& t, RegisterMap& map) {
  const toml::node* n = t.get("axis_offsets");
  if (!n) return;
  const toml::array* a = n->as_array();
  if (!a || a->empty() || a->size() > 3)
    r.fail(n, m.name("axis_offsets"), "must be an array of 1 to 3 address offsets (axis 0, 1, 2)");
  map.axis_offsets.clear();
  for (const toml::node& x : *a) map.axis_offsets.push_back(static_cast<int>(m.integer(&x, "axis_offsets", 0, 65535)));
}

}  // namespace

namespace detail {

RegisterMap read_turntable_map(const TomlReader& r, const toml::table& t, const std::string& where) {
  MapReader m(r, where);
  r.only_keys(t, where, {"name", "word_order", "axis_offsets", "confirm_timeout_ms", "global", "axis"});
  RegisterMap map;
  const toml::node* name = t.get("name");
  if (!name) r.fail(&t, m.name("name"), "missing");
  if (!name->is_string() || name->value<std::string>()->empty()) r.fail(name, m.name("name"), "must be a non-empty string");
  map.name = *name->value<std::string>();
  if (const toml::node* o = t.get("word_order")) {
    const auto order = o->is_string() ? wire::parse_word_order(*o->value<std::string>()) : std::nullopt;
    if (!order) r.fail(o, m.name("word_order"), "must be ABCD, CDAB, BADC or DCBA");
    map.word_order = *order;
  }
  if (const toml::node* c = t.get("confirm_timeout_ms"))
    map.confirm_timeout_ms = static_cast<int>(m.integer(c, "confirm_timeout_ms", 10, 60000));
  check_offsets(r, m, t, map);

  if (const toml::table* g = m.table(t, "global", "")) {
    r.only_keys(*g, m.name("global"), {"identity", "counts_per_rev", "watchdog_timeout_ms", "watchdog_kick", "estop",
                                       "watchdog_tripped", "estop_command", "estop_reset"});
    if (const toml::node* id = g->get("identity")) {
      const toml::array* a = id->as_array();
      if (!a) r.fail(id, m.name("global.identity"), "must be an array of { table, address, type, value }");
      for (const toml::node& x : *a) {
        const toml::table& e = m.inline_table(&x, "global.identity", "{ table, address, type, value }");
        r.only_keys(e, m.name("global.identity"), {"table", "address", "type", "value", "scale", "offset"});
        toml::table f = e;
        f.erase("value");
        Identity i{m.field(&f, "global.identity"), 0.0};
        const toml::node* v = e.get("value");
        if (!v) r.fail(&e, m.name("global.identity.value"), "missing: the raw value the stand must report");
        i.value = m.number(v, "global.identity.value");
        map.identity.push_back(i);
      }
    }
    if (const toml::node* c = g->get("counts_per_rev")) {
      map.counts_per_rev = m.quantity(c, "global.counts_per_rev");
      if (!map.counts_per_rev.field && (map.counts_per_rev.constant < 0 || map.counts_per_rev.constant > 4294967295.0 ||
                                        map.counts_per_rev.constant != std::round(map.counts_per_rev.constant)))
        r.fail(c, m.name("global.counts_per_rev"), "must be a whole number of counts from 0 to 4294967295");
    }
    if (const toml::node* w = g->get("watchdog_timeout_ms")) map.watchdog_timeout_ms = m.field(w, "global.watchdog_timeout_ms");
    if (map.watchdog_timeout_ms && map.watchdog_timeout_ms->table != Table::Holding)
      r.fail(g->get("watchdog_timeout_ms"), m.name("global.watchdog_timeout_ms.table"), "must be a holding register");
    if (const toml::node* k = g->get("watchdog_kick")) map.watchdog_kick = m.write(k, "global.watchdog_kick");
    if (const toml::node* b = g->get("estop")) map.estop = m.bit(b, "global.estop");
    if (const toml::node* b = g->get("watchdog_tripped")) map.watchdog_tripped = m.bit(b, "global.watchdog_tripped");
    map.estop_command = m.command(*g, "estop_command", "global.");
    map.estop_reset = m.command(*g, "estop_reset", "global.");
  }

  const toml::table* a = m.table(t, "axis", "");
  if (!a) r.fail(&t, m.name("axis"), "missing table [" + m.name("axis") + "]: where each axis' state and commands live");
  r.only_keys(*a, m.name("axis"),
              {"position", "velocity", "encoder_counts", "fault_code", "enabled", "moving", "in_position", "homed",
               "homing", "fault", "estop", "rate_stable", "watchdog_tripped", "soft_limit_min_deg",
               "soft_limit_max_deg", "max_velocity_deg_per_s", "max_acceleration_deg_per_s2", "sequence", "ack",
               "enable", "home", "move", "rate", "stop", "quick_stop", "fault_reset"});
  AxisMap& x = map.axis;
  m.reset_max_end();
  const toml::node* pos = a->get("position");
  if (!pos) r.fail(a, m.name("axis.position"), "missing: where the actual position (deg) is read");
  x.position = m.field(pos, "axis.position");
  auto optional_field = [&](const char* key, std::optional<Field>& out) {
    if (const toml::node* n = a->get(key)) out = m.field(n, std::string("axis.") + key);
  };
  optional_field("velocity", x.velocity);
  optional_field("encoder_counts", x.encoder_counts);
  optional_field("fault_code", x.fault_code);
  optional_field("sequence", x.sequence);
  optional_field("ack", x.ack);
  if (x.encoder_counts && x.encoder_counts->type != Type::U32 && x.encoder_counts->type != Type::I32)
    r.fail(a->get("encoder_counts"), m.name("axis.encoder_counts.type"), "must be u32 or i32 (counts wrap modulo 2^32)");
  if (x.sequence.has_value() != x.ack.has_value())
    r.fail(a->get(x.sequence ? "sequence" : "ack"), m.name(x.sequence ? "axis.sequence" : "axis.ack"),
           "sequence and ack come together (the stand echoes the number it accepted)");
  if (x.sequence && (x.sequence->table != Table::Holding || x.sequence->type != Type::U16))
    r.fail(a->get("sequence"), m.name("axis.sequence"), "must be a u16 holding register");
  if (x.ack && x.ack->type != Type::U16) r.fail(a->get("ack"), m.name("axis.ack.type"), "must be u16");
  auto optional_bit = [&](const char* key, std::optional<Bit>& out) {
    if (const toml::node* n = a->get(key)) out = m.bit(n, std::string("axis.") + key);
  };
  optional_bit("enabled", x.enabled);
  optional_bit("moving", x.moving);
  optional_bit("in_position", x.in_position);
  optional_bit("homed", x.homed);
  optional_bit("homing", x.homing);
  optional_bit("fault", x.fault);
  optional_bit("estop", x.estop);
  optional_bit("rate_stable", x.rate_stable);
  optional_bit("watchdog_tripped", x.watchdog_tripped);
  if (!x.in_position) r.fail(a, m.name("axis.in_position"), "missing: the bit that says a move is done, at rest in position");
  auto limit = [&](const char* key, Quantity& q) {
    const toml::node* n = a->get(key);
    if (!n) r.fail(a, m.name(std::string("axis.") + key), "missing (a number, or a field the stand reports it in)");
    q = m.quantity(n, std::string("axis.") + key);
  };
  limit("soft_limit_min_deg", x.soft_limit_min);
  limit("soft_limit_max_deg", x.soft_limit_max);
  limit("max_velocity_deg_per_s", x.max_velocity);
  limit("max_acceleration_deg_per_s2", x.max_acceleration);
  if (!x.soft_limit_min.field && !x.soft_limit_max.field && !(x.soft_limit_min.constant < x.soft_limit_max.constant))
    r.fail(a->get("soft_limit_max_deg"), m.name("axis.soft_limit_max_deg"), "must be above soft_limit_min_deg");
  for (const auto* q : {&x.max_velocity, &x.max_acceleration})
    if (!q->field && !(q->constant > 0.0))
      r.fail(a->get(q == &x.max_velocity ? "max_velocity_deg_per_s" : "max_acceleration_deg_per_s2"),
             m.name(q == &x.max_velocity ? "axis.max_velocity_deg_per_s" : "axis.max_acceleration_deg_per_s2"),
             "must be positive");
  x.enable = m.command(*a, "enable", "axis.");
  x.home = m.command(*a, "home", "axis.");
  x.move = m.command(*a, "move", "axis.");
  x.rate = m.command(*a, "rate", "axis.");
  x.stop = m.command(*a, "stop", "axis.");
  x.quick_stop = m.command(*a, "quick_stop", "axis.");
  x.fault_reset = m.command(*a, "fault_reset", "axis.");
  if (!x.move.present) r.fail(a, m.name("axis.move"), "missing: how a move to a target is commanded");
  if (!x.move.target) r.fail(a->get("move"), m.name("axis.move.target"), "missing: where the target (deg) is written");
  if (x.rate.present && !x.rate.rate) r.fail(a->get("rate"), m.name("axis.rate.rate"), "missing: where the rate (deg/s) is written");
  if (!x.stop.present) r.fail(a, m.name("axis.stop"), "missing: how an axis is stopped");
  if (x.home.present && !x.homed) r.fail(a->get("home"), m.name("axis.homed"), "missing: a map that homes must say where homed is read");

  // Every address of every axis inside the 16-bit address space.
  const int top = *std::max_element(map.axis_offsets.begin(), map.axis_offsets.end());
  if (const int end = m.reset_max_end(); end + top > 65536)
    r.fail(t.get("axis_offsets"), m.name("axis_offsets"),
           "axis offset " + std::to_string(top) + " puts [axis] address " + std::to_string(end - 1) + " at " +
               std::to_string(end - 1 + top) + ", beyond 65535");
  return map;
}

}  // namespace detail

RegisterMap parse_turntable_map(const std::string& text, const std::string& source) {
  const toml::table root = TomlReader::parse(text, source);
  TomlReader r(source);
  RegisterMap map = detail::read_turntable_map(r, root, "");
  map.source = source;
  return map;
}

RegisterMap load_turntable_map(const std::string& path) {
  return parse_turntable_map(read_text_file(path, "register map file"), path);
}

}  // namespace fogcal::bench
