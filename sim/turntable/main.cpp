// fogcal-sim: the simulated stand and thermal chamber (Modbus TCP and RTU) and probe (pty and TCP)
// around one World.
#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <cmath>
#include <iostream>
#include <optional>
#include <nlohmann/json.hpp>
#include <pthread.h>
#include <thread>

#include "fogcal/bench/build_info.hpp"
#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/turntable_map.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"
#include "simulator.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::units;

nlohmann::json truth_json(const sim::WorldConfig& w, const std::string& noise) {
  nlohmann::json j;
  j["seed"] = w.seed;
  j["coefficients"] = nlohmann::json::array();
  for (const auto& v : model::engineering_values(w.probe.coefficients))
    j["coefficients"].push_back({{"name", v.name}, {"unit", v.unit}, {"truth", v.value}});
  j["stand"] = {{"axis_count", w.stand.axis_count},
                {"north_offset_deg", w.stand.north_offset / kDeg},
                {"tilt_arcsec", w.stand.tilt / kArcsec},
                {"tilt_direction_deg", w.stand.tilt_direction / kDeg},
                {"positioning_error_arcsec", w.stand.positioning_error / kArcsec}};
  j["site"] = {{"latitude_deg", w.site.latitude / kDeg}, {"height_m", w.site.height},
               {"gravity_m_per_s2", w.site.gravity()}};
  nlohmann::json n;
  n["preset"] = noise;
  n["quantize"] = w.probe.noise.quantize;
  n["temperature_white_degC"] = w.probe.noise.temperature_white;
  const char* axis[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    const auto& g = w.probe.noise.gyro[i];
    n["gyro"][axis[i]] = {{"quantization_urad", g.quantization / kMicroRad},
                          {"angle_random_walk_deg_per_root_h", g.angle_random_walk / kDegPerRootHour},
                          {"bias_instability_deg_per_h", g.bias_instability / kDegPerHour},
                          {"rate_random_walk_deg_per_h_pow1_5", g.rate_random_walk / kDegPerHourPow1_5},
                          {"rate_ramp_deg_per_h2", g.rate_ramp / kDegPerHour2}};
    const auto& a = w.probe.noise.accel[i];
    n["accel"][axis[i]] = {{"white_ug_per_root_hz", a.white / kMicroG},
                           {"bias_instability_ug", a.bias_instability / kMicroG}};
  }
  j["noise"] = n;
  j["probe"] = {{"base_rate_hz", w.probe.sample_rate}, {"temperature_degC", w.probe.temperature}};
  const model::TemperatureModel& tm = w.probe.temperature_model;
  if (!tm.empty()) {  // docs/truth-file.md: the coefficients above are those at the reference temperature
    nlohmann::json terms = nlohmann::json::array();
    for (const model::TemperatureTerm& t : tm.terms)
      for (int k = 1; k <= t.degree(); ++k)
        terms.push_back({{"name", model::temperature_term_name(t.coefficient, k)},
                         {"unit", model::temperature_term_unit(t.coefficient, k)},
                         {"truth", t.slopes[static_cast<std::size_t>(k - 1)]}});
    j["temperature_model"] = {{"reference_temperature_degC", tm.reference_temperature}, {"terms", terms}};
  }
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"fogcal-sim: simulated calibration stand (Modbus) and probe (serial frames)"};
  app.set_version_flag("--version", std::string("fogcal-sim ") + fogcal::bench::software_version() + " (commit " +
                                         fogcal::bench::git_commit() + ")");
  std::uint64_t seed = 1;
  std::string noise = "default", truth_out, word_order = "ABCD", host = "127.0.0.1";
  double time_scale = 1.0;
  int modbus_port = 0, probe_port = 0, control_port = 0, chamber_port = 0, stand_axes = 3, rate = 10, base_rate = 50;
  std::vector<std::string> faults;
  std::string bench_path, map_path;
  bool temperature_dependent = false;
  app.add_option("--bench", bench_path,
                 "Bench file (docs/bench-file.md): site, stand axes, word order, probe rate and [simulator]; "
                 "options given here override it");
  app.add_option("--map", map_path,
                 "Serve the stand on this register map file (docs/turntable-maps.md) instead of map v1; "
                 "default: the bench file's [turntable] map, if it names one");
  app.add_option("--seed", seed, "Seed of the world");
  app.add_option("--noise", noise, "Noise preset: none, default, table1")
      ->check(CLI::IsMember({"none", "default", "table1"}));
  app.add_option("--time-scale", time_scale, "World time per wall-clock time")->check(CLI::Range(0.01, 10000.0));
  app.add_option("--truth-out", truth_out, "Write the truth (coefficients, stand, noise) as JSON");
  app.add_option("--modbus-port", modbus_port, "Modbus TCP port (0: a free port)")->check(CLI::Range(0, 65535));
  app.add_option("--probe-port", probe_port, "Probe TCP port (0: a free port)")->check(CLI::Range(0, 65535));
  app.add_option("--control-port", control_port, "Control port (0: a free port)")->check(CLI::Range(0, 65535));
  app.add_option("--chamber-port", chamber_port, "The thermal chamber's Modbus TCP port (0: a free port)")
      ->check(CLI::Range(0, 65535));
  double air_lag = 120.0, block_lag = 1200.0;
  app.add_option("--chamber-air-lag", air_lag, "The chamber air's first-order lag, s of world time (120)")
      ->check(CLI::Range(0.0, 1e6));
  app.add_option("--probe-block-lag", block_lag, "The probe block's lag behind the chamber air, s of world time (1200)")
      ->check(CLI::Range(0.0, 1e6));
  app.add_option("--listen", host, "Address to listen on (default loopback)");
  app.add_option("--stand-axes", stand_axes, "3 (full stand) or 1 (table, hand flips)")->check(CLI::IsMember({1, 3}));
  app.add_option("--word-order", word_order, "Word order of 32-bit registers: ABCD, CDAB, BADC, DCBA");
  app.add_option("--probe-rate", rate, "Probe output rate, Hz (divides the base rate)")->check(CLI::PositiveNumber);
  app.add_option("--base-rate", base_rate, "The World's internal sample rate, Hz")->check(CLI::Range(1, 1000));
  app.add_flag("--temperature-dependent", temperature_dependent,
               "Temperature-dependent coefficients drawn from the seed (docs/model.md §Temperature model)");
  app.add_option("--fault", faults, "A control command applied at start, e.g. \"probe-corrupt 0.01\" (repeatable)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // help and version: 0; a bad option: 2, like every bad input
    return rc == 0 ? 0 : 2;
  }

  try {
    std::optional<model::Site> site;
    std::optional<bench::BenchFile> bench_file;
    std::optional<wire::map::RegisterMap> map;
    sim::ChamberOptions chamber;
    model::ProbeType probe_type;  // the bench file's [probe.type], else the simulated type
    if (!bench_path.empty()) {
      bench_file = bench::load_bench(bench_path);
      const bench::BenchFile& b = *bench_file;
      const bench::SimulatorConfig& s = b.simulator;
      auto given = [&](const char* option) { return app.count(option) > 0; };
      site = b.site;
      probe_type = b.probe.type;
      if (!given("--seed") && s.seed) seed = *s.seed;
      if (!given("--noise") && s.noise) noise = *s.noise;
      if (!given("--time-scale") && s.time_scale) time_scale = *s.time_scale;
      if (!given("--stand-axes")) stand_axes = s.stand_axes.value_or(b.turntable.axes);
      if (!given("--word-order")) word_order = wire::to_string(s.word_order.value_or(b.turntable.word_order));
      if (!given("--probe-rate")) rate = static_cast<int>(std::lround(b.probe.sample_rate_hz));
      if (!given("--base-rate") && s.base_rate_hz) base_rate = *s.base_rate_hz;
      faults.insert(faults.begin(), s.faults.begin(), s.faults.end());
      map = b.turntable.map;
      if (b.chamber) {  // the chamber the bench file describes: its map, its ramp until one is written
        chamber.map = *b.chamber;
        chamber.ramp_degc_per_min = b.chamber->max_ramp_degc_per_min;
      }
      if (!given("--chamber-air-lag") && s.chamber_air_lag_s) air_lag = *s.chamber_air_lag_s;
      if (!given("--probe-block-lag") && s.probe_block_lag_s) block_lag = *s.probe_block_lag_s;
      if (rate <= 0 || base_rate % rate != 0)
        throw std::invalid_argument(bench_path + ": probe.sample_rate_hz " + std::to_string(rate) +
                                    " must divide the simulator's base rate " + std::to_string(base_rate));
    }
    if (!map_path.empty()) map = bench::load_turntable_map(map_path);
    const auto order = wire::parse_word_order(word_order);
    if (!order) throw std::invalid_argument("--word-order: '" + word_order + "' is not ABCD, CDAB, BADC or DCBA");
    sim::WorldOptions wo;
    wo.seed = seed;
    wo.noise = sim::parse_noise_preset(noise);
    wo.stand_axes = stand_axes;
    wo.nominal = probe_type.nominal();
    wo.temperature_dependent = temperature_dependent;
    if (site) {
      wo.latitude = site->latitude;
      wo.height = site->height;
    }
    sim::SimOptions o;
    o.world = sim::random_world(wo);
    o.world.probe.sample_rate = base_rate;
    if (site) o.world.site.surveyed_gravity = site->surveyed_gravity;
    if (bench_file) {
      // The stand moves as the bench file says it does (the stand-time model's profile and settle).
      for (std::size_t a = 0; a < 3; ++a)
        if (const auto& m = bench_file->turntable.motion[a]) o.world.stand.dynamics[a] = {m->rate, m->accel};
      if (bench_file->turntable.in_position_settle) o.stand.settle_time = *bench_file->turntable.in_position_settle;
    }
    o.stand.word_order = *order;
    o.stand.seed = seed;
    o.time_scale = time_scale;
    o.host = host;
    o.modbus_port = modbus_port;
    o.probe_port = probe_port;
    o.control_port = control_port;
    chamber.ambient_degc = o.world.probe.temperature;
    chamber.air_lag_s = air_lag;
    chamber.block_lag_s = block_lag;
    o.chamber = chamber;
    o.chamber_port = chamber_port;
    o.output_rate_hz = rate;
    o.map = map;
    o.probe_type = probe_type;

    if (!truth_out.empty()) {
      std::ofstream f(truth_out);
      if (!f) throw std::runtime_error("--truth-out: cannot write '" + truth_out + "'");
      f << truth_json(o.world, noise).dump(2) << "\n";
      if (!f) throw std::runtime_error("--truth-out: cannot write '" + truth_out + "'");
    }

    // SIGINT/SIGTERM go to one waiting thread, never into the servers' system calls.
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
    std::signal(SIGPIPE, SIG_IGN);

    sim::Simulator simulator(o);
    for (const auto& f : faults) {
      const std::string r = simulator.control(f);
      if (r.rfind("ok", 0) != 0) throw std::invalid_argument("--fault '" + f + "': " + r);
    }
    std::jthread waiter([&](std::stop_token st) {
      timespec ts{0, 100'000'000};
      while (!st.stop_requested()) {
        if (sigtimedwait(&signals, nullptr, &ts) > 0) {
          simulator.stop();
          return;
        }
      }
    });
    std::cout << simulator.endpoints_json() << std::endl;
    simulator.run();
    waiter.request_stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fogcal-sim: %s\n", e.what());
    return 2;
  }
}
