// fogcal simulate: run a plan on the in-process world, solve, compare with the truth.
#include "simulate_command.hpp"
#include "command.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <thread>

#include "coefficients_json.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/truth_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"

namespace fogcal::cli {

namespace {

struct SimulateOptions {
  std::string plan_path;
  std::string noise = "default";
  std::uint64_t seed = 1;
  int runs = 1;
  bool json = false;
  int stand_axes = 3;
  double tilt_arcmin = 6.0;
  double positioning_error_arcsec = 10.0;
  std::size_t dwell_frames = 0;  // 0: as in the plan
  int threads = 0;
  std::string method = "full";  // full | closed-form
  std::string truth_path;  // coefficients of the simulated probe; random from the seed when empty
  std::optional<model::CoefficientSet> truth;
};

// Truth, estimate and σ of one stand quantity (bench information, full fit only).
struct StandValue {
  double truth = 0.0, estimate = 0.0, sigma = 0.0;
  double error() const { return estimate - truth; }
};

struct RunResult {
  std::vector<model::EngineeringValue> truth, estimate;
  std::vector<double> predicted_sigma;  // from the noise model, for this run's plan and truth
  // Full fit only:
  StandValue tilt_arcmin, tilt_direction_deg, north_offset_deg;
  double chi2_per_dof = 0.0;
  std::vector<std::string> flagged;     // observations the diagnostics flag for re-acquisition
};

calib::ProbeNoiseModel weighting_noise(const sim::WorldConfig& world, sim::NoisePreset preset) {
  if (preset != sim::NoisePreset::None) return sim::noise_model_of(world);
  // Nothing to weight by: the default preset's noise model weights the fit, so that its
  // predicted_sigma shows what that noise would give (docs/model.md §Full fit).
  sim::WorldConfig with_noise = world;
  with_noise.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::Default);
  return sim::noise_model_of(with_noise);
}

RunResult simulate_one(const SimulateOptions& o, const calib::Plan& plan, std::uint64_t seed) {
  sim::WorldOptions w;
  w.seed = seed;
  w.noise = sim::parse_noise_preset(o.noise);
  w.stand_axes = o.stand_axes;
  w.tilt = o.tilt_arcmin * units::kArcmin;
  w.positioning_error = o.positioning_error_arcsec * units::kArcsec;
  w.coefficients = o.truth;
  sim::World world(sim::random_world(w));
  const calib::Observations obs = sim::run_plan(world, plan);
  const model::CoefficientSet& truth = world.config().probe.coefficients;
  RunResult r;
  r.truth = model::engineering_values(truth);
  if (o.method == "closed-form") {
    r.estimate = model::engineering_values(calib::solve_closed_form(obs));
    r.predicted_sigma =
        calib::predict_errors(obs, sim::noise_model_of(world.config()), truth, calib::solve_closed_form);
    return r;
  }
  calib::FullFitOptions fo;
  fo.noise = weighting_noise(world.config(), w.noise);
  const calib::FullFitResult fit = calib::fit_full(obs, fo);
  for (const calib::EstimatedValue& v : fit.values) {
    r.estimate.push_back({v.name, v.unit, v.value});
    r.predicted_sigma.push_back(v.sigma);
  }
  const sim::StandTruth& st = world.config().stand;
  r.tilt_arcmin = {st.tilt / units::kArcmin, fit.stand.tilt / units::kArcmin, fit.stand.tilt_sigma / units::kArcmin};
  // Directions and offsets compared on the circle: the estimate is reported next to the truth's branch.
  const double dir = st.tilt_direction + model::wrap_pi(fit.stand.tilt_direction - st.tilt_direction);
  r.tilt_direction_deg = {st.tilt_direction / units::kDeg, dir / units::kDeg, fit.stand.tilt_direction_sigma / units::kDeg};
  const double north = st.north_offset + model::wrap_pi(fit.stand.north_offset - st.north_offset);
  r.north_offset_deg = {st.north_offset / units::kDeg, north / units::kDeg, fit.stand.north_offset_sigma / units::kDeg};
  r.chi2_per_dof = fit.chi2_per_dof;
  for (const calib::ObservationDiagnostic& d : fit.diagnostics)
    if (d.reacquire)
      r.flagged.push_back((d.kind == calib::ObservationDiagnostic::Kind::StaticPoint ? "point " : "turn ") +
                          std::to_string(d.index));
  return r;
}

int run(SimulateOptions& o) {
  if (!o.truth_path.empty()) o.truth = bench::load_truth_coefficients(o.truth_path);
  calib::Plan plan = bench::load_plan(o.plan_path);
  if (o.dwell_frames > 0)
    for (auto& s : plan.steps)
      if (auto* st = std::get_if<calib::StaticStep>(&s)) st->dwell_frames = o.dwell_frames;
  sim::parse_noise_preset(o.noise);  // validate before starting threads

  std::vector<RunResult> results(static_cast<std::size_t>(o.runs));
  const unsigned threads = o.threads > 0 ? static_cast<unsigned>(o.threads)
                                         : std::max(1u, std::thread::hardware_concurrency());
  {
    std::vector<std::jthread> pool;
    std::exception_ptr error;
    std::mutex error_mutex;
    for (unsigned t = 0; t < std::min<unsigned>(threads, static_cast<unsigned>(o.runs)); ++t)
      pool.emplace_back([&, t] {
        for (std::size_t k = t; k < results.size(); k += threads) {
          try {
            results[k] = simulate_one(o, plan, o.seed + k);
          } catch (...) {
            std::lock_guard lock(error_mutex);
            if (!error) error = std::current_exception();
            return;
          }
        }
      });
    pool.clear();
    if (error) std::rethrow_exception(error);
  }

  const std::size_t n = results.front().truth.size();
  const double runs = static_cast<double>(results.size());
  // RMS over the runs of errors and of predictions; fraction of runs whose k = 2 interval held the truth.
  std::vector<double> rms(n, 0.0), predicted(n, 0.0), coverage(n, 0.0);
  double covered_all = 0.0;
  for (const RunResult& r : results)
    for (std::size_t i = 0; i < n; ++i) {
      const double e = r.estimate[i].value - r.truth[i].value;
      rms[i] += e * e;
      predicted[i] += r.predicted_sigma[i] * r.predicted_sigma[i];
      const bool held = std::abs(e) <= 2.0 * r.predicted_sigma[i];
      coverage[i] += held ? 1.0 : 0.0;
      covered_all += held ? 1.0 : 0.0;
    }
  for (double& v : rms) v = std::sqrt(v / runs);
  for (double& v : predicted) v = std::sqrt(v / runs);
  for (double& v : coverage) v /= runs;
  const double coverage_all = covered_all / (runs * static_cast<double>(n));
  const bool full = o.method == "full";
  auto stand_rms = [&](StandValue RunResult::*member) {
    double e2 = 0.0, s2 = 0.0, held = 0.0;
    for (const RunResult& r : results) {
      const StandValue& v = r.*member;
      e2 += v.error() * v.error();
      s2 += v.sigma * v.sigma;
      held += std::abs(v.error()) <= 2.0 * v.sigma ? 1.0 : 0.0;
    }
    return std::array<double, 3>{std::sqrt(e2 / runs), std::sqrt(s2 / runs), held / runs};
  };

  const RunResult& first = results.front();
  if (o.json) {
    nlohmann::json j;
    j["plan"] = plan.name;
    j["noise"] = o.noise;
    j["method"] = o.method;
    j["seed"] = o.seed;
    j["runs"] = o.runs;
    j["coefficients"] = nlohmann::json::array();
    for (std::size_t i = 0; i < n; ++i) {
      nlohmann::json c = coefficient_json(first.estimate[i], &first.truth[i]);
      c["predicted_sigma"] = predicted[i];
      if (o.runs > 1) {
        c["rms_error"] = rms[i];
        c["coverage_k2"] = coverage[i];
      }
      j["coefficients"].push_back(c);
    }
    j["coverage_k2"] = coverage_all;
    if (full) {
      nlohmann::json stand;
      auto put = [&](const char* key, StandValue RunResult::*member) {
        const StandValue& v = first.*member;
        nlohmann::json e{{"truth", v.truth}, {"estimate", v.estimate}, {"error", v.error()}, {"sigma", v.sigma}};
        if (o.runs > 1) {
          const auto a = stand_rms(member);
          e["rms_error"] = a[0];
          e["predicted_sigma"] = a[1];
          e["coverage_k2"] = a[2];
        }
        stand[key] = e;
      };
      put("tilt_arcmin", &RunResult::tilt_arcmin);
      put("tilt_direction_deg", &RunResult::tilt_direction_deg);
      put("north_offset_deg", &RunResult::north_offset_deg);
      j["stand"] = stand;
      j["chi2_per_dof"] = first.chi2_per_dof;
      j["reacquire"] = first.flagged;
    }
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal simulate: plan %s, noise %s, seed %llu, %d run%s, %s\n", plan.name.c_str(),
              o.noise.c_str(), static_cast<unsigned long long>(o.seed), o.runs, o.runs == 1 ? "" : "s",
              full ? "full fit" : "closed form");
  std::printf("%-24s %-16s %14s %14s %12s %12s", "coefficient", "unit", "truth", "estimate", "error",
              "pred_sigma");
  if (o.runs > 1) std::printf(" %12s %9s", "rms_error", "cover_k2");
  std::printf("\n");
  for (std::size_t i = 0; i < n; ++i) {
    std::printf("%-24s %-16s %14.4f %14.4f %12.4f %12.4f", first.truth[i].name.c_str(),
                first.truth[i].unit.c_str(), first.truth[i].value, first.estimate[i].value,
                first.estimate[i].value - first.truth[i].value, predicted[i]);
    if (o.runs > 1) std::printf(" %12.4f %9.3f", rms[i], coverage[i]);
    std::printf("\n");
  }
  if (full) {
    auto line = [&](const char* name, StandValue RunResult::*member) {
      const StandValue& v = first.*member;
      std::printf("%-24s %-16s %14.4f %14.4f %12.4f %12.4f", name, "", v.truth, v.estimate, v.error(), v.sigma);
      if (o.runs > 1) {
        const auto a = stand_rms(member);
        std::printf(" %12.4f %9.3f", a[0], a[2]);
      }
      std::printf("\n");
    };
    line("stand.tilt_arcmin", &RunResult::tilt_arcmin);
    line("stand.tilt_direction_deg", &RunResult::tilt_direction_deg);
    line("stand.north_offset_deg", &RunResult::north_offset_deg);
    std::printf("chi2/dof %.3f (first run)", first.chi2_per_dof);
    for (const std::string& f : first.flagged) std::printf("; re-acquire %s", f.c_str());
    std::printf("\n");
  }
  if (o.runs > 1) std::printf("coverage_k2 over all runs and coefficients: %.4f\n", coverage_all);
  std::printf("(pred_sigma: %s, docs/model.md)\n",
              full ? "1 sigma of the full fit from the noise model" : "RMS error the noise model predicts for this plan");
  if (o.runs > 1) std::printf("(truth, estimate and error of the first run; rms_error over all %d runs)\n", o.runs);
  return 0;
}

}  // namespace

