// ModbusTurntable on a described register map (docs/turntable-maps.md): the link handling of
// modbus_turntable.cpp (transact, recover, establish), with reads and writes placed by the map.
//
// Reads: the locations one call needs are grouped per table into one request where they span at
// most 125 registers (2000 bits), else one request each. Writes: consecutive writes to
// consecutive holding registers (coils) go as one FC16 (FC15) request, in the map's order.
// Commands: with a sequence number (map `sequence` + `ack`) exactly as map v1 (a retry repeats
// the number: a no-op). Without one, the setpoints are written and read back, then the start is
// written once: a start whose reply is lost is never repeated; it is confirmed by reading back
// the done and moving bits and the position, as is every start of a motion.
#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <thread>

#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/model/units.hpp"
#include "modbus_turntable_detail.hpp"

namespace fogcal::bench {

namespace {

using namespace wire::map;
using detail::fmt;
using units::kDeg;
using Clock = std::chrono::steady_clock;
using Spans = std::vector<std::pair<Table, std::pair<int, int>>>;

int max_span(Table t) { return is_bit_table(t) ? 2000 : 125; }

std::string table_words(Table t, int count) {
  const std::string n = std::to_string(count);
  switch (t) {
    case Table::Holding: return n + (count == 1 ? " holding register" : " holding registers");
    case Table::Input: return n + (count == 1 ? " input register" : " input registers");
    case Table::Coil: return n + (count == 1 ? " coil" : " coils");
    case Table::Discrete: return n + (count == 1 ? " discrete input" : " discrete inputs");
  }
  return n;
}

std::string where(Table t, int address, int count) {
  return table_words(t, count) + " at " + std::to_string(address);
}

/// The locations, grouped per table into spans of at most max_span(table).
Spans group(const std::vector<std::pair<Table, std::pair<int, int>>>& items) {
  Spans out;
  for (Table t : {Table::Holding, Table::Input, Table::Coil, Table::Discrete}) {
    int lo = 65536, hi = -1;
    for (const auto& [table, range] : items)
      if (table == t) lo = std::min(lo, range.first), hi = std::max(hi, range.first + range.second);
    if (hi < 0) continue;
    if (hi - lo <= max_span(t)) {
      out.push_back({t, {lo, hi - lo}});
      continue;
    }
    for (const auto& it : items)
      if (it.first == t) out.push_back(it);
  }
  return out;
}

void add(std::vector<std::pair<Table, std::pair<int, int>>>& items, const Field& f) {
  items.push_back({f.table, {f.address, words(f.type)}});
}
void add(std::vector<std::pair<Table, std::pair<int, int>>>& items, const std::optional<Field>& f, int offset) {
  if (f) add(items, at_axis(*f, offset));
}
void add(std::vector<std::pair<Table, std::pair<int, int>>>& items, const std::optional<Bit>& b, int offset) {
  if (b) items.push_back({b->table, {b->address + offset, 1}});
}

/// One request's worth of consecutive words (registers) or bits (coils).
struct Run {
  Table table;
  int address;
  std::vector<std::uint16_t> words;
};

}  // namespace

std::vector<std::string> ModbusTurntable::limitations_of(const RegisterMap& m) {
  std::vector<std::string> out;
  const AxisMap& x = m.axis;
  if (!x.sequence)
    out.push_back("no command sequence number: a start is written once and confirmed by reading back the target, "
                  "the done and moving bits and the position; a start whose reply is lost is never repeated (the "
                  "step is held or acquired again instead), and a command from another client cannot be told apart");
  if (!x.rate.present)
    out.push_back("no rate mode: the ±360° turns are position moves at the plan's rate (as with map v1); run_at is refused");
  if (!m.watchdog_timeout_ms)
    out.push_back("no watchdog: if fogcal stops talking, the stand does not stop by itself");
  if (!x.encoder_counts || (!m.counts_per_rev.field && m.counts_per_rev.constant <= 0.0))
    out.push_back("no raw encoder counts: a turn's angle is the difference of two positions, at the resolution of "
                  "axis.position (" +
                  (x.position.type == Type::F32 || x.position.type == Type::F64
                       ? std::string("a float's")
                       : fmt(std::abs(x.position.scale) * 3600.0) + " arcsec") +
                  ")");
  if (m.identity.empty()) out.push_back("no identity registers: fogcal cannot check that the stand is the one the map describes");
  if (!x.homed) out.push_back("no homed bit: the axes are taken as homed (absolute encoders); a restart that loses the zero is not seen");
  if (!x.moving)
    out.push_back(x.velocity ? "no moving bit: an axis is taken as moving while its velocity reads above 0.01°/s"
                             : "no moving bit and no velocity: at rest is taken from the done bit alone");
  if (!x.fault && !x.fault_code) out.push_back("no fault bit or code: a faulted axis is seen only as not done");
  if (!x.quick_stop.present) out.push_back("no quick stop: a hold stops the axes with the stop command");
  if (!x.fault_reset.present) out.push_back("no fault reset: a latched fault is reset at the stand");
  if (!m.estop && !x.estop) out.push_back("no e-stop bit: an e-stop is seen only through the axes' fault and enable bits");
  return out;
}

void ModbusTurntable::mapped_read(const Spans& spans, Snapshot& out, int axis, const std::string& what, bool raw) {
  for (const auto& [table, range] : spans) {
    const auto [address, count] = range;
    std::vector<std::uint16_t> words(static_cast<std::size_t>(count));
    std::vector<std::uint8_t> bits(static_cast<std::size_t>(count));
    auto request = [&, table = table, address = address, count = count]() -> int {
      int rc = -1;
      modbus_t* const ctx = link_.context();
      switch (table) {
        case Table::Holding: rc = modbus_read_registers(ctx, address, count, words.data()); break;
        case Table::Input: rc = modbus_read_input_registers(ctx, address, count, words.data()); break;
        case Table::Coil: rc = modbus_read_bits(ctx, address, count, bits.data()); break;
        case Table::Discrete: rc = modbus_read_input_bits(ctx, address, count, bits.data()); break;
      }
      return rc == count ? count : -1;
    };
    const std::string span = what + ": " + where(table, address, count);
    if (raw) {  // bring-up: a link failure goes back to establish(), a refusal says what was read
      link_.bring_up_request(request, [&](int err) {
        throw TurntableError(TurntableError::Kind::Protocol, stand() + ": not the stand the map '" + config_.map->name +
                                                                 "' describes: " + span + ": refused: " + modbus_exception_name(err));
      });
    } else {
      transact(axis, span, request);
    }
    for (int i = 0; i < count; ++i)
      out[{table, address + i}] = is_bit_table(table) ? bits[static_cast<std::size_t>(i)] : words[static_cast<std::size_t>(i)];
  }
}

ModbusTurntable::Snapshot ModbusTurntable::mapped_axis_snapshot(int axis, bool raw) {
  const AxisMap& x = config_.map->axis;
  const int o = config_.map->axis_offsets[static_cast<std::size_t>(axis)];
  std::vector<std::pair<Table, std::pair<int, int>>> items;
  add(items, at_axis(x.position, o));
  for (const auto* f : {&x.velocity, &x.encoder_counts, &x.fault_code, &x.ack}) add(items, *f, o);
  for (const auto* b : {&x.enabled, &x.moving, &x.in_position, &x.homed, &x.homing, &x.fault, &x.estop, &x.rate_stable,
                        &x.watchdog_tripped})
    add(items, *b, o);
  Snapshot snap;
  mapped_read(group(items), snap, axis, axis_name(axis) + ": reading the state", raw);
  return snap;
}

namespace {
std::vector<std::uint16_t> words_of(const std::map<std::pair<Table, int>, std::uint16_t>& snap, const Field& f) {
  std::vector<std::uint16_t> w;
  for (int i = 0; i < words(f.type); ++i) w.push_back(snap.at({f.table, f.address + i}));
  return w;
}
bool bit_of(const std::map<std::pair<Table, int>, std::uint16_t>& snap, const Bit& b) {
  const std::uint16_t v = snap.at({b.table, b.address});
  const bool set = is_bit_table(b.table) ? v != 0 : ((v >> b.bit) & 1u) != 0;
  return set != b.invert;
}
}  // namespace

AxisState ModbusTurntable::mapped_axis(int axis, const Snapshot& snap, bool check) {
  const RegisterMap& m = *config_.map;
  const AxisMap& x = m.axis;
  const int o = m.axis_offsets[static_cast<std::size_t>(axis)];
  auto value = [&](const Field& f) { return decode(at_axis(f, o), words_of(snap, at_axis(f, o)).data(), m.word_order); };
  auto bit = [&](const std::optional<Bit>& b, bool fallback) { return b ? bit_of(snap, at_axis(*b, o)) : fallback; };
  AxisState s;
  const double pos_deg = value(x.position);
  const double vel_deg = x.velocity ? value(*x.velocity) : 0.0;
  s.position = pos_deg * kDeg;
  s.velocity = vel_deg * kDeg;
  s.in_position = bit(x.in_position, false);
  s.moving = x.moving ? bit(x.moving, false) : std::abs(vel_deg) > 0.01;
  s.enabled = bit(x.enabled, true);
  s.homed = bit(x.homed, true);
  s.homing = bit(x.homing, false);
  s.fault_code = x.fault_code ? static_cast<std::uint16_t>(std::clamp(value(*x.fault_code), 0.0, 65535.0)) : 0;
  s.fault = x.fault ? bit(x.fault, false) : s.fault_code != 0;
  s.estop = bit(x.estop, false);
  s.rate_stable = bit(x.rate_stable, false);
  s.watchdog_tripped = bit(x.watchdog_tripped, false);
  if (x.encoder_counts) {
    const Field f = at_axis(*x.encoder_counts, o);
    const double raw = decode_raw(f.type, words_of(snap, f).data(), m.word_order);
    s.encoder_counts = static_cast<std::int32_t>(static_cast<std::uint32_t>(static_cast<std::int64_t>(raw)));
  }
  if (check) check_plausible(axis, s, pos_deg, vel_deg);
  return s;
}

void ModbusTurntable::mapped_bring_up(bool reconnect) {
  using Kind = TurntableError::Kind;
  const RegisterMap& m = *config_.map;
  auto read_field = [&](const Field& f, const std::string& what) {
    Snapshot snap;
    std::vector<std::pair<Table, std::pair<int, int>>> items;
    add(items, f);
    mapped_read(items, snap, -1, what, true);
    return decode_raw(f.type, words_of(snap, f).data(), m.word_order) * f.scale + f.offset;
  };
  for (const Identity& id : m.identity) {
    const Field raw{id.field.table, id.field.address, id.field.type, 1.0, 0.0};
    const double v = read_field(raw, "reading the identity");
    if (v != id.value)
      throw TurntableError(Kind::Protocol, stand() + ": not the stand the map '" + m.name + "' describes: identity " +
                                               where(raw.table, raw.address, words(raw.type)) + " reads " + fmt(v) +
                                               ", the map says " + fmt(id.value));
  }
  counts_per_rev_ = 0;
  const double cpr = m.counts_per_rev.field ? read_field(*m.counts_per_rev.field, "reading counts per revolution")
                                            : m.counts_per_rev.constant;
  if (m.axis.encoder_counts && std::isfinite(cpr) && cpr > 0.0 && cpr <= 4294967295.0)
    counts_per_rev_ = static_cast<std::uint32_t>(cpr);
  if (config_.watchdog_ms > 0 && m.watchdog_timeout_ms) {
    const Field& f = *m.watchdog_timeout_ms;
    const auto w = encode(f, config_.watchdog_ms, m.word_order);
    auto refused = [&](const std::string& why) {
      throw TurntableError(Kind::Refused, stand() + ": setting the watchdog to " + std::to_string(config_.watchdog_ms) +
                                              " ms: " + why);
    };
    if (!w) refused("does not fit the map's field");
    const int n = static_cast<int>(w->size());
    link_.bring_up_request([&] { return modbus_write_registers(link_.context(), f.address, n, w->data()) == n ? n : -1; },
                           [&](int err) { refused(modbus_exception_name(err)); });
  }
  std::vector<int> lost;
  for (int a = 0; a < config_.axes; ++a) {
    const int o = m.axis_offsets[static_cast<std::size_t>(a)];
    auto quantity = [&](const Quantity& q, const char* what) {
      return q.field ? read_field(at_axis(*q.field, o), axis_name(a) + ": reading the " + what) : q.constant;
    };
    AxisLimits lim;
    lim.min = quantity(m.axis.soft_limit_min, "soft limit min") * kDeg;
    lim.max = quantity(m.axis.soft_limit_max, "soft limit max") * kDeg;
    lim.max_rate = quantity(m.axis.max_velocity, "maximum velocity") * kDeg;
    lim.max_accel = quantity(m.axis.max_acceleration, "maximum acceleration") * kDeg;
    set_limits(a, lim, "limits");
    const Snapshot snap = mapped_axis_snapshot(a, true);
    const AxisState s = mapped_axis(a, snap, true);
    if (m.axis.ack) {
      const Field f = at_axis(*m.axis.ack, o);
      mapped_ack_[static_cast<std::size_t>(a)] = snap.at({f.table, f.address});
    }
    note_homed(a, s.homed, reconnect, lost);
  }
  check_homing_kept(lost);
}

TurntableState ModbusTurntable::mapped_read_state() {
  const RegisterMap& m = *config_.map;
  TurntableState out;
  out.counts_per_rev = counts_per_rev_;
  if (m.estop || m.watchdog_tripped) {
    std::vector<std::pair<Table, std::pair<int, int>>> items;
    add(items, m.estop, 0);
    add(items, m.watchdog_tripped, 0);
    Snapshot g;
    mapped_read(group(items), g, -1, "reading the global status", false);
    out.estop = m.estop && bit_of(g, *m.estop);
    out.watchdog_tripped = m.watchdog_tripped && bit_of(g, *m.watchdog_tripped);
  }
  for (int a = 0; a < config_.axes; ++a) {
    AxisState s = mapped_axis(a, mapped_axis_snapshot(a, false), true);
    s.estop = s.estop || out.estop;
    s.watchdog_tripped = s.watchdog_tripped || out.watchdog_tripped;
    homed_[static_cast<std::size_t>(a)] = s.homed;
    out.axes.push_back(s);
  }
  return out;
}

namespace {

/// The writes as requests: consecutive writes to consecutive addresses of one table join.
std::vector<Run> runs_of(const std::vector<Write>& writes, wire::WordOrder order) {
  std::vector<Run> runs;
  for (const Write& w : writes) {
    std::vector<std::uint16_t> words;
    if (w.table == Table::Coil)
      words = {static_cast<std::uint16_t>(w.value != 0.0 ? 1 : 0)};
    else
      words = *encode_raw(w.type, w.value, order);  // checked when the map was read, or by the caller
    if (!runs.empty() && runs.back().table == w.table &&
        runs.back().address + static_cast<int>(runs.back().words.size()) == w.address)
      runs.back().words.insert(runs.back().words.end(), words.begin(), words.end());
    else
      runs.push_back({w.table, w.address, words});
  }
  return runs;
}

int send(modbus_t* ctx, const Run& r) {
  const int n = static_cast<int>(r.words.size());
  if (r.table == Table::Coil) {
    if (n == 1) return modbus_write_bit(ctx, r.address, r.words[0]) == 1 ? 1 : -1;
    std::vector<std::uint8_t> bits(r.words.begin(), r.words.end());
    return modbus_write_bits(ctx, r.address, n, bits.data()) == n ? n : -1;
  }
  return modbus_write_registers(ctx, r.address, n, r.words.data()) == n ? n : -1;
}

std::string describe_run(const Run& r) {
  return "writing " + where(r.table, r.address, static_cast<int>(r.words.size()));
}

}  // namespace

void ModbusTurntable::mapped_write(const std::vector<Write>& writes, int axis, const std::string& what) {
  for (const Run& r : runs_of(writes, config_.map->word_order))
    transact(axis, what + " (" + describe_run(r) + ")", [&] { return send(link_.context(), r); });
}

void ModbusTurntable::mapped_command(int axis, const Command& c, const std::string& what, double target, double rate,
                                     double accel, bool starts_motion) {
  using Kind = TurntableError::Kind;
  const RegisterMap& m = *config_.map;
  const int o = axis >= 0 ? m.axis_offsets[static_cast<std::size_t>(axis)] : 0;
  const std::string who = stand() + ": " + on_axis(axis, what);
  if (!link_.connected()) establish(true);
  // The setpoints as writes, in the map's units.
  std::vector<Write> writes;
  std::optional<Write> target_write;
  auto setpoint = [&](const std::optional<Field>& f, double value_deg, const char* name) {
    if (!f) return;
    const Field g = at_axis(*f, o);
    const double raw = (value_deg - g.offset) / g.scale;
    if (!encode_raw(g.type, raw, m.word_order))
      throw TurntableError(Kind::Refused, who + ": the " + std::string(name) + " " + fmt(value_deg) + " does not fit the " +
                                              to_string(g.type) + " at " + where(g.table, g.address, words(g.type)) +
                                              " (scale " + fmt(g.scale) + ")");
    writes.push_back({g.table, g.address, g.type, raw});
  };
  if (axis >= 0) {
    const AxisLimits& lim = limits_[static_cast<std::size_t>(axis)];
    setpoint(c.target, target / kDeg, "target");
    if (c.target) target_write = writes.back();
    setpoint(c.velocity, (rate > 0.0 ? rate : lim.max_rate) / kDeg, "velocity");
    setpoint(c.acceleration, (accel > 0.0 ? accel : lim.max_accel) / kDeg, "acceleration");
    setpoint(c.rate, rate / kDeg, "rate");
  }
  for (const Write& w : c.set) writes.push_back(at_axis(w, o));
  const Write start = at_axis(c.start, o);

  if (axis >= 0 && m.axis.sequence) {  // as map v1: the new number makes it happen, a repeat is a no-op
    writes.push_back(start);
    const Field seq = at_axis(*m.axis.sequence, o);
    const std::uint16_t before = mapped_ack_[static_cast<std::size_t>(axis)].value_or(0);
    writes.push_back({seq.table, seq.address, seq.type, static_cast<double>(static_cast<std::uint16_t>(before + 1))});
    mapped_sequence_write(axis, writes, what);
  } else {
    mapped_write(writes, axis, what);
    if (target_write) {  // the stand keeps what was written, in its own units
      Snapshot back;
      const Field f{target_write->table, target_write->address, target_write->type, 1.0, 0.0};
      std::vector<std::pair<Table, std::pair<int, int>>> items;
      add(items, f);
      mapped_read(items, back, axis, what + " (reading back the target)", false);
      const double kept = decode_raw(f.type, words_of(back, f).data(), m.word_order);
      const double wrote = decode_raw(f.type, encode_raw(f.type, target_write->value, m.word_order)->data(), m.word_order);
      if (kept != wrote)
        throw TurntableError(Kind::Protocol, who + ": the target " + where(f.table, f.address, words(f.type)) +
                                                 " reads back " + fmt(kept) + " after writing " + fmt(wrote));
    }
    const bool confirm = starts_motion && axis >= 0;
    const AxisState before = confirm ? mapped_axis(axis, mapped_axis_snapshot(axis, false), false) : AxisState{};
    bool reply_lost = false;
    const Run run = runs_of({start}, m.word_order).front();
    if (!confirm) {
      transact(axis, what + " (" + describe_run(run) + ")", [&] { return send(link_.context(), run); });
    } else {
      // Once: a repeated start could start the motion twice.
      if (!link_.connected()) establish(true);
      ++counters_.requests;
      if (send(link_.context(), run) < 0) {
        const int err = errno;
        const ModbusLink::Failure why = link_.classify(err);
        if (why == ModbusLink::Failure::Exception) throw_exception(axis, what, err);
        link_.recover(why);
        reply_lost = true;
        link_.event(who + ": the start's reply was lost (" + std::string(modbus_strerror(err)) +
              "); not repeated, confirming it by reading back");
      }
    }
    if (c.pulse_ms) {
      std::this_thread::sleep_for(std::chrono::milliseconds(*c.pulse_ms));
      Write release = start;
      release.value = 0.0;
      mapped_write({release}, axis, what + " (releasing the start)");
    }
    if (confirm) {
      // Evidence the stand took it: moving now, done cleared, homing, or (a move) at the target.
      const auto deadline = Clock::now() + std::chrono::milliseconds(m.confirm_timeout_ms);
      for (;;) {
        const AxisState s = mapped_axis(axis, mapped_axis_snapshot(axis, false), false);
        const bool home = &c == &m.axis.home;
        const bool taken = s.moving || s.homing || (before.in_position && !s.in_position) ||
                           (home ? (before.homed && !s.homed) : (c.target && s.in_position && std::abs(s.position - target) < 1e-3));
        if (taken) break;
        if (Clock::now() >= deadline) {
          if (home && !reply_lost) break;  // a home that finished at once; the caller waits for homed
          throw TurntableError(reply_lost ? Kind::Timeout : Kind::Protocol,
                               who + (reply_lost ? ": the start's reply was lost and, " : ": the stand answered the start but, ") +
                                   std::to_string(m.confirm_timeout_ms) + " ms on, shows no motion (position " +
                                   fmt(s.position / kDeg) + "°, done " + (s.in_position ? "set" : "clear") +
                                   ", not moving); fogcal does not repeat a start");
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    }
  }
  ++counters_.commands;
}

void ModbusTurntable::mapped_sequence_write(int axis, const std::vector<Write>& writes, const std::string& what) {
  const RegisterMap& m = *config_.map;
  const int o = m.axis_offsets[static_cast<std::size_t>(axis)];
  const std::vector<Run> runs = runs_of(writes, m.word_order);
  for (std::size_t i = 0; i + 1 < runs.size(); ++i)  // no new number in them: nothing happens yet
    transact(axis, what + " (" + describe_run(runs[i]) + ")", [&] { return send(link_.context(), runs[i]); });
  const Run& last = runs.back();
  const std::uint16_t before = mapped_ack_[static_cast<std::size_t>(axis)].value_or(0);
  const Field ack = at_axis(*m.axis.ack, o);
  sequenced_write(
      axis, what, before, [&] { return send(link_.context(), last); },
      [&] {
        Snapshot s;
        std::vector<std::pair<Table, std::pair<int, int>>> items;
        add(items, ack);
        mapped_read(items, s, axis, what + " (reading the acknowledge)", false);
        return s.at({ack.table, ack.address});
      });
  mapped_ack_[static_cast<std::size_t>(axis)] = static_cast<std::uint16_t>(before + 1);
}

}  // namespace fogcal::bench
