// The fit over temperature over many seeds (docs/benchmarks.md §Fit over temperature): the
// default plan at 25, 45, 65 and 85 °C on the in-process simulation with the default noise and a
// temperature-dependent truth (sim::random_temperature_model), the block drifting ±1 °C/h within
// each set point. For each seed:
//   fixed:  the joint fit at the truth's degrees — every polynomial term and the 33 coefficients
//           at the reference temperature against the truth: RMS of error/σ and k = 2 coverage;
//   chosen: calib::fit_over_temperature choosing the degrees — how often each coefficient gets the
//           truth's degree, and the RMS/σ and coverage of the terms it estimates.
// Usage: temperature_fit_seeds [SEEDS=100] [FIRST_SEED=20000]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>

#include "fogcal/calib/temperature_fit.hpp"
#include "temperature_runs.hpp"

namespace {

using namespace fogcal;

struct Tally {
  double sq = 0.0;
  int covered = 0, n = 0;
  void add(double error, double sigma) {
    sq += (error / sigma) * (error / sigma);
    covered += std::abs(error) <= 2.0 * sigma;
    ++n;
  }
};

void print(const std::map<std::string, Tally>& tallies, const char* what) {
  Tally all;
  for (const auto& [name, t] : tallies) {
    std::printf("%-8s %-28s n %4d  rms/sigma %.3f  k=2 coverage %5.1f %%\n", what, name.c_str(), t.n,
                std::sqrt(t.sq / t.n), 100.0 * t.covered / t.n);
    all.sq += t.sq;
    all.covered += t.covered;
    all.n += t.n;
  }
  if (tallies.size() > 1)
    std::printf("%-8s %-28s n %4d  rms/sigma %.3f  k=2 coverage %5.1f %%\n", what, "(all)", all.n,
                std::sqrt(all.sq / all.n), 100.0 * all.covered / all.n);
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 100;
  const std::uint64_t first = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 20000;
  const calib::Plan plan = test::short_plan(100);
  std::map<std::string, Tally> fixed_terms, fixed_reference, chosen_terms;
  std::map<std::string, int> right_degree, chosen_count;
  int fits = 0;
  for (int k = 0; k < seeds; ++k) {
    const test::ThermalRun run = test::thermal_run(first + static_cast<std::uint64_t>(k), sim::NoisePreset::Default, plan);
    const model::TemperatureModel& truth = run.world.probe.temperature_model;
    calib::FullFitOptions fo;
    fo.noise = sim::noise_model_of(run.world);
    fo.temperature = test::shape_of(truth);
    const calib::FullFitResult fixed = calib::fit_full(run.obs, fo);
    for (const test::TermError& e : test::term_errors(fixed, truth)) fixed_terms[e.name].add(e.error, e.sigma);
    const auto v0 = model::engineering_values(run.world.probe.coefficients);
    for (std::size_t i = 0; i < v0.size(); ++i)
      fixed_reference["(33 coefficients at 25 degC)"].add(fixed.values[i].value - v0[i].value, fixed.values[i].sigma);

    calib::TemperatureFitOptions to;
    to.fit.noise = fo.noise;
    to.per_temperature_fits = false;
    const calib::TemperatureFitResult chosen = calib::fit_over_temperature(run.obs, to);
    fits += chosen.fits;
    for (const calib::DegreeChoice& d : chosen.degrees) {
      int expected = 0;
      for (const model::TemperatureTerm& t : truth.terms)
        if (t.coefficient == d.coefficient) expected = t.degree();
      const std::string key = d.name + " (truth degree " + std::to_string(expected) + ")";
      right_degree[key] += d.degree == expected;
      ++chosen_count[key];
    }
    for (const test::TermError& e : test::term_errors(chosen.joint, truth)) chosen_terms[e.name].add(e.error, e.sigma);
  }
  std::printf("%d seeds from %llu, default noise, set points 25/45/65/85 degC drifting 1 degC/h\n", seeds,
              static_cast<unsigned long long>(first));
  print(fixed_terms, "fixed");
  print(fixed_reference, "fixed");
  print(chosen_terms, "chosen");
  for (const auto& [name, n] : chosen_count)
    std::printf("degree   %-40s right %3d of %d\n", name.c_str(), right_degree[name], n);
  std::printf("joint fits per seed to choose the degrees: %.2f\n", static_cast<double>(fits) / seeds);
  return 0;
}