void add_simulate_command(CLI::App& app) {
  auto [c, o] = add_command<SimulateOptions>(app, "simulate", "Run a plan on the in-process simulated bench, solve, compare with truth", run);
  c->add_option("--plan", o->plan_path, "Plan file (TOML)")->required();
  c->add_option("--noise", o->noise, "Noise preset: none, default, table1")
      ->check(CLI::IsMember({"none", "default", "table1"}));
  c->add_option("--seed", o->seed, "Seed of the first run");
  c->add_option("--runs", o->runs, "Number of runs (seeds seed, seed+1, ...)")->check(CLI::PositiveNumber);
  c->add_flag("--json", o->json, "Print one JSON object");
  c->add_option("--stand-axes", o->stand_axes, "Stand axes: 3 (full stand) or 1 (table, hand flips)")
      ->check(CLI::IsMember({1, 3}));
  c->add_option("--tilt-arcmin", o->tilt_arcmin, "Stand tilt from the vertical, arcmin")->check(CLI::Range(0.0, 600.0));
  c->add_option("--positioning-error-arcsec", o->positioning_error_arcsec, "Stand positioning error bound, arcsec")
      ->check(CLI::Range(0.0, 3600.0));
  c->add_option("--dwell-frames", o->dwell_frames, "Override the plan's dwell of every static point, frames")
      ->check(CLI::PositiveNumber);
  c->add_option("--truth", o->truth_path,
                 "Probe coefficients to simulate (JSON, docs/truth-file.md); random from the seed if not given");
  c->add_option("--method", o->method, "Solver: full (default) or closed-form")
      ->check(CLI::IsMember({"full", "closed-form"}));
  c->add_option("--threads", o->threads, "Worker threads for --runs (default: all cores)")->check(CLI::NonNegativeNumber);
}

}  // namespace fogcal::cli
