// Fuzz target: the bench file reader, bench::parse_bench (docs/bench-file.md). Input: the file.
//
// Properties:
//  1. It returns a bench or throws bench::InputError with one line naming the file; never another
//     exception and no crash.
//  2. A returned bench holds only what the bench-file page allows: a name; latitude −90…90°,
//     height −1000…10000 m, surveyed gravity 9.7…9.9 m/s²; a tcp:// or rtu:// stand and a
//     tcp:// or serial:// probe; unit id 0–247, 1 or 3 axes, timeout 10–60000 ms, retries 0–20,
//     reconnect attempts 1–100, poll 1–1000 ms, units per degree > 0; travel limits min < max;
//     a whole probe rate of 1–65535 Hz; noise values finite and ≥ 0; simulator axes 1 or 3.
//     A [chamber]: a tcp:// or rtu:// link, min set point < max, both −100…300 °C, ramp 0.01…100
//     °C/min; each described register inside the 16-bit address space, the set point, run and
//     ramp writable holding registers, the air temperature and alarm readable, run and alarm of
//     an integer type, scales nonzero and finite, the limits encodable in the set point's
//     register, run and stop values different and encodable.
//  3. Reading the same text twice gives the same name, URIs, latitude, axes, rate and faults.
#include <cmath>
#include <string>
#include <vector>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/model/units.hpp"
#include "fuzz_reader.hpp"

namespace bench = fogcal::bench;

