// Temperature set points end to end: `fogcal run` with a plan of [[temperature]] set points
// against fogcal-sim's stand, probe and thermal chamber over loopback. The chamber is commanded,
// the probe's block soaked until stable, the positions run at each set point; each chamber fault
// (no reply, alarm, set point refused, never stabilises) ends held with a clear message, and the
// run resumes to complete with every step once. Short: ×200, a 30 s air lag and a 120 s block lag.
#include <functional>
#include <map>

#include "e2e_harness.hpp"
#include "fogcal_cli.hpp"

namespace fogcal {
namespace {

using test::Child;
using test::slurp;
using test::spawn;
using test::wait_for;

class ChamberEndToEnd : public test::EndToEnd {
 protected:
  std::unique_ptr<test::SimProcess> start(std::vector<std::string> faults = {}) {
    std::vector<std::string> extra = {"--chamber-air-lag", "30", "--probe-block-lag", "120"};
    for (const std::string& f : faults) extra.insert(extra.end(), {"--fault", f});
    return start_sim(3, 200.0, extra);
  }

  /// benches/sim.toml with the chamber at the simulator's port, and links that give up quickly.
  std::string bench(const test::SimProcess& sim) {
    std::string text = slurp(FOGCAL_SOURCE_DIR "/benches/sim.toml");
    auto set = [&](const std::string& from, const std::string& to) {
      const auto at = text.find(from);
      ASSERT_NE(at, std::string::npos) << from;
      text.replace(at, from.size(), to);
    };
    set("uri = \"tcp://127.0.0.1:1503\"", "uri = \"tcp://" + sim.endpoints["chamber_tcp"].get<std::string>() + "\"");
    set("reconnect_attempts = 8\npoll_ms = 50", "reconnect_attempts = 2\npoll_ms = 50");
    const std::string path = (dir_ / "bench.toml").string();
    std::ofstream(path) << text;
    return path;
  }

  /// Two positions of two headings at 25 and 35 °C; a soak: below 0.2 °C/min and within 0.3 °C of
  /// the set point for 2 min.
  std::string plan(double timeout_min = 60.0) {
    const std::string path = (dir_ / "plan.toml").string();
    std::ofstream(path) << "[plan]\nname = \"two-temperatures\"\nsample_rate_hz = 10\nsettle_s = 0.5\ndwell_frames = 30\n"
                           "[soak]\nrate_degc_per_min = 0.2\nwithin_degc = 0.3\nstable_min = 2\ntimeout_min = "
                        << timeout_min
                        << "\n[[temperature]]\nset_point_degc = 25\n[[temperature]]\nset_point_degc = 35\n"
                           "[[position]]\nup = \"+Z\"\nheadings_deg = [0, 90]\n[[position]]\nup = \"-Z\"\nheadings_deg = [90, 0]\n";
    return path;
  }

  std::vector<std::string> args(const test::SimProcess& sim, const std::string& bench_path, const std::string& plan_path) {
    return {FOGCAL_BINARY, "run", "--bench", bench_path, "--plan", plan_path, "--store", store_, "--turntable",
            "tcp://" + sim.endpoints["modbus_tcp"].get<std::string>(), "--probe",
            "tcp://" + sim.endpoints["probe_tcp"].get<std::string>(), "--operator", "auto", "--sim-control",
            sim.endpoints["control"].get<std::string>()};
  }

  /// Every static point at the set point of its stage, by the probe's own mean temperature.
  void expect_points_at_their_set_points(const std::string& plan_path) {
    const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
    test::expect_one_complete_run(*store, plan_path);
    const calib::Plan p = bench::load_plan(plan_path);
    const std::vector<bench::StepRecord> steps = store->steps(*store->latest_run());
    ASSERT_EQ(steps.size(), 8u);
    for (const bench::StepRecord& s : steps) {
      const auto& point = std::get<calib::StaticPoint>(s.summary);
      const double set_point = p.temperatures[static_cast<std::size_t>(p.temperature_of(s.index))].set_point_degc;
      // Soaked to within 0.3 °C of the set point (the rate alone, 0.2 °C/min with the block's 120 s
      // lag, can pass 0.4 °C short, and after a hold the air's lag adds to it): the point's mean,
      // with the block still closing in, within 0.5 °C.
      EXPECT_NEAR(point.temperature, set_point, 0.5) << "step " << s.index;
    }
  }

