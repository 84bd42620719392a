#pragma once
// Runs over temperature on the in-process simulation, shared by tests/temperature_fit_test.cpp and
// benchmarks/temperature_fit_seeds.cpp: the default plan at 25, 45, 65 and 85 °C with the block
// drifting within each set point, and each estimated polynomial term against the truth.

#include <cstdint>
#include <string>
#include <vector>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/sim/in_process_bench.hpp"

namespace fogcal::test {

/// The six-position-24 plan with `dwell_frames` per static point.
inline calib::Plan short_plan(std::size_t dwell_frames) {
  calib::Plan plan = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  for (auto& st : plan.steps)
    if (auto* s = std::get_if<calib::StaticStep>(&st)) s->dwell_frames = dwell_frames;
  return plan;
}

inline calib::ProbeNoiseModel default_noise_model() {
  sim::WorldOptions o;
  o.noise = sim::NoisePreset::Default;
  return sim::noise_model_of(sim::random_world(o));
}

/// The set points of the plan; the block still drifts by ±1 °C per hour in each.
inline std::vector<sim::TemperatureSetPoint> calibration_set_points() {
  return {{25.0, 1.0}, {45.0, -1.0}, {65.0, 1.0}, {85.0, -1.0}};
}

struct ThermalRun {
  sim::WorldConfig world;
  calib::Observations obs;
};

inline ThermalRun thermal_run(std::uint64_t seed, sim::NoisePreset noise, const calib::Plan& plan) {
  sim::WorldOptions o;
  o.seed = seed;
  o.noise = noise;
  o.temperature_dependent = true;
  sim::World w(sim::random_world(o));
  ThermalRun r{w.config(), sim::run_plan_at_temperatures(w, plan, calibration_set_points())};
  return r;
}

/// The shape of a model (its coefficients and degrees, slopes zero): what the fit is told.
inline model::TemperatureModel shape_of(model::TemperatureModel m) {
  for (model::TemperatureTerm& t : m.terms) t.slopes.assign(t.slopes.size(), 0.0);
  return m;
}

struct TermError {
  std::string name;
  double error = 0.0;  // estimate − truth, in the term's unit
  double sigma = 0.0;
};

/// Every term the fit estimated against the truth's (0 where the truth has none), in the fit's order.
inline std::vector<TermError> term_errors(const calib::FullFitResult& fit, const model::TemperatureModel& truth) {
  std::vector<TermError> out;
  for (const calib::EstimatedValue& v : fit.temperature_values) {
    double t = 0.0;
    for (const model::TemperatureTerm& term : truth.terms)
      for (int k = 1; k <= term.degree(); ++k)
        if (model::temperature_term_name(term.coefficient, k) == v.name) t = term.slopes[static_cast<std::size_t>(k - 1)];
    out.push_back({v.name, v.value - t, v.sigma});
  }
  return out;
}

}  // namespace fogcal::test
