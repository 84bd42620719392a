// The offline commands on a store filled from sim::run_plan: fogcal runs, points, solve.
// Estimates are compared with the simulator's truth and with the closed form on the very same
// observations; errors are one line with exit code 2.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/points_csv.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/model/units.hpp"
#include "store_fixture.hpp"

#include "fogcal_cli.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
using namespace fogcal;

namespace {

using Result = fogcal::test::CliResult;
Result run(const std::string& args) { return fogcal::test::run_fogcal(args); }

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// One noise-free world with a level stand and exact stops: the closed form is exact there
// (tests/calib_test.cpp ClosedForm.ExactWithoutNoiseTiltOrPositioningError), so the commands'
// estimates must equal the truth to rounding.
class StoreCommands : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("fogcal-store-cli");
    const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/six-position-24.toml";
    const std::string text = read_text(plan_path);
    calib::Plan plan = bench::parse_plan(text, plan_path);
    for (auto& st : plan.steps)
      if (auto* p = std::get_if<calib::StaticStep>(&st)) p->dwell_frames = 30;
    step_count_ = plan.steps.size();
    sim::WorldOptions o;
    o.seed = 17;
    o.noise = sim::NoisePreset::None;
    o.tilt = 0.0;
    o.positioning_error = 0.0;
    {
      auto store = bench::RunStore::open(file("runs.db"));
      sim::World world(sim::random_world(o));
      observations_ = new calib::Observations(test_fixture::fill_store(*store, world, plan, text).observations);
      truth_ = new std::vector<model::EngineeringValue>(model::engineering_values(world.config().probe.coefficients));
    }
    {
      auto store = bench::RunStore::open(file("partial.db"));
      o.seed = 18;
      sim::World world(sim::random_world(o));
      test_fixture::fill_store(*store, world, plan, text, 10);  // steps 10.. never completed
    }
    nlohmann::json t;
    for (const auto& v : *truth_) t["coefficients"].push_back({{"name", v.name}, {"unit", v.unit}, {"truth", v.value}});
    std::ofstream(file("truth.json")) << t.dump(2);
    bench::save_points_csv(file("points.csv"), *observations_);
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete observations_;
    delete truth_;
  }
  static std::string file(const std::string& name) { return dir_->file(name); }

  static test::TempDir* dir_;
  static calib::Observations* observations_;
  static std::vector<model::EngineeringValue>* truth_;
  static std::size_t step_count_;
};
test::TempDir* StoreCommands::dir_ = nullptr;
calib::Observations* StoreCommands::observations_ = nullptr;
std::vector<model::EngineeringValue>* StoreCommands::truth_ = nullptr;
std::size_t StoreCommands::step_count_ = 0;

