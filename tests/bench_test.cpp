// Plan files: the default plan, and one-line errors naming file, line and field. Probe truth files:
// what they may hold.
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "fogcal/bench/plan_file.hpp"
#include "input_error_of.hpp"
#include "fogcal/bench/truth_file.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"

namespace {

using namespace fogcal;

TEST(PlanFile, DefaultPlanIsSixPositionsTwentyFourPointsAndSixTurns) {
  const calib::Plan p = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  EXPECT_EQ(p.name, "six-position-24");
  EXPECT_EQ(p.static_count(), 24u);
  EXPECT_EQ(p.turn_count(), 6u);
  const auto& first = std::get<calib::StaticStep>(p.steps.front());
  EXPECT_EQ(first.up, model::UpAxis::PlusX);
  EXPECT_EQ(first.dwell_frames, 600u);
  EXPECT_DOUBLE_EQ(first.settle, 2.0);
  const auto& turn = std::get<calib::TurnStep>(p.steps[4]);
  EXPECT_EQ(turn.up, model::UpAxis::PlusX);
  EXPECT_DOUBLE_EQ(turn.angle, 2.0 * units::kPi);
  EXPECT_DOUBLE_EQ(std::get<calib::TurnStep>(p.steps[5]).angle, -2.0 * units::kPi);
  EXPECT_NEAR(turn.rate, 10.0 * units::kDeg, 1e-15);
}

const char* kGood = R"(
[plan]
name = "p"
dwell_frames = 10
[turns]
rate_deg_per_s = 10
accel_deg_per_s2 = 10
[[position]]
up = "+Z"
headings_deg = [0, 90]
turns = true
[[position]]
up = "-Z"
headings_deg = [45]
dwell_frames = 20
)";

TEST(PlanFile, PerPositionOverridesAndOrder) {
  const calib::Plan p = bench::parse_plan(kGood, "good.toml");
  ASSERT_EQ(p.steps.size(), 5u);
  EXPECT_NEAR(std::get<calib::StaticStep>(p.steps[1]).heading, 90.0 * units::kDeg, 1e-15);
  EXPECT_TRUE(std::holds_alternative<calib::TurnStep>(p.steps[2]));
  EXPECT_EQ(std::get<calib::StaticStep>(p.steps[4]).dwell_frames, 20u);
  EXPECT_EQ(std::get<calib::TurnStep>(p.steps[2]).margin_frames, 10u);
}

std::string error_of(const std::string& text) {
  return test::input_error_of([&] { bench::parse_plan(text, "bad.toml"); }, text);
}

