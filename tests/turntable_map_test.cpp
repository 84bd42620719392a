// Described register maps (docs/turntable-maps.md): the value codec in every type and word
// order, the map files shipped in benches/maps/, one-line errors naming the file and the field,
// and bench::ModbusTurntable driving fogcal-sim through a described map — the PLC-shaped map
// (`fogcal-sim --map`), and map v1 written as a described map against fogcal-sim's own stand.
#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <random>
#include <thread>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/modbus_turntable.hpp"
#include "fogcal/bench/turntable_map.hpp"
#include "input_error_of.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/wire/register_field.hpp"
#include "fogcal/wire/register_map.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "sim_process.hpp"
#include "wait_for.hpp"

namespace fogcal {
namespace {

using namespace wire::map;
using bench::InputError;
using wire::WordOrder;
using bench::ModbusTurntable;
using bench::TurntableError;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;
using units::kArcsec;
using units::kDeg;

const std::string kPlcMap = FOGCAL_SOURCE_DIR "/benches/maps/plc-indexer.toml";
const std::string kV1Map = FOGCAL_SOURCE_DIR "/benches/maps/fogcal-v1.toml";

TEST(RegisterMapCodec, EveryTypeAndWordOrderRoundTrips) {
  for (WordOrder o : {WordOrder::ABCD, WordOrder::CDAB, WordOrder::BADC, WordOrder::DCBA}) {
    for (const auto& [type, value] : std::vector<std::pair<Type, double>>{{Type::U16, 65535}, {Type::I16, -32768},
                                                                          {Type::U32, 4294967295.0}, {Type::I32, -2147483648.0},
                                                                          {Type::F32, -123.5}, {Type::F64, 1.0 / 3.0}}) {
      const Field f{Table::Holding, 0, type, 1.0, 0.0};
      const auto w = encode(f, value, o);
      ASSERT_TRUE(w) << to_string(type);
      ASSERT_EQ(static_cast<int>(w->size()), words(type));
      EXPECT_EQ(decode(f, w->data(), o), value) << to_string(type) << " " << wire::to_string(o);
    }
  }
}

TEST(RegisterMapCodec, AgreesWithTheMapV1CodecAndNamesTheBytes) {
  for (WordOrder o : {WordOrder::ABCD, WordOrder::CDAB, WordOrder::BADC, WordOrder::DCBA}) {
    const auto ours = *encode_raw(Type::F32, 123456.0, o);
    const auto v1 = wire::encode_f32(123456.0f, o);
    EXPECT_EQ(ours[0], v1[0]);
    EXPECT_EQ(ours[1], v1[1]);
  }
  // f64 1.0 is 0x3FF0 0000 0000 0000: ABCD most significant word first, CDAB least first,
  // BADC and DCBA with the bytes of each word swapped.
  EXPECT_EQ(*encode_raw(Type::F64, 1.0, WordOrder::ABCD), (std::vector<std::uint16_t>{0x3FF0, 0, 0, 0}));
  EXPECT_EQ(*encode_raw(Type::F64, 1.0, WordOrder::CDAB), (std::vector<std::uint16_t>{0, 0, 0, 0x3FF0}));
  EXPECT_EQ(*encode_raw(Type::F64, 1.0, WordOrder::BADC), (std::vector<std::uint16_t>{0xF03F, 0, 0, 0}));
  EXPECT_EQ(*encode_raw(Type::F64, 1.0, WordOrder::DCBA), (std::vector<std::uint16_t>{0, 0, 0, 0xF03F}));
}

// The chamber's fields and a stand's described map are one codec (wire/register_value.hpp): the
// same value, type, scale, offset and word order give the same registers, up to the edge of each
// type's range (a float's largest value too, which a separate map codec once refused).
TEST(RegisterMapCodec, TheChambersFieldsCodeAsTheMapsFields) {
  std::mt19937_64 rng(13);
  for (WordOrder o : {WordOrder::ABCD, WordOrder::CDAB, WordOrder::BADC, WordOrder::DCBA})
    for (Type type : {Type::U16, Type::I16, Type::U32, Type::I32, Type::F32}) {
      wire::RegisterField chamber;
      chamber.type = type;
      chamber.word_order = o;
      chamber.scale = 0.1;
      chamber.offset = -40.0;
      const Field map{Table::Holding, 0, type, 0.1, -40.0};
      std::uniform_real_distribution<double> raw(type == Type::U16 || type == Type::U32 ? 0.0 : -30000.0, 30000.0);
      // A raw 3.401e38: below a float's largest (3.40282e38), so an f32 takes it.
      std::vector<double> values{3.401e38 * 0.1 - 40.0, -1e300, 1e300};
      for (int i = 0; i < 50; ++i) values.push_back(raw(rng) * 0.1 - 40.0);
      for (double v : values) {
        const auto a = chamber.encode(v);
        const auto b = encode(map, v, o);
        ASSERT_EQ(a.has_value(), b.has_value()) << to_string(type) << " " << v;
        if (!a) continue;
        EXPECT_EQ(*a, *b) << to_string(type) << " " << wire::to_string(o) << " " << v;
        EXPECT_EQ(chamber.decode(a->data()), decode(map, b->data(), o));
      }
    }
  // The names are read in any case; a chamber's field is never f64.
  EXPECT_EQ(wire::parse_value_type("F64"), Type::F64);
  EXPECT_EQ(wire::parse_register_type("I32"), Type::I32);
  EXPECT_FALSE(wire::parse_register_type("f64"));
  EXPECT_EQ(wire::parse_word_order("cdab"), WordOrder::CDAB);
  EXPECT_EQ(wire::parse_register_access("RW"), wire::RegisterAccess::ReadWrite);
  EXPECT_STREQ(wire::to_string(Type::F64), "f64");
  EXPECT_STREQ(to_string(Table::Discrete), "discrete");
}

TEST(RegisterMapCodec, ScaleOffsetAndWhatDoesNotFit) {
  const Field milli{Table::Holding, 0, Type::I32, 0.001, 0.0};
  const auto w = encode(milli, -359.999, WordOrder::ABCD);
  ASSERT_TRUE(w);
  EXPECT_EQ(decode_raw(Type::I32, w->data(), WordOrder::ABCD), -359999.0);
  EXPECT_NEAR(decode(milli, w->data(), WordOrder::ABCD), -359.999, 1e-12);
  const Field shifted{Table::Holding, 0, Type::U16, 0.01, -100.0};  // 0 … 555.35 → −100 … 555.35
  EXPECT_EQ(decode_raw(Type::U16, encode(shifted, 0.0, WordOrder::ABCD)->data(), WordOrder::ABCD), 10000.0);
  EXPECT_FALSE(encode(milli, 3e6, WordOrder::ABCD));  // beyond an i32 of 0.001°
  EXPECT_FALSE(encode(milli, std::nan(""), WordOrder::ABCD));
  EXPECT_FALSE(encode_raw(Type::U16, -1, WordOrder::ABCD));
  EXPECT_FALSE(encode_raw(Type::F32, 1e39, WordOrder::ABCD));
}

TEST(TurntableMapFile, TheShippedMapsRead) {
  const RegisterMap plc = bench::load_turntable_map(kPlcMap);
  EXPECT_EQ(plc.name, "plc-indexer");
  EXPECT_EQ(plc.axis_offsets, (std::vector<int>{0, 100, 200}));
  EXPECT_EQ(plc.axis.position.table, Table::Input);
  EXPECT_EQ(plc.axis.position.type, Type::I32);
  EXPECT_DOUBLE_EQ(plc.axis.position.scale, 0.0001);
  EXPECT_FALSE(plc.axis.sequence);
  EXPECT_FALSE(plc.axis.rate.present);
  EXPECT_EQ(plc.axis.move.start.table, Table::Coil);
  EXPECT_EQ(plc.axis.move.pulse_ms, 20);
  EXPECT_FALSE(plc.axis.enable.pulse_ms);
  const RegisterMap v1 = bench::load_turntable_map(kV1Map);
  ASSERT_EQ(v1.identity.size(), 2u);
  EXPECT_EQ(v1.identity[0].value, wire::stand::kMagic);
  ASSERT_TRUE(v1.axis.sequence);
  EXPECT_EQ(v1.axis.sequence->address, wire::stand::reg::kCommandSeq);
  EXPECT_EQ(v1.axis.position.address, wire::stand::reg::kActualPosition);
  EXPECT_EQ(v1.axis.in_position->bit, 2);
  const bench::BenchFile b = bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim-plc.toml");
  ASSERT_TRUE(b.turntable.map);
  EXPECT_EQ(b.turntable.map->name, "plc-indexer");
  EXPECT_FALSE(bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim.toml").turntable.map);  // map v1, built in
  // A run keeps the bench text with the map inline: it reads alone, without the map file.
  const std::string kept = bench::self_contained_bench_text(FOGCAL_SOURCE_DIR "/benches/sim-plc.toml");
  const bench::BenchFile again = bench::parse_bench(kept, "runs.db (bench file of run 1)");
  ASSERT_TRUE(again.turntable.map);
  EXPECT_EQ(again.turntable.map->name, "plc-indexer");
  EXPECT_EQ(again.turntable.map->axis.move.pulse_ms, 20);
  EXPECT_DOUBLE_EQ(again.turntable.map->axis.position.scale, 0.0001);
  EXPECT_EQ(again.name, b.name);
  const std::string plain = FOGCAL_SOURCE_DIR "/benches/sim.toml";
  EXPECT_EQ(bench::self_contained_bench_text(plain).substr(0, 30), std::string("# fogcal-sim, the simulated stand").substr(0, 30));
}

std::string error_of(const std::string& text, const std::string& source = "m.toml") {
  return test::input_error_of([&] { bench::parse_turntable_map(text, source); }, text);
}

const char* kMinimal = R"(name = "t"
[axis]
position = { table = "input", address = 0, type = "i32", scale = 0.001 }
in_position = { table = "discrete", address = 0 }
soft_limit_min_deg = -10
soft_limit_max_deg = 370
max_velocity_deg_per_s = 20
max_acceleration_deg_per_s2 = 40
[axis.move]
target = { address = 0, type = "i32", scale = 0.001 }
start = { table = "coil", address = 0, value = 1 }
[axis.stop]
start = { table = "coil", address = 1, value = 1 }
)";

TEST(TurntableMapFile, AMinimalMapReadsAndEveryMistakeIsOneLineNamingTheField) {
  const RegisterMap m = bench::parse_turntable_map(kMinimal, "m.toml");
  EXPECT_EQ(m.axis.move.target->table, Table::Holding);  // the default table
  EXPECT_EQ(m.axis.max_velocity.constant, 20.0);
  auto with = [](const std::string& from, const std::string& to) {
    std::string t = kMinimal;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  const std::vector<std::pair<std::string, std::string>> cases = {
      {with("type = \"i32\", scale = 0.001 }\nin_", "type = \"i64\" }\nin_"), "m.toml:3: axis.position.type: must be u16, i16, u32, i32, f32 or f64"},
      {with("{ table = \"discrete\", address = 0 }", "{ table = \"discrete\", address = 0, bit = 3 }"),
       "m.toml:4: axis.in_position.bit: a discrete is one bit: no bit number"},
      {with("in_position = { table = \"discrete\", address = 0 }", "in_position = { table = \"input\", address = 5 }"),
       "m.toml:4: axis.in_position.bit: missing: which bit (0-15) of the input register"},
      {with("start = { table = \"coil\", address = 0, value = 1 }", "start = { table = \"discrete\", address = 0, value = 1 }"),
       "m.toml:11: axis.move.start.table: a discrete cannot be written"},
      {with("start = { table = \"coil\", address = 0, value = 1 }", "start = { table = \"coil\", address = 0, value = 2 }"),
       "m.toml:11: axis.move.start.value: a coil is written 0 or 1"},
      {with("target = { address = 0,", "target = { table = \"input\", address = 0,"),
       "m.toml:10: axis.move.target.table: a setpoint must be a holding register"},
      {with("position = { table = \"input\", address = 0,", "position = { table = \"input\", address = 65535,"),
       "m.toml:3: axis.position.address: must be an integer from 0 to 65534, got 65535"},
      {with("[axis.stop]\nstart = { table = \"coil\", address = 1, value = 1 }\n", ""), "m.toml:2: axis.stop: missing: how an axis is stopped"},
      {with("max_velocity_deg_per_s = 20", "max_velocity_deg_per_s = 0"), "m.toml:7: axis.max_velocity_deg_per_s: must be positive"},
      {with("name = \"t\"", "name = \"t\"\naxis_offsets = [0, 65535]"),
       "m.toml:2: axis_offsets: axis offset 65535 puts [axis] address 1 at 65536, beyond 65535"},
      {with("[axis.stop]", "[axis.jog]\nstart = { address = 9, value = 1 }\n[axis.stop]"), "m.toml:12: axis.jog: unknown field"},
      {with("name = \"t\"\n", ""), "m.toml:1: name: missing"},
  };
  for (const auto& [text, want] : cases) EXPECT_EQ(error_of(text), want);
}

TEST(TurntableMapFile, TheBenchFileNamesTheMapOrHoldsItInline) {
  const std::string head = "[bench]\nname = \"b\"\n[site]\nlatitude_deg = 30\nheight_m = 0\n"
                           "[probe]\nuri = \"tcp://127.0.0.1:4001\"\n[turntable]\nuri = \"tcp://127.0.0.1:1502\"\naxes = 1\n";
  auto error = [&](const std::string& tail) {
    return test::input_error_of([&] { bench::parse_bench(head + tail, "b.toml"); }, tail);
  };
  EXPECT_FALSE(bench::parse_bench(head + "map = \"fogcal-v1\"\n", "b.toml").turntable.map);
  EXPECT_EQ(error("map = \"nowhere.toml\"\n"),
            "b.toml:11: turntable.map: no register map file 'nowhere.toml' (a file relative to the bench file, or \"fogcal-v1\")");
  EXPECT_EQ(error("map = 3\n"), "b.toml:11: turntable.map: must be a file name, \"fogcal-v1\", or a table [turntable.map]");
  // The inline map's tables are [turntable.map.axis] …
  std::string text = kMinimal;
  for (const std::string t : {"[axis.move]", "[axis.stop]", "[axis]"})
    text.replace(text.find(t), t.size(), "[turntable.map." + t.substr(1));
  const bench::BenchFile b = bench::parse_bench(head + "[turntable.map]\n" + text, "b.toml");
  ASSERT_TRUE(b.turntable.map);
  EXPECT_EQ(b.turntable.map->source, "b.toml [turntable.map]");
  std::string bad = text;
  bad.replace(bad.find("scale = 0.001 }\nin_"), 5, "scole");
  EXPECT_EQ(error("[turntable.map]\n" + bad), "b.toml:14: turntable.map.axis.position.scole: unknown field");
}

using test::wait_for;

bench::TurntableConfig config_for(test::SimProcess& sim, const std::string& map) {
  bench::TurntableConfig c;
  c.name = "sim";
  c.uri = "tcp://" + sim.endpoints["modbus_tcp"].get<std::string>();
  c.timeout = 200ms;
  c.backoff = 20ms;
  c.reconnect_attempts = 10;
  c.map = bench::load_turntable_map(map);
  return c;
}

std::vector<std::string> sim_args(std::vector<std::string> extra = {}) {
  std::vector<std::string> a = {"--time-scale", "100", "--noise", "none", "--seed", "3"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

TEST(MappedTurntable, PlcIndexerHomesMovesAndSaysWhatItCannotGuarantee) {
  test::SimProcess sim(sim_args({"--map", kPlcMap}));
  ModbusTurntable t(config_for(sim, kPlcMap));
  std::vector<std::string> events;
  t.set_event_sink([&](const std::string& line) { events.push_back(line); });
  EXPECT_NE(t.describe().find(" map 'plc-indexer'"), std::string::npos);
  t.connect();
  std::string said;
  for (const auto& e : events) said += e + "\n";
  for (const char* gap : {"no command sequence number", "no rate mode", "no watchdog", "no raw encoder counts",
                          "no identity registers", "no moving bit: an axis is taken as moving while its velocity"})
    EXPECT_NE(said.find(gap), std::string::npos) << gap << " in\n" << said;
  EXPECT_NEAR(t.limits(1).min, -10.0 * kDeg, 1e-9);  // read from the PLC's input registers
  EXPECT_NEAR(t.limits(0).max_rate, 20.0 * kDeg, 1e-6);
  EXPECT_EQ(t.counts_per_rev(), 0u);
  for (int a = 0; a < 3; ++a) {
    EXPECT_FALSE(t.read_state().axes[a].homed);
    t.enable(a);
    t.home(a);
  }
  ASSERT_TRUE(wait_for([&] {
    const auto s = t.read_state();
    return s.axes[0].homed && s.axes[1].homed && s.axes[2].homed;
  }));
  t.move_to(0, 360.0 * kDeg, 10.0 * kDeg, 20.0 * kDeg);  // a turn, as a position move
  EXPECT_TRUE(t.read_state().axes[0].moving);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[0].in_position; }, 10000ms));
  const auto s = t.read_state().axes[0];
  EXPECT_FALSE(s.moving);
  EXPECT_NEAR(s.position, 360.0 * kDeg, 30.0 * kArcsec);
  EXPECT_NEAR(sim.status()["axes"][0]["position_deg"].get<double>(), 360.0, 30.0 / 3600.0);
  EXPECT_THROW(t.run_at(0, 10.0 * kDeg), TurntableError);  // no rate mode in the map
  // A target the PLC refuses (outside its soft limits) is refused, with the setpoint unchanged
  // on the axis: nothing moves.
  try {
    t.move_to(1, 200.0 * kDeg);
    ADD_FAILURE() << "a move beyond the soft limit was not refused";
  } catch (const TurntableError& e) {
    EXPECT_EQ(e.kind(), TurntableError::Kind::Refused) << e.what();
  }
  t.stop(0);
}

TEST(MappedTurntable, MapV1WrittenAsADescribedMapDrivesTheMapV1Stand) {
  test::SimProcess sim(sim_args());
  auto c = config_for(sim, kV1Map);
  c.watchdog_ms = 2000;
  ModbusTurntable t(c);
  t.connect();
  EXPECT_EQ(t.counts_per_rev(), 1u << 24);
  EXPECT_EQ(sim.status()["axes"].size(), 3u);
  t.enable(2);
  t.home(2);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[2].homed; }));
  ASSERT_EQ(sim.control("modbus-drop 1"), "ok");  // a command lost: repeated with the same number
  t.move_to(2, 20.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[2].in_position; }));
  const auto s = t.read_state().axes[2];
  EXPECT_NEAR(s.position, 20.0 * kDeg, 30.0 * kArcsec);
  EXPECT_NEAR(s.encoder_counts / double(1u << 24) * 2.0 * units::kPi, s.position, 1e-5);
  t.run_at(2, -10.0 * kDeg, 20.0 * kDeg);
  ASSERT_TRUE(wait_for([&] { return t.read_state().axes[2].rate_stable; }));
  t.stop(2);
  ASSERT_TRUE(wait_for([&] { return !t.read_state().axes[2].moving; }));
  // A wrong identity: the PLC map's stand is not the one map v1 describes.
  test::SimProcess plc(sim_args({"--map", kPlcMap}));
  ModbusTurntable wrong(config_for(plc, kV1Map));
  try {
    wrong.connect();
    ADD_FAILURE() << "connected to the wrong stand";
  } catch (const TurntableError& e) {
    EXPECT_EQ(e.kind(), TurntableError::Kind::Protocol);
    EXPECT_NE(std::string(e.what()).find("identity 1 holding register at 0 reads 0, the map says 61642"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace fogcal