TEST_F(StoreCommands, RunsListsTheRun) {
  const Result r = run("runs --store " + file("runs.db"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("SIM-17"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("six-position-24"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("complete"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(std::to_string(step_count_) + "/" + std::to_string(step_count_)), std::string::npos) << r.out;

  const Result j = run("runs --store " + file("partial.db") + " --json");
  ASSERT_EQ(j.exit_code, 0) << j.out;
  const auto runs = nlohmann::json::parse(j.out)["runs"];
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0]["id"], 1);
  EXPECT_EQ(runs[0]["steps_completed"], 10);
  EXPECT_EQ(runs[0]["step_count"], step_count_);
  EXPECT_EQ(runs[0]["status"], "aborted");
  EXPECT_EQ(runs[0]["probe_serial"], "SIM-18");
  EXPECT_EQ(runs[0]["plan_sha256"].get<std::string>().size(), 64u);
}

TEST_F(StoreCommands, PointsExportIsTheStoredObservationsExactly) {
  const std::string out = file("export.csv");
  const Result r = run("points --store " + file("runs.db") + " --run 1 --csv " + out);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(read_text(out), read_text(file("points.csv")));  // the same observations, written alike
  const calib::Observations back = bench::load_points_csv(out);
  ASSERT_EQ(back.points.size(), observations_->points.size());
  for (std::size_t k = 0; k < back.points.size(); ++k)
    for (int i = 0; i < 3; ++i)
      EXPECT_EQ(std::bit_cast<std::uint64_t>(back.points[k].gyro_rate[i]),
                std::bit_cast<std::uint64_t>(observations_->points[k].gyro_rate[i]));
  const Result stdout_export = run("points --store " + file("runs.db") + " --csv");
  ASSERT_EQ(stdout_export.exit_code, 0);
  EXPECT_EQ(stdout_export.out, read_text(out));
}

TEST_F(StoreCommands, SolvePointsIsTheClosedFormAndMatchesTheTruth) {
  const Result r = run("solve --points " + file("points.csv") + " --truth " + file("truth.json") + " --json --method closed-form");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["method"], "closed-form");
  const auto direct = model::engineering_values(calib::solve_closed_form(*observations_));
  const auto& c = j["coefficients"];
  ASSERT_EQ(c.size(), truth_->size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    EXPECT_EQ(c[i]["name"], (*truth_)[i].name);
    EXPECT_EQ(c[i]["unit"], (*truth_)[i].unit);
    // Bit for bit the closed form on the in-memory observations: the CSV lost nothing.
    EXPECT_EQ(c[i]["estimate"].get<double>(), direct[i].value) << c[i]["name"];
    // The truth, to rounding: 1e-5 of the unit (µg, ppm, ″, °/h, °/h/g; the largest seen is
    // 2.3e-7 ppm of gyro scale, the integration of the turn) is far below any real
    // error source (the 6′ tilt floor alone is 1.5 ppm, docs/model.md §Tilt).
    EXPECT_NEAR(c[i]["estimate"].get<double>(), (*truth_)[i].value, 1e-5) << c[i]["name"];
    EXPECT_NEAR(c[i]["truth"].get<double>(), (*truth_)[i].value, 1e-9 * (1.0 + std::abs((*truth_)[i].value)));
    EXPECT_DOUBLE_EQ(c[i]["error"].get<double>(), c[i]["estimate"].get<double>() - c[i]["truth"].get<double>());
  }
}

TEST_F(StoreCommands, SolveStoreEqualsSolvePointsWithSimulateKeys) {
  const Result s = run("solve --store " + file("runs.db") + " --json --method closed-form");
  const Result p = run("solve --points " + file("points.csv") + " --json --method closed-form");
  ASSERT_EQ(s.exit_code, 0) << s.out;
  ASSERT_EQ(p.exit_code, 0) << p.out;
  const auto js = nlohmann::json::parse(s.out), jp = nlohmann::json::parse(p.out);
  EXPECT_EQ(js["run"], 1);
  EXPECT_EQ(js["coefficients"], jp["coefficients"]);
  for (const auto& c : js["coefficients"]) {
    EXPECT_EQ(c.size(), 3u) << c.dump();  // name, unit, estimate: no truth without --truth
    EXPECT_FALSE(c.contains("truth"));
  }
  // The keys are those of `fogcal simulate --json`.
  const Result sim = run(std::string("simulate --plan ") + FOGCAL_SOURCE_DIR "/plans/six-position-24.toml" +
                         " --noise none --dwell-frames 10 --json");
  ASSERT_EQ(sim.exit_code, 0) << sim.out;
  const auto jsim = nlohmann::json::parse(sim.out);
  const Result t = run("solve --store " + file("runs.db") + " --truth " + file("truth.json") + " --json --method closed-form");
  const auto jt = nlohmann::json::parse(t.out);
  ASSERT_EQ(jt["coefficients"].size(), jsim["coefficients"].size());
  for (std::size_t i = 0; i < jt["coefficients"].size(); ++i) {
    EXPECT_EQ(jt["coefficients"][i]["name"], jsim["coefficients"][i]["name"]);
    EXPECT_EQ(jt["coefficients"][i]["unit"], jsim["coefficients"][i]["unit"]);
    for (const auto& [key, value] : jt["coefficients"][i].items())
      EXPECT_TRUE(jsim["coefficients"][i].contains(key)) << key;
  }
  const Result text = run("solve --store " + file("runs.db") + " --method closed-form");
  ASSERT_EQ(text.exit_code, 0);
  EXPECT_NE(text.out.find("gyro.z.scale_error"), std::string::npos);
}

// The full fit, weighted by the noise model of a bench file, on the noise-free observations: the
// truth within 1e-6 of each coefficient's σ (the model is exact; docs/model.md §Full fit).
TEST_F(StoreCommands, SolveFullWithTheBenchNoiseModelMatchesTheTruth) {
  const Result r = run("solve --points " + file("points.csv") + " --bench " + FOGCAL_SOURCE_DIR "/benches/sim.toml" +
                       " --truth " + file("truth.json") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["method"], "full");
  EXPECT_EQ(j["weights"], "noise model");
  for (const auto& c : j["coefficients"]) {
    ASSERT_GT(c["predicted_sigma"].get<double>(), 0.0) << c["name"];
    EXPECT_DOUBLE_EQ(c["expanded_uncertainty_k2"].get<double>(), 2.0 * c["predicted_sigma"].get<double>());
    EXPECT_LE(std::abs(c["error"].get<double>()), 1e-6 * c["predicted_sigma"].get<double>()) << c["name"];
  }
  EXPECT_TRUE(j["reacquire"].empty());
  EXPECT_EQ(j["correlation"].size(), j["coefficients"].size());
  EXPECT_NEAR(j["stand"]["tilt_arcmin"]["estimate"].get<double>(), 0.0, 1e-6);
}

// The same run as a stand whose azimuth is reversed reports it: every azimuth the stand said is
// the negative of the one the probe turned through (the independent stand, reversed). The
// full fit "solves" it to a gyro scale error of about −2e6 ppm; fogcal solve says it is no probe's,
// points at the wiring rather than at re-acquisition, and exits 4.
TEST_F(StoreCommands, SolveOfAReversedAzimuthSaysImplausible) {
  calib::Observations reversed = *observations_;
  const auto negated = [](double a) { return std::fmod(2.0 * units::kPi - std::fmod(a, 2.0 * units::kPi), 2.0 * units::kPi); };
  for (calib::StaticPoint& p : reversed.points) {
    p.heading = negated(p.heading);
    p.encoder.azimuth = negated(p.encoder.azimuth);
  }
  for (calib::RateTurn& t : reversed.turns) {
    t.angle = -t.angle;
    t.encoder.azimuth = negated(t.encoder.azimuth);
  }
  bench::save_points_csv(file("reversed.csv"), reversed);
  const std::string args = "solve --points " + file("reversed.csv") + " --bench " + FOGCAL_SOURCE_DIR "/benches/sim.toml";
  const Result j = run(args + " --json");
  ASSERT_EQ(j.exit_code, 4) << j.out;
  const auto out = nlohmann::json::parse(j.out);
  ASSERT_FALSE(out["implausible"].empty()) << j.out;
  bool gyro_scale = false;
  for (const auto& line : out["implausible"]) gyro_scale = gyro_scale || line.get<std::string>().rfind("gyro.", 0) == 0;
  EXPECT_TRUE(gyro_scale) << out["implausible"].dump();
  const Result text = run(args);
  EXPECT_EQ(text.exit_code, 4) << text.out;
  EXPECT_NE(text.out.find("IMPLAUSIBLE"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("Check the bench's wiring and conventions before re-acquiring anything"), std::string::npos) << text.out;
  EXPECT_EQ(text.out.find("re-acquire:"), std::string::npos) << text.out;
  // The same data as measured: plausible.
  const Result good = run("solve --points " + file("points.csv") + " --bench " + FOGCAL_SOURCE_DIR "/benches/sim.toml --json");
  ASSERT_EQ(good.exit_code, 0) << good.out;
  EXPECT_TRUE(nlohmann::json::parse(good.out)["implausible"].empty());
}

// A run over four set points, stored as the sequencer stores it, noise-free: `fogcal solve --store`
// fits it jointly over temperature (degrees chosen from the data, the per-temperature fits beside
// it) and keeps it; `fogcal export` writes its temperature model into the JSON and the image
// (format 1.1). Noise-free: every polynomial term equals the truth's to solver rounding (bound
// 1e-3 of the default-noise σ the fit reports), and the degree chosen is the truth's.
TEST(StoreCommandsOverTemperature, SolveFitsJointlyKeepsItAndExportWritesTheModel) {
  const fs::path dir = fs::temp_directory_path() / ("fogcal-store-cli-temperature-" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string db = (dir / "runs.db").string(), json = (dir / "probe.json").string(), image = (dir / "probe.bin").string();
  const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/six-position-24.toml";
  calib::Plan plan = bench::load_plan(plan_path);
  for (auto& st : plan.steps)
    if (auto* p = std::get_if<calib::StaticStep>(&st)) p->dwell_frames = 100;
  sim::WorldOptions o;
  o.seed = 23;
  o.noise = sim::NoisePreset::None;
  o.temperature_dependent = true;
  sim::World world(sim::random_world(o));
  const model::TemperatureModel truth = world.config().probe.temperature_model;
  ASSERT_FALSE(truth.empty());
  calib::Observations obs;
  {
    auto store = bench::RunStore::open(db);
    obs = test_fixture::fill_store(*store, world, plan, read_text(plan_path), {}, read_text(FOGCAL_SOURCE_DIR "/benches/sim.toml"),
                                   {}, {{25.0, 1.0}, {45.0, -1.0}, {65.0, 1.0}, {85.0, -1.0}})
              .observations;
  }
  const Result r = run("solve --store " + db + " --json");  // the run's bench file (benches/sim.toml) has the noise model
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j.contains("over_temperature")) << r.out.substr(0, 2000);
  const auto& t = j["over_temperature"];
  EXPECT_EQ(t["reference_temperature_degc"], 25.0);
  ASSERT_EQ(t["set_points"].size(), 4u);
  for (const auto& sp : t["set_points"]) {
    EXPECT_EQ(sp["static_points"], 24);
    EXPECT_EQ(sp["turns"], 6);
    EXPECT_EQ(sp["coefficients"].size(), 33u) << sp.dump();
  }
  for (const auto& d : t["degrees"]) {
    int degree = 0;
    for (const model::TemperatureTerm& term : truth.terms)
      if (model::coefficient_name(term.coefficient) == d["coefficient"]) degree = term.degree();
    EXPECT_EQ(d["degree"], degree) << d.dump();
  }
  ASSERT_FALSE(t["terms"].empty());
  for (const auto& term : t["terms"]) {
    const std::string name = term["name"];
    double expected = 0.0;
    for (const model::TemperatureTerm& x : truth.terms)
      for (int k = 1; k <= x.degree(); ++k)
        if (model::temperature_term_name(x.coefficient, k) == name) expected = x.slopes[static_cast<std::size_t>(k - 1)];
    EXPECT_LE(std::abs(term["estimate"].get<double>() - expected), 1e-3 * term["sigma"].get<double>()) << name;
  }
  const std::int64_t solution = j["solution_id"];

  // Kept whole, and exported.
  {
    const auto store = bench::RunStore::open_existing(db);
    const auto saved = store->solution(solution);
    ASSERT_TRUE(saved && saved->fit.temperature_model && saved->over_temperature);
    EXPECT_EQ(saved->over_temperature->set_points.size(), 4u);
  }
  const Result e = run("export --store " + db + " --out " + json + " --image " + image + " 2>&1");
  ASSERT_EQ(e.exit_code, 0) << e.out;
  EXPECT_NE(e.out.find("format 1.1"), std::string::npos) << e.out;
  const auto file = nlohmann::json::parse(read_text(json));
  ASSERT_TRUE(file.contains("temperature_model")) << read_text(json).substr(0, 2000);
  const auto& m = file["temperature_model"];
  EXPECT_EQ(m["terms"].size(), t["terms"].size());
  for (std::size_t k = 0; k < m["terms"].size(); ++k) {
    EXPECT_EQ(m["terms"][k]["name"], t["terms"][k]["name"]);
    EXPECT_EQ(m["terms"][k]["estimate"], t["terms"][k]["estimate"]);
  }
  // The calibrated range: the observations' (the in-process points drift ±1 °C/h within each).
  double lo = 1e9, hi = -1e9;
  for (const calib::StaticPoint& p : obs.points) lo = std::min(lo, p.temperature), hi = std::max(hi, p.temperature);
  for (const calib::RateTurn& x : obs.turns) lo = std::min(lo, x.temperature), hi = std::max(hi, x.temperature);
  EXPECT_EQ(m["calibrated_range_degc"]["min"].get<double>(), lo);
  EXPECT_EQ(m["calibrated_range_degc"]["max"].get<double>(), hi);
  EXPECT_EQ(m["calibrated_range_degc"]["min"].get<double>(), t["calibrated_range_degc"]["min"].get<double>());

  // --temperature off: one ordinary fit of them all (it cannot model the drift: a large chi2).
  const Result off = run("solve --store " + db + " --temperature off --json");
  ASSERT_EQ(off.exit_code == 0 || off.exit_code == 4, true) << off.out;
  EXPECT_FALSE(nlohmann::json::parse(off.out).contains("over_temperature"));

  // A run whose plan names its dependent coefficients ([temperature_model], docs/plan-format.md):
  // the joint fit models those and no others. The same world with only its bias polynomials, so
  // that what the plan names is the truth's model (noise-free: each term equals the truth's).
  const std::string named_db = (dir / "named.db").string();
  sim::WorldConfig biases_only = sim::random_world(o);
  std::erase_if(biases_only.probe.temperature_model.terms, [](const model::TemperatureTerm& term) {
    const std::string name = model::coefficient_name(term.coefficient);
    return name.find(".bias") == std::string::npos;
  });
  ASSERT_EQ(biases_only.probe.temperature_model.terms.size(), 6u);
  {
    auto store = bench::RunStore::open(named_db);
    sim::World again(biases_only);
    test_fixture::fill_store(*store, again, plan,
                             read_text(FOGCAL_SOURCE_DIR "/plans/six-position-24-four-temperatures.toml") +
                                 "[temperature_model]\ndependent = [\"gyro.bias\", \"accel.bias\"]\n",
                             {}, read_text(FOGCAL_SOURCE_DIR "/benches/sim.toml"), {},
                             {{25.0, 1.0}, {45.0, -1.0}, {65.0, 1.0}, {85.0, -1.0}});
  }
  const Result named = run("solve --store " + named_db + " --json");
  ASSERT_EQ(named.exit_code, 0) << named.out;
  const auto named_fit = nlohmann::json::parse(named.out)["over_temperature"];
  std::vector<std::string> modelled;
  for (const auto& d : named_fit["degrees"]) modelled.push_back(d["coefficient"]);
  EXPECT_EQ(modelled, (std::vector<std::string>{"accel.x.bias", "accel.y.bias", "accel.z.bias", "gyro.x.bias", "gyro.y.bias",
                                                "gyro.z.bias"}));
  ASSERT_FALSE(named_fit["terms"].empty());
  for (const auto& term : named_fit["terms"]) {
    double expected = 0.0;
    for (const model::TemperatureTerm& x : biases_only.probe.temperature_model.terms)
      for (int k = 1; k <= x.degree(); ++k)
        if (model::temperature_term_name(x.coefficient, k) == term["name"]) expected = x.slopes[static_cast<std::size_t>(k - 1)];
    EXPECT_LE(std::abs(term["estimate"].get<double>() - expected), 1e-3 * term["sigma"].get<double>()) << term["name"];
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

void expect_one_line_error(const Result& r, const std::string& line) {
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_EQ(r.out, "fogcal: " + line + "\n");
}

TEST_F(StoreCommands, ErrorsAreOneLineWithExitTwo) {
  const std::string missing = file("missing.db");
  expect_one_line_error(run("solve --store " + missing + " 2>&1"), missing + ": no such run store");
  expect_one_line_error(run("runs --store " + missing + " 2>&1"), missing + ": no such run store");
  expect_one_line_error(run("points --store " + missing + " --csv " + file("never.csv") + " 2>&1"),
                        missing + ": no such run store");
  EXPECT_FALSE(fs::exists(missing));
  EXPECT_FALSE(fs::exists(file("never.csv")));
  expect_one_line_error(run("solve --store " + file("runs.db") + " --run 7 2>&1"), file("runs.db") + ": no run 7");
  expect_one_line_error(run("points --store " + file("runs.db") + " --run 7 --csv 2>&1"),
                        file("runs.db") + ": no run 7");
  expect_one_line_error(run("solve --store " + file("partial.db") + " 2>&1"),
                        file("partial.db") + ": run 1 is incomplete: steps 11-" + std::to_string(step_count_) +
                            " of " + std::to_string(step_count_) + " not completed");
  // The full fit (the default) weights by the sample spreads without a noise model: a noise-free
  // record cannot be weighted so.
  expect_one_line_error(run("solve --points " + file("points.csv") + " 2>&1"),
                        file("points.csv") + ": cannot solve: full fit: static point 0 (+X up, heading 0 deg) has zero "
                                             "sample spread on accel.x; give a noise model to weight it");
  expect_one_line_error(run("solve --store " + file("points.csv") + " 2>&1"),
                        file("points.csv") + ": not a fogcal run store (not an SQLite database)");

  std::string csv = read_text(file("points.csv"));
  const std::size_t row = csv.find("\nstatic,");
  csv.replace(csv.find(",", row + 9), 1, ",x");  // heading_deg of the first point (line 8)
  std::ofstream(file("corrupt.csv")) << csv;
  const Result c = run("solve --points " + file("corrupt.csv") + " 2>&1");
  EXPECT_EQ(c.exit_code, 2) << c.out;
  EXPECT_TRUE(c.out.starts_with("fogcal: " + file("corrupt.csv") + ":8: heading_deg: 'x")) << c.out;
  EXPECT_EQ(std::count(c.out.begin(), c.out.end(), '\n'), 1);

  // A CSV that reads but cannot be solved (no turns): named, one line.
  calib::Observations no_turns = *observations_;
  no_turns.turns.clear();
  bench::save_points_csv(file("no-turns.csv"), no_turns);
  const Result n = run("solve --points " + file("no-turns.csv") + " 2>&1");
  EXPECT_EQ(n.exit_code, 2) << n.out;
  EXPECT_TRUE(n.out.starts_with("fogcal: " + file("no-turns.csv") + ": cannot solve: ")) << n.out;
  EXPECT_EQ(std::count(n.out.begin(), n.out.end(), '\n'), 1);
}

}  // namespace