TEST(PlanFile, ErrorsNameFileLineAndField) {
  struct Case {
    std::string text, expected;
  } cases[] = {
      {"[plan]\nname = \"p\"\ndwell_frames = 0\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n",
       "bad.toml:3: plan.dwell_frames: must be an integer from 1"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+W\"\nheadings_deg = [0]\n",
       "bad.toml:5: position[0].up: must be one of"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\ndwel = 3\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n",
       "bad.toml:4: plan.dwel: unknown field"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n[extra]\n",
       "bad.toml:7: extra: unknown field"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\nturns = true\n",
       "bad.toml:7: position[0].turns: is true but the plan has no [turns] table"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0, \"north\"]\n",
       "bad.toml:6: position[0].headings_deg: each heading must be"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n", "bad.toml:1: position: missing"},
      {"[plan\nname = 3\n", "bad.toml:1: "},
      {"[plan]\nname = \"p\"\nsettle_s = -1\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n",
       "bad.toml:3: plan.settle_s: must be between 0 and 3600, got -1"},
  };
  for (const Case& c : cases) {
    const std::string e = error_of(c.text);
    EXPECT_EQ(e.rfind(c.expected, 0), 0u) << "got: " << e << "\nexpected to start with: " << c.expected;
    EXPECT_EQ(e.find('\n'), std::string::npos) << "error is not one line: " << e;
  }
}

// [[temperature]] set points (docs/plan-format.md §Temperatures): the position plan once at each,
// in order, each stage with its own soak criterion.
TEST(PlanFile, TemperatureSetPointsRunThePositionPlanAtEach) {
  const calib::Plan p = bench::parse_plan(
      "[plan]\nname = \"t\"\ndwell_frames = 5\n[turns]\nrate_deg_per_s = 10\naccel_deg_per_s2 = 10\n"
      "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n"
      "[[temperature]]\nset_point_degc = 25\n[[temperature]]\nset_point_degc = 85\nstable_min = 20\ntimeout_min = 600\n"
      "within_degc = 0.5\n[[position]]\nup = \"+X\"\nheadings_deg = [0, 90]\nturns = true\n",
      "t.toml");
  ASSERT_EQ(p.temperatures.size(), 2u);
  ASSERT_EQ(p.steps.size(), 8u);  // (2 points + 2 turns) at each set point
  EXPECT_EQ(p.temperatures[0].set_point_degc, 25.0);
  EXPECT_EQ(p.temperatures[0].first_step, 0u);
  EXPECT_DOUBLE_EQ(p.temperatures[0].stable_rate, 0.05 / 60.0);
  EXPECT_DOUBLE_EQ(p.temperatures[0].stable_for, 600.0);
  EXPECT_DOUBLE_EQ(p.temperatures[0].timeout, 240.0 * 60.0);  // the default: 4 h, or 4 × stable_min
  EXPECT_EQ(p.temperatures[1].first_step, 4u);
  EXPECT_DOUBLE_EQ(p.temperatures[1].stable_for, 1200.0);
  EXPECT_DOUBLE_EQ(p.temperatures[1].timeout, 36000.0);
  EXPECT_EQ(p.temperatures[0].within, std::numeric_limits<double>::infinity());  // no distance criterion unless given
  EXPECT_EQ(p.temperatures[1].within, 0.5);
  for (std::size_t i = 0; i < 8; ++i) EXPECT_EQ(p.temperature_of(i), i < 4 ? 0 : 1);
  EXPECT_TRUE(std::holds_alternative<calib::TurnStep>(p.steps[7]));
  EXPECT_EQ(std::get<calib::StaticStep>(p.steps[5]).heading, std::get<calib::StaticStep>(p.steps[1]).heading);
  EXPECT_EQ(bench::parse_plan("[plan]\nname = \"t\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n", "t")
                .temperature_of(0),
            -1);
}

// `[temperature_model] dependent` names coefficients or whole blocks; the plan keeps their layout
// indices in layout order whatever the order named; no table: empty (the fit's default).
TEST(PlanFile, TemperatureModelNamesTheDependentCoefficients) {
  const std::string head = "[plan]\nname = \"t\"\ndwell_frames = 5\n[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n"
                           "[[temperature]]\nset_point_degc = 25\n[[temperature]]\nset_point_degc = 85\n"
                           "[[position]]\nup = \"+X\"\nheadings_deg = [0]\n";
  EXPECT_TRUE(bench::parse_plan(head, "t.toml").temperature_dependent.empty());
  const calib::Plan p =
      bench::parse_plan(head + "[temperature_model]\ndependent = [\"gyro.z.bias\", \"accel.scale_error\", \"accel.x.bias\"]\n", "t.toml");
  std::vector<std::string> names;
  for (int c : p.temperature_dependent) names.push_back(model::coefficient_name(c));
  EXPECT_EQ(names, (std::vector<std::string>{"accel.x.bias", "accel.x.scale_error", "accel.y.scale_error",
                                             "accel.z.scale_error", "gyro.z.bias"}));
  std::vector<int> defaults;
  for (const char* block : {"accel.bias", "accel.scale_error", "gyro.bias", "gyro.scale_error"})
    for (int c : bench::parse_plan(head + "[temperature_model]\ndependent = [\"" + block + "\"]\n", "t.toml").temperature_dependent)
      defaults.push_back(c);
  EXPECT_EQ(defaults, model::default_temperature_dependent());  // the four blocks are the default

  const auto error_of = [&](const std::string& text) {
    try {
      bench::parse_plan(text, "bad.toml");
    } catch (const bench::InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(error_of(head + "[temperature_model]\ndependent = [\"gyro.bias\", \"gyro.y.bias\"]\n"),
            "bad.toml:15: temperature_model.dependent[1]: 'gyro.y.bias' names gyro.y.bias again");
  EXPECT_EQ(error_of(head + "[temperature_model]\ndependent = [\"gyro.w.bias\"]\n"),
            "bad.toml:15: temperature_model.dependent[0]: 'gyro.w.bias' is not a coefficient (e.g. \"gyro.z.bias\") or a block of "
            "them (e.g. \"accel.scale_error\")");
  EXPECT_EQ(error_of(head + "[temperature_model]\ndependent = [\"accel.misalign\"]\n"),
            "bad.toml:15: temperature_model.dependent[0]: 'accel.misalign' cannot depend on temperature in the probe's file: only "
            "accelerometer and gyro bias and scale error can (docs/coefficient-file.md §Temperature section)");
  EXPECT_EQ(error_of(head + "[temperature_model]\ndependent = [25]\n"), "bad.toml:15: temperature_model.dependent[0]: must be a string");
  EXPECT_EQ(error_of(head + "[temperature_model]\ndependent = []\n").rfind("bad.toml:15: temperature_model.dependent: must be a non-empty array", 0), 0u);
  EXPECT_EQ(error_of(head + "[temperature_model]\ndegree = 2\n"), "bad.toml:15: temperature_model.degree: unknown field");
  EXPECT_EQ(error_of("[plan]\nname = \"t\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n"
                     "[temperature_model]\ndependent = [\"gyro.bias\"]\n"),
            "bad.toml:7: temperature_model: is given but the plan has no [[temperature]] set points");
}

TEST(PlanFile, TemperatureErrorsNameFileLineAndField) {
  const std::string head = "[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n";
  struct Case {
    std::string text, expected;
  } cases[] = {
      {head + "[[temperature]]\nset_point_degc = 25\n",
       "bad.toml:7: soak: missing: a plan with [[temperature]] set points needs a [soak] table"},
      {head + "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n", "bad.toml:7: soak: is given but the plan has no [[temperature]]"},
      {head + "[soak]\nrate_degc_per_min = 0.05\n[[temperature]]\nset_point_degc = 25\n", "bad.toml:7: soak.stable_min: missing"},
      {head + "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n[[temperature]]\nset_point_degc = 400\n",
       "bad.toml:11: temperature[0].set_point_degc: must be between -100 and 300, got 400"},
      {head + "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n[[temperature]]\nset_point = 25\n",
       "bad.toml:11: temperature[0].set_point: unknown field"},
      {head + "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n[[temperature]]\nset_point_degc = 25\ntimeout_min = 5\n",
       "bad.toml:12: temperature[0].timeout_min: must be longer than stable_min (10 min)"},
      {head + "[soak]\nrate_degc_per_min = 0\nstable_min = 10\n[[temperature]]\nset_point_degc = 25\n",
       "bad.toml:8: soak.rate_degc_per_min: must be between 0.0001 and 10, got 0"},
      {head + "[soak]\nrate_degc_per_min = 0.1\nwithin_degc = 0\nstable_min = 10\n[[temperature]]\nset_point_degc = 25\n",
       "bad.toml:9: soak.within_degc: must be between 0.001 and 100, got 0"},
      {"temperature = 25\n" + head + "[soak]\nrate_degc_per_min = 1\nstable_min = 10\n",
       "bad.toml:1: temperature: must be a non-empty array of tables ([[temperature]])"},
      {"[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nrecord = { frames = 100 }\n"
       "[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n[[temperature]]\nset_point_degc = 25\n",
       "bad.toml:10: temperature: a plan with temperature set points has no noise records"},
  };
  for (const Case& c : cases) {
    const std::string e = error_of(c.text);
    EXPECT_EQ(e.rfind(c.expected, 0), 0u) << "got: " << e << "\nexpected to start with: " << c.expected;
  }
  // 60 positions of 5 headings at 2 set points: 600 steps, more than 500.
  std::string big = "[plan]\nname = \"p\"\ndwell_frames = 5\n[soak]\nrate_degc_per_min = 0.05\nstable_min = 10\n"
                    "[[temperature]]\nset_point_degc = 25\n[[temperature]]\nset_point_degc = 45\n";
  for (int k = 0; k < 60; ++k) big += "[[position]]\nup = \"+X\"\nheadings_deg = [0, 1, 2, 3, 4]\n";
  EXPECT_EQ(error_of(big).rfind("bad.toml:9: temperature[1]: the plan has 600 steps by this set point", 0), 0u) << error_of(big);
}

TEST(PlanFile, RecordStepsForNoiseAnalysis) {
  const calib::Plan p = bench::parse_plan(R"(
[plan]
name = "p"
sample_rate_hz = 100
settle_s = 2
dwell_frames = 10
[[position]]
up = "+Z"
headings_deg = [30, 90]
record = { duration_s = 3600, label = "noise-z" }
[[position]]
up = "-X"
headings_deg = [0]
[position.record]
frames = 5000
heading_deg = 45
settle_s = 60
)",
                                          "rec.toml");
  ASSERT_EQ(p.steps.size(), 5u);
  EXPECT_EQ(p.record_count(), 2u);
  EXPECT_EQ(p.static_count(), 3u);
  EXPECT_EQ(p.turn_count(), 0u);
  const auto& a = std::get<calib::RecordStep>(p.steps[2]);  // after the position's static points
  EXPECT_EQ(a.up, model::UpAxis::PlusZ);
  EXPECT_EQ(a.frames, 360000u);
  EXPECT_NEAR(a.heading, 30.0 * units::kDeg, 1e-15);  // default: the position's first heading
  EXPECT_DOUBLE_EQ(a.settle, 2.0);                    // default: the position's settle
  EXPECT_EQ(a.label, "noise-z");
  const auto& b = std::get<calib::RecordStep>(p.steps[4]);
  EXPECT_EQ(b.up, model::UpAxis::MinusX);
  EXPECT_EQ(b.frames, 5000u);
  EXPECT_NEAR(b.heading, 45.0 * units::kDeg, 1e-15);
  EXPECT_DOUBLE_EQ(b.settle, 60.0);
  EXPECT_EQ(b.label, "record-1");
}

TEST(PlanFile, RecordStepErrors) {
  const std::string head = "[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [0]\n";
  struct Case {
    std::string record, expected;
  } cases[] = {
      {"record = { frames = 100, lenght = 3 }", "bad.toml:7: position[0].record.lenght: unknown field"},
      {"record = { label = \"x\" }", "bad.toml:7: position[0].record: give exactly one of frames and duration_s"},
      {"record = { frames = 10, duration_s = 1 }", "bad.toml:7: position[0].record: give exactly one of"},
      {"record = { frames = 4 }", "bad.toml:7: position[0].record.frames: must be an integer from 8 to 100000000, got 4"},
      {"record = { duration_s = 0.2 }", "bad.toml:7: position[0].record.duration_s: must give 8 to 100000000 frames"},
      {"record = { frames = 100, heading_deg = 800 }", "bad.toml:7: position[0].record.heading_deg: must be between -720"},
      {"record = { frames = 100, label = \"a b\" }", "bad.toml:7: position[0].record.label: must be 1–64 characters"},
      {"record = 3", "bad.toml:7: position[0].record: must be a table"},
  };
  for (const Case& c : cases) {
    const std::string e = error_of(head + c.record + "\n");
    EXPECT_EQ(e.rfind(c.expected, 0), 0u) << "got: " << e << "\nexpected to start with: " << c.expected;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
  const std::string twice = head + "record = { frames = 100, label = \"n\" }\n[[position]]\nup = \"-X\"\nheadings_deg = [0]\n" +
                            "record = { frames = 100, label = \"n\" }\n";
  EXPECT_EQ(error_of(twice).rfind("bad.toml:11: position[1].record.label: 'n' is used by an earlier record", 0), 0u)
      << error_of(twice);
}

// Found by fuzz/plan_file_fuzz.cpp (corpus: toml-error-quotes-a-newline): the TOML library's
// message quotes what it saw, newline included, so the error was two lines; and a quoted value
// may hold any control character. InputError shows them escaped.
TEST(PlanFile, ErrorsStayOneLineWhateverTheInputHolds) {
  const std::string e = error_of("[plan]\nname = \"p\"\ndwell_frames = tr\n");
  EXPECT_EQ(e.rfind("bad.toml:3: ", 0), 0u) << e;
  EXPECT_EQ(e.find_first_of("\r\n"), std::string::npos) << e;
  EXPECT_EQ(bench::InputError("f:1: up: must be one of +X..., got '+X\r\n\x01\tz'").what(),
            std::string("f:1: up: must be one of +X..., got '+X\\r\\n\\x01\tz'"));
}

// A position may be a noise record only; without a record it needs headings.
TEST(PlanFile, APositionWithARecordNeedsNoHeadings) {
  const calib::Plan p = bench::parse_plan(
      "[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+Z\"\nrecord = { frames = 100 }\n"
      "[[position]]\nup = \"-Z\"\nheadings_deg = []\nrecord = { frames = 50, heading_deg = 90 }\n",
      "rec.toml");
  ASSERT_EQ(p.steps.size(), 2u);
  EXPECT_EQ(p.static_count(), 0u);
  EXPECT_EQ(std::get<calib::RecordStep>(p.steps[0]).heading, 0.0);
  EXPECT_NEAR(std::get<calib::RecordStep>(p.steps[1]).heading, 90.0 * units::kDeg, 1e-15);
  EXPECT_EQ(error_of("[plan]\nname = \"p\"\ndwell_frames = 5\n[[position]]\nup = \"+Z\"\nheadings_deg = []\n"),
            "bad.toml:6: position[0].headings_deg: must be a non-empty array (it may be empty only with a record)");
}

// The size of a plan is bounded when it is read (by `fogcal run` and `fogcal simulate` alike),
// before its steps are made: 20 000 headings once ran out of memory in the solver.
TEST(PlanFile, SizeIsLimited) {
  const auto plan = [](std::size_t positions, std::size_t headings, const std::string& extra = "") {
    std::string t = "[plan]\nname = \"big\"\ndwell_frames = 5\n[turns]\nrate_deg_per_s = 10\naccel_deg_per_s2 = 10\n";
    for (std::size_t k = 0; k < positions; ++k) {
      t += "[[position]]\nup = \"+X\"\nturns = true\nheadings_deg = [";
      for (std::size_t h = 0; h < headings; ++h) t += (h ? ", " : "") + std::to_string(h);
      t += "]\n" + extra;
    }
    return t;
  };
  EXPECT_NO_THROW(bench::parse_plan(plan(6, 72), "ok.toml"));
  EXPECT_EQ(error_of(plan(1, 73)), "bad.toml:10: position[0].headings_deg: 73 headings; a position has at most 72 (one every 5°)");
  EXPECT_EQ(error_of(plan(1, 20000)).rfind("bad.toml:10: position[0].headings_deg: 20000 headings;", 0), 0u);
  EXPECT_EQ(error_of(plan(65, 1)).rfind("bad.toml:7: position: 65 positions; a plan has at most 64", 0), 0u);
  // 7 positions of 72 headings and two turns: 518 steps.
  EXPECT_EQ(error_of(plan(7, 72)).rfind("bad.toml:", 0), 0u);
  EXPECT_NE(error_of(plan(7, 72)).find("position[6]: the plan has 518 steps by this position; at most 500"), std::string::npos);
  const std::string frames = "[plan]\nname = \"long\"\ndwell_frames = 100000000\n[[position]]\nup = \"+X\"\n"
                             "headings_deg = [0, 90, 180, 270, 0, 90, 180, 270, 0, 90, 180]\n";
  EXPECT_NE(error_of(frames).find("position[0]: the plan's steps acquire 1.1e+09 frames by this position; at most 1e+09"),
            std::string::npos)
      << error_of(frames);
}

TEST(PlanFile, MissingFileIsNamed) {
  try {
    bench::load_plan("/nonexistent/plan.toml");
    FAIL();
  } catch (const bench::InputError& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/plan.toml: cannot open plan file");
  }
}

// Found by fuzz/truth_file_fuzz.cpp (corpus: truth-*): a number beyond a double escaped as the
// JSON library's own exception, and values that describe no probe (a misalignment past 90°, two
// that leave no unit axis, a scale error of −10⁶ ppm, an overflow in SI units) were read into
// coefficients holding NaN or infinity.
std::string truth_error(const std::string& name, const std::string& value) {
  nlohmann::json j;
  for (const model::EngineeringValue& v : model::engineering_values(model::CoefficientSet::ideal()))
    j["coefficients"].push_back({{"name", v.name}, {"unit", v.unit}, {"truth", 0.0}});
  std::string text = j.dump();
  const std::string key = "\"name\":\"" + name + "\",\"truth\":0.0";
  const std::size_t at = text.find(key);
  if (at == std::string::npos) return "no such coefficient " + name;
  text.replace(at, key.size(), "\"name\":\"" + name + "\",\"truth\":" + value);
  // One file per test process: ctest runs the TruthFile tests side by side.
  const std::string path = testing::TempDir() + "fogcal_truth_test_" + std::to_string(::getpid()) + ".json";
  std::ofstream(path) << text;
  try {
    bench::load_truth_coefficients(path);
    return "";
  } catch (const bench::InputError& e) {
    const std::string m = e.what();
    return m.rfind(path + ": ", 0) == 0 ? m.substr(path.size() + 2) : "not naming the file: " + m;
  }
}

TEST(TruthFile, ValuesThatDescribeNoProbeAreRefused) {
  EXPECT_EQ(truth_error("accel.x.bias", "1e400"), "a number is beyond the range of a double (about ±1.8e308)");
  EXPECT_EQ(truth_error("gyro.y.misalign_z", "400000"), "gyro.y.misalign_z: 400000 arcsec is beyond ±90° (324000 arcsec)");
  EXPECT_EQ(truth_error("accel.z.scale_error", "-1000000"),
            "accel.z.scale_error: -1e+06 ppm leaves no positive scale (must be above -1000000)");
  EXPECT_EQ(truth_error("gyro.x.scale_error", "1e308"), "a coefficient is too large: it overflows a double once in SI units");
  EXPECT_EQ(truth_error("accel.x.bias", "12.5"), "");
  EXPECT_EQ(truth_error("accel.y.misalign_x", "324000"), "");  // 90°: the axis is body x itself
}

TEST(TruthFile, TwoMisalignmentsMustLeaveAUnitAxis) {
  nlohmann::json j;
  for (const model::EngineeringValue& v : model::engineering_values(model::CoefficientSet::ideal())) {
    const bool tilted = v.name == "accel.x.misalign_y" || v.name == "accel.x.misalign_z";
    j["coefficients"].push_back({{"name", v.name}, {"unit", v.unit}, {"truth", tilted ? 180000.0 : 0.0}});
  }
  // One file per test process: ctest runs the TruthFile tests side by side.
  const std::string path = testing::TempDir() + "fogcal_truth_test_" + std::to_string(::getpid()) + ".json";
  std::ofstream(path) << j.dump();
  try {
    bench::load_truth_coefficients(path);
    FAIL() << "two 50° misalignments accepted";
  } catch (const bench::InputError& e) {
    EXPECT_EQ(std::string(e.what()), path + ": accel.x: its two misalignments leave no unit axis (the sum of their "
                                            "squared sines is 1.17365, must be at most 1)");
  }
}

// The truth's temperature model (`fogcal solve --truth` over temperature): each malformed term is
// refused in one line naming the file and the term; a file without one has none.
std::string truth_temperature_error(const nlohmann::json& terms, double reference = 25.0) {
  nlohmann::json j;
  for (const model::EngineeringValue& v : model::engineering_values(model::CoefficientSet::ideal()))
    j["coefficients"].push_back({{"name", v.name}, {"unit", v.unit}, {"truth", 0.0}});
  j["temperature_model"] = {{"reference_temperature_degC", reference}, {"terms", terms}};
  const std::string path = testing::TempDir() + "fogcal_truth_temperature_" + std::to_string(::getpid()) + ".json";
  std::ofstream(path) << j.dump();
  try {
    const auto m = bench::load_truth_temperature_model(path);
    return m ? "read " + std::to_string(m->terms.size()) : "none";
  } catch (const bench::InputError& e) {
    const std::string m = e.what();
    return m.rfind(path + ": ", 0) == 0 ? m.substr(path.size() + 2) : "not naming the file: " + m;
  }
}

TEST(TruthFile, TemperatureModelTermsAreCheckedOneLineEach) {
  auto term = [](const std::string& name, const std::string& unit, double v) {
    return nlohmann::json{{"name", name}, {"unit", unit}, {"truth", v}};
  };
  EXPECT_EQ(truth_temperature_error({term("accel.x.bias.tc1", "ug_per_degC", -23.4), term("gyro.z.bias.tc1", "deg_per_h_per_degC", 3e-3)}),
            "read 2");
  EXPECT_EQ(truth_temperature_error(nlohmann::json::array({term("accel.x.bias.tc4", "ug_per_degC4", 1.0)})),
            "temperature_model.terms[0]: 'accel.x.bias.tc4' is not a term NAME.tcK of a coefficient with K = 1, 2 or 3");
  EXPECT_EQ(truth_temperature_error(nlohmann::json::array({term("accel.w.bias.tc1", "ug_per_degC", 1.0)})),
            "temperature_model.terms[0]: 'accel.w.bias.tc1' is not a term NAME.tcK of a coefficient with K = 1, 2 or 3");
  EXPECT_EQ(truth_temperature_error(nlohmann::json::array({term("accel.x.bias.tc2", "ug_per_degC", 1.0)})),
            "temperature_model.terms[0]: accel.x.bias.tc2 is in ug_per_degC, expected ug_per_degC2");
  EXPECT_EQ(truth_temperature_error({term("accel.x.bias.tc1", "ug_per_degC", 1.0), term("accel.x.bias.tc1", "ug_per_degC", 2.0)}),
            "temperature_model.terms[1]: accel.x.bias.tc1 given twice");
  EXPECT_EQ(truth_temperature_error(nlohmann::json::array({nlohmann::json{{"name", "accel.x.bias.tc1"}}})),
            "temperature_model.terms[0]: needs \"name\", \"unit\" (strings) and \"truth\" (a number)");
  const std::string path = testing::TempDir() + "fogcal_truth_no_temperature_" + std::to_string(::getpid()) + ".json";
  std::ofstream(path) << R"({"coefficients": []})";
  EXPECT_FALSE(bench::load_truth_temperature_model(path).has_value());
}

}  // namespace