  /// Runs until held (exit 3) with `message` in the log, then resumes after `clear` to complete.
  void held_then_resumed(const std::string& message, const std::string& clear,
                         const std::function<void(test::SimProcess&)>& inject) {
    auto sim = start();
    held_then_resumed_on(*sim, message, clear, inject, 60.0);
  }

  void held_then_resumed_on(test::SimProcess& sim, const std::string& message, const std::string& clear,
                            const std::function<void(test::SimProcess&)>& inject, double timeout_min) {
    const std::string b = bench(sim), p = plan(timeout_min);
    Child run = spawn(args(sim, b, p), (dir_ / "run.log").string());
    if (inject) inject(sim);
    ASSERT_EQ(wait_for(run, std::chrono::seconds(120)), 3) << slurp(run.output_path);
    const std::string log = slurp(store_ + ".log");
    EXPECT_NE(log.find(message), std::string::npos) << log;
    EXPECT_NE(log.find("-> Held: "), std::string::npos) << log;
    ASSERT_EQ(sim.control(clear), "ok");
    Child resume = spawn({FOGCAL_BINARY, "run", "--bench", b, "--store", store_, "--resume", "--operator", "auto", "--sim-control",
                          sim.endpoints["control"].get<std::string>()},
                         (dir_ / "resume.log").string());
    ASSERT_EQ(wait_for(resume, std::chrono::seconds(120)), 0) << slurp(resume.output_path);
    expect_points_at_their_set_points(p);
  }
};

/// Waits (at most 60 s) for `what` in the run's log.
bool log_shows(const std::string& store, const std::string& what) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    if (slurp(store + ".log").find(what) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST_F(ChamberEndToEnd, SoaksAtEachSetPointThenRunsThePositionsThere) {
  auto sim = start();
  const std::string p = plan();
  // The bench file's chamber URI is a placeholder: --chamber gives the simulator's.
  std::vector<std::string> a = args(*sim, FOGCAL_SOURCE_DIR "/benches/sim.toml", p);
  a.insert(a.end(), {"--chamber", "tcp://" + sim->endpoints["chamber_tcp"].get<std::string>()});
  Child run = spawn(a, (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(120)), 0) << slurp(run.output_path);
  const std::string log = slurp(store_ + ".log");
  EXPECT_NE(log.find("-> Soaking: set point 25.0 degC (1 of 2)"), std::string::npos) << log;
  EXPECT_NE(log.find("-> Soaking: set point 35.0 degC (2 of 2)"), std::string::npos) << log;
  EXPECT_NE(log.find("soaked at 35.0 degC"), std::string::npos) << log;
  EXPECT_NE(log.find("chamber stopped"), std::string::npos) << log;
  // The 35 °C soak: 5 min of ramp at 2 °C/min, then the 120 s lag down to 0.2 °C/min (≈ 4.6 min)
  // and the 2 min stable: ≥ 9 min of probe time, and (with a 30 s air lag) not much more than 15.
  const std::string soaked = "soaked at 35.0 degC in ";
  const std::size_t at = log.find(soaked);
  ASSERT_NE(at, std::string::npos) << log;
  const double minutes = std::stod(log.substr(at + soaked.size()));  // "12.3 min"
  EXPECT_GE(minutes, 9.0);
  EXPECT_LE(minutes, 16.0);
  expect_points_at_their_set_points(p);
  EXPECT_FALSE(sim->status()["chamber"]["running"].get<bool>());
}

TEST_F(ChamberEndToEnd, AChamberThatStopsAnsweringHoldsTheRunWhichResumes) {
  held_then_resumed("chamber 'fogcal-sim'", "chamber-no-reply 0", [&](test::SimProcess& sim) {
    ASSERT_TRUE(log_shows(store_, "soaked at 25.0 degC"));
    ASSERT_EQ(sim.control("chamber-no-reply"), "ok");
  });
  EXPECT_NE(slurp(store_ + ".log").find("no reply within 300 ms"), std::string::npos);
}

TEST_F(ChamberEndToEnd, AChamberAlarmHoldsTheRunWhichResumes) {
  held_then_resumed("chamber alarm (bits 0x4)", "chamber-alarm 0", [&](test::SimProcess& sim) {
    ASSERT_TRUE(log_shows(store_, "soaked at 25.0 degC"));
    ASSERT_EQ(sim.control("chamber-alarm 4"), "ok");
  });
}

TEST_F(ChamberEndToEnd, ASetPointTheChamberRefusesHoldsTheRunWhichResumes) {
  auto sim = start({"chamber-refuse on"});
  held_then_resumed_on(*sim, "writing the set point 25 °C at holding 0 (i16 × 0.1): refused: ILLEGAL DATA VALUE (exception 03)",
                       "chamber-refuse off", {}, 60.0);
}

TEST_F(ChamberEndToEnd, ABlockThatNeverStabilisesHoldsTheRunWhichResumes) {
  auto sim = start({"chamber-unstable 5 300"});
  held_then_resumed_on(*sim, "the probe's block did not stabilise at set point 25.0 degC within 6.0 min", "chamber-unstable 0", {},
                       6.0);
}

// Calibration over temperature and verification at another temperature, end to end and short:
// a temperature-dependent probe calibrated at 25 and 45 °C (the 24-point plan, 30 s a point),
// solved jointly over temperature (degree at most 1 with two set points), exported with its
// temperature model, uploaded, and verified at 35 °C (four stations, 150 s each). fogcal takes the
// coefficients at each station's own temperature, as the probe's firmware does per frame: the
// two attitudes agree to the wire's rounding (they would not if fogcal took the 25 °C
// coefficients: the truth's accelerometer bias changes by hundreds of µg over 10 °C, 0.01° of
// tilt, far above 0.5 µdeg). The certificate shows each dependent coefficient against temperature.
// The long figure run is scripts/bench-temperature (docs/benchmarks.md).
TEST_F(ChamberEndToEnd, CalibratesAtTwoTemperaturesAndVerifiesAtAThirdWithTheModel) {
  auto sim = start_sim(3, 200.0, {"--chamber-air-lag", "30", "--probe-block-lag", "120", "--temperature-dependent"});
  const std::string truth = truth_;  // the harness's --truth-out
  const std::string chamber = "tcp://" + sim->endpoints["chamber_tcp"].get<std::string>();
  const std::string soak = "\n[soak]\nrate_degc_per_min = 0.2\nstable_min = 2\ntimeout_min = 60\n";
  const std::string calibration = short_plan(300);
  std::ofstream(calibration, std::ios::app) << soak << "[[temperature]]\nset_point_degc = 25\n[[temperature]]\nset_point_degc = 45\n";
  std::vector<std::string> a = args(*sim, FOGCAL_SOURCE_DIR "/benches/sim.toml", calibration);
  a.insert(a.end(), {"--chamber", chamber});
  Child run = spawn(a, (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(300)), 0) << slurp(run.output_path);

  const test::CliResult solve = test::run_fogcal("solve --store " + store_ + " --max-degree 1 --json");
  ASSERT_EQ(solve.exit_code, 0) << solve.out;
  const nlohmann::json solved = nlohmann::json::parse(solve.out);
  ASSERT_TRUE(solved.contains("over_temperature"));
  ASSERT_EQ(solved["over_temperature"]["set_points"].size(), 2u);
  EXPECT_NEAR(solved["over_temperature"]["set_points"][0]["temperature_degc"].get<double>(), 25.0, 0.5);
  EXPECT_NEAR(solved["over_temperature"]["set_points"][1]["temperature_degc"].get<double>(), 45.0, 0.5);
  // With --truth every estimated term sits beside the truth's (0 where it has none), and the
  // truth's terms the fit did not estimate (here the quadratics: degree at most 1) are listed.
  const test::CliResult against = test::run_fogcal("solve --store " + store_ + " --max-degree 1 --json --truth " + truth);
  ASSERT_EQ(against.exit_code, 0) << against.out;
  const nlohmann::json compared = nlohmann::json::parse(against.out)["over_temperature"];
  std::map<std::string, double> truth_terms;
  const nlohmann::json truth_json = nlohmann::json::parse(slurp(truth));  // kept: a range over a temporary's member dangles
  for (const auto& t : truth_json["temperature_model"]["terms"]) truth_terms[t["name"].get<std::string>()] = t["truth"].get<double>();
  ASSERT_FALSE(truth_terms.empty());
  ASSERT_FALSE(compared["terms"].empty());
  for (const auto& t : compared["terms"]) {
    const std::string name = t["name"];
    const double expected = truth_terms.count(name) ? truth_terms[name] : 0.0;
    EXPECT_EQ(t["truth"].get<double>(), expected) << name;
    EXPECT_DOUBLE_EQ(t["error"].get<double>(), t["estimate"].get<double>() - expected) << name;
    EXPECT_DOUBLE_EQ(t["normalised_error"].get<double>(), t["error"].get<double>() / t["expanded_uncertainty_k2"].get<double>()) << name;
    truth_terms.erase(name);
  }
  ASSERT_EQ(compared["truth_terms_not_estimated"].size(), truth_terms.size());
  for (const auto& t : compared["truth_terms_not_estimated"]) EXPECT_EQ(t["truth"].get<double>(), truth_terms.at(t["name"])) << t["name"];
  const std::string json = (dir_ / "probe.json").string();
  const test::CliResult exported = test::run_fogcal("export --store " + store_ + " --out " + json + " 2>&1");
  ASSERT_EQ(exported.exit_code, 0) << exported.out;
  ASSERT_TRUE(nlohmann::json::parse(slurp(json)).contains("temperature_model"));
  const std::string probe = "tcp://" + sim->endpoints["probe_tcp"].get<std::string>();
  const test::CliResult upload = test::run_fogcal("upload --probe " + probe + " " + json + " --store " + store_ + " 2>&1");
  ASSERT_EQ(upload.exit_code, 0) << upload.out;

  const std::string stations = (dir_ / "stations.toml").string();
  std::ofstream(stations) << "[plan]\nname = \"stations-35\"\nsample_rate_hz = 10.0\nsettle_s = 5.0\ndwell_frames = 1500\n"
                             "[stations]\ninclinations_deg = [10, 60]\nazimuths_deg = [0, 180]\ntoolfaces_deg = [45]\n"
                          << soak << "[[temperature]]\nset_point_degc = 35\n";
  ASSERT_EQ(sim->control("time-scale 300"), "ok");
  const test::CliResult verify = test::run_fogcal(
      "verify --bench " FOGCAL_SOURCE_DIR "/benches/sim.toml --plan " + stations + " --coefficients " + json + " --store " + store_ +
      " --turntable tcp://" + sim->endpoints["modbus_tcp"].get<std::string>() + " --probe " + probe + " --chamber " + chamber +
      " --operator auto --sim-control " + sim->endpoints["control"].get<std::string>() + " --json 2>" + (dir_ / "verify.log").string());
  ASSERT_TRUE(verify.exit_code == 0 || verify.exit_code == 4) << verify.exit_code << " " << slurp((dir_ / "verify.log").string());
  const nlohmann::json r = nlohmann::json::parse(verify.out);
  ASSERT_EQ(r["stations"].size(), 4u);
  for (const nlohmann::json& st : r["stations"]) {
    EXPECT_NEAR(st["temperature_degc"].get<double>(), 35.0, 0.5);
    EXPECT_TRUE(st["coefficients_at_temperature"].get<bool>());
    EXPECT_FALSE(st["outside_calibrated_range"].get<bool>());
    EXPECT_TRUE(st["fogcal"]["inclination"]["specification"].get<bool>()) << st["fogcal"]["inclination"].dump();
    ASSERT_FALSE(st["probe"].is_null()) << st["probe_note"];
  }
  EXPECT_EQ(r["probe"]["stations_compared"], 4);
  EXPECT_TRUE(r["probe"]["agree_to_rounding"].get<bool>()) << r["probe"].dump(1);

  const std::string html = (dir_ / "certificate.html").string();
  Child report = spawn({FOGCAL_BINARY, "report", "--store", store_, "--out", html}, (dir_ / "report.log").string());
  ASSERT_EQ(wait_for(report, std::chrono::seconds(60)), 0) << slurp(report.output_path);
  const std::string text = slurp(html);
  EXPECT_NE(text.find("<h3>Temperature model</h3>"), std::string::npos);
  std::size_t charts = 0;
  for (std::size_t at = text.find("<figure class=\"temperature\">"); at != std::string::npos;
       at = text.find("<figure class=\"temperature\">", at + 1))
    ++charts;
  EXPECT_EQ(charts, 12u);  // the default dependent coefficients
  EXPECT_NE(text.find("accel.x.bias against temperature"), std::string::npos);
}

}  // namespace
}  // namespace fogcal