namespace {

using fogcal::fuzz::in;
using fogcal::units::kDeg;

/// 4. An inline [turntable.map] (docs/turntable-maps.md) has a name, an offset for every axis,
///    a position, a done bit, a move with a target and a stop, non-zero scales, every address
///    (moved by every offset) inside 0…65535, and coils written only 0 or 1.
void check_map(const fogcal::wire::map::RegisterMap& m, int axes) {
  using namespace fogcal::wire::map;
  FUZZ_CHECK(!m.name.empty());
  FUZZ_CHECK(static_cast<int>(m.axis_offsets.size()) >= axes && m.axis_offsets.size() <= 3);
  FUZZ_CHECK(m.axis.in_position && m.axis.move.present && m.axis.move.target && m.axis.stop.present);
  for (const int o : m.axis_offsets) {
    for (const auto* f : {&m.axis.position, &*m.axis.move.target}) {
      FUZZ_CHECK(f->scale != 0.0 && std::isfinite(f->scale) && std::isfinite(f->offset));
      FUZZ_CHECK(f->address >= 0 && f->end() + o <= 65536);
    }
    FUZZ_CHECK(m.axis.in_position->address >= 0 && m.axis.in_position->address + o <= 65535);
    for (const Command* c : {&m.axis.move, &m.axis.stop}) {
      FUZZ_CHECK(writable(c->start.table) && c->start.address + o <= 65535);
      if (c->start.table == Table::Coil) FUZZ_CHECK(c->start.value == 0.0 || c->start.value == 1.0);
    }
  }
}

void check_bench(const bench::BenchFile& b) {
  FUZZ_CHECK(!b.name.empty());
  FUZZ_CHECK(in(b.site.latitude, -90.0 * kDeg, 90.0 * kDeg));
  FUZZ_CHECK(in(b.site.height, -1000.0, 10000.0));
  if (b.site.surveyed_gravity) FUZZ_CHECK(in(*b.site.surveyed_gravity, 9.7, 9.9));

  const bench::TurntableConfig& t = b.turntable;
  FUZZ_CHECK(t.protocol == "modbus");
  FUZZ_CHECK(t.uri.starts_with("tcp://") || t.uri.starts_with("rtu://"), t.uri);
  FUZZ_CHECK(t.unit_id >= 0 && t.unit_id <= 247);
  FUZZ_CHECK(t.axes == 1 || t.axes == 3);
  FUZZ_CHECK(t.timeout.count() >= 10 && t.timeout.count() <= 60000);
  FUZZ_CHECK(t.retries >= 0 && t.retries <= 20);
  FUZZ_CHECK(t.backoff.count() >= 1);
  FUZZ_CHECK(t.reconnect_attempts >= 1 && t.reconnect_attempts <= 100);
  FUZZ_CHECK(t.poll.count() >= 1 && t.poll.count() <= 1000);
  FUZZ_CHECK(t.global_base >= 0 && t.global_base <= 65535 - 11);
  for (int a = 0; a < t.axes; ++a) FUZZ_CHECK(t.axis_base[a] >= 0 && t.axis_base[a] <= 65505);
  FUZZ_CHECK(std::isfinite(t.units_per_deg) && t.units_per_deg > 0.0);
  for (int a = 0; a < 3; ++a) {
    FUZZ_CHECK(t.travel[a].min < t.travel[a].max);
    FUZZ_CHECK(!std::isnan(t.travel[a].min) && !std::isnan(t.travel[a].max));
    if (a >= t.axes) FUZZ_CHECK(std::isinf(t.travel[a].min) && std::isinf(t.travel[a].max), "travel of a missing axis");
  }
  if (t.map) check_map(*t.map, t.axes);

  const bench::ProbeConfig& p = b.probe;
  FUZZ_CHECK(p.uri.starts_with("tcp://") || p.uri.starts_with("serial://"), p.uri);
  FUZZ_CHECK(in(p.sample_rate_hz, 1.0, 65535.0) && p.sample_rate_hz == std::floor(p.sample_rate_hz));
  FUZZ_CHECK(p.command_timeout.count() >= 10 && p.frame_timeout.count() >= 10);
  if (p.noise) {
    FUZZ_CHECK(p.noise->sample_period == 1.0 / p.sample_rate_hz);
    for (int i = 0; i < 3; ++i) {
      const auto& g = p.noise->gyro[i];
      const auto& a = p.noise->accel[i];
      for (double v : {g.quantization, g.angle_random_walk, g.bias_instability, g.rate_random_walk, g.rate_ramp,
                       a.white, a.bias_instability})
        FUZZ_CHECK(std::isfinite(v) && v >= 0.0);
    }
  }
  if (b.chamber) {
    const bench::ChamberConfig& c = *b.chamber;
    FUZZ_CHECK(c.uri.starts_with("tcp://") || c.uri.starts_with("rtu://"), c.uri);
    FUZZ_CHECK(in(c.min_set_point_degc, -100.0, 300.0) && in(c.max_set_point_degc, -100.0, 300.0));
    FUZZ_CHECK(c.min_set_point_degc < c.max_set_point_degc);
    FUZZ_CHECK(in(c.max_ramp_degc_per_min, 0.01, 100.0));
    std::vector<const fogcal::wire::RegisterField*> fields = {&c.set_point, &c.air_temperature, &c.run, &c.alarm};
    if (c.ramp) fields.push_back(&*c.ramp);
    for (const auto* f : fields) {
      FUZZ_CHECK(f->address >= 0 && f->address + f->width() <= 65536);
      FUZZ_CHECK(std::isfinite(f->scale) && f->scale != 0.0 && std::isfinite(f->offset));
    }
    for (const auto* f : {&c.set_point, &c.run}) FUZZ_CHECK(f->writable(), "a written field is a writable holding register");
    if (c.ramp) FUZZ_CHECK(c.ramp->writable());
    FUZZ_CHECK(c.air_temperature.readable() && c.alarm.readable());
    FUZZ_CHECK(c.run.type != fogcal::wire::RegisterType::F32 && c.alarm.type != fogcal::wire::RegisterType::F32);
    FUZZ_CHECK(c.set_point.encode(c.min_set_point_degc).has_value() && c.set_point.encode(c.max_set_point_degc).has_value());
    FUZZ_CHECK(c.run_value != c.stop_value && c.run.encode(c.run_value).has_value() && c.run.encode(c.stop_value).has_value());
  }
  if (b.simulator.stand_axes) FUZZ_CHECK(*b.simulator.stand_axes == 1 || *b.simulator.stand_axes == 3);
  if (b.simulator.time_scale) FUZZ_CHECK(in(*b.simulator.time_scale, 0.01, 10000.0));
  if (b.simulator.noise)
    FUZZ_CHECK(*b.simulator.noise == "none" || *b.simulator.noise == "default" || *b.simulator.noise == "table1");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::string source = "fuzz.toml";
  bench::BenchFile b;
  if (!fogcal::fuzz::reads_or_refuses(source, [&] { b = bench::parse_bench(text, source); })) return 0;
  check_bench(b);
  const bench::BenchFile again = bench::parse_bench(text, source);
  FUZZ_CHECK(again.name == b.name && again.turntable.uri == b.turntable.uri && again.probe.uri == b.probe.uri &&
             again.site.latitude == b.site.latitude && again.turntable.axes == b.turntable.axes &&
             again.probe.sample_rate_hz == b.probe.sample_rate_hz && again.simulator.faults == b.simulator.faults &&
             again.chamber.has_value() == b.chamber.has_value());
  return 0;
}
