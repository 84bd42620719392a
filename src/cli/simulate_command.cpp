// fogcal simulate: run a plan on the in-process world, solve, compare with the truth.
#include "simulate_command.hpp"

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
  std::string truth_path;  // coefficients of the simulated probe; random from the seed when empty
  std::optional<model::CoefficientSet> truth;
};

struct RunResult {
  std::vector<model::EngineeringValue> truth, estimate;
  std::vector<double> predicted_sigma;  // from the noise model, for this run's plan and truth
};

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
  return {model::engineering_values(truth), model::engineering_values(calib::solve_closed_form(obs)),
          calib::predict_errors(obs, sim::noise_model_of(world.config()), truth, calib::solve_closed_form)};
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
  std::vector<double> rms(n, 0.0), predicted(n, 0.0);  // RMS over the runs of errors and of predictions
  for (const RunResult& r : results)
    for (std::size_t i = 0; i < n; ++i) {
      const double e = r.estimate[i].value - r.truth[i].value;
      rms[i] += e * e;
      predicted[i] += r.predicted_sigma[i] * r.predicted_sigma[i];
    }
  for (double& v : rms) v = std::sqrt(v / static_cast<double>(results.size()));
  for (double& v : predicted) v = std::sqrt(v / static_cast<double>(results.size()));

  const RunResult& first = results.front();
  if (o.json) {
    nlohmann::json j;
    j["plan"] = plan.name;
    j["noise"] = o.noise;
    j["method"] = "closed-form";
    j["seed"] = o.seed;
    j["runs"] = o.runs;
    j["coefficients"] = nlohmann::json::array();
    for (std::size_t i = 0; i < n; ++i) {
      nlohmann::json c = coefficient_json(first.estimate[i], &first.truth[i]);
      c["predicted_sigma"] = predicted[i];
      if (o.runs > 1) c["rms_error"] = rms[i];
      j["coefficients"].push_back(c);
    }
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal simulate: plan %s, noise %s, seed %llu, %d run%s, closed form\n", plan.name.c_str(),
              o.noise.c_str(), static_cast<unsigned long long>(o.seed), o.runs, o.runs == 1 ? "" : "s");
  std::printf("%-24s %-16s %14s %14s %12s %12s", "coefficient", "unit", "truth", "estimate", "error",
              "pred_sigma");
  if (o.runs > 1) std::printf(" %12s", "rms_error");
  std::printf("\n");
  for (std::size_t i = 0; i < n; ++i) {
    std::printf("%-24s %-16s %14.4f %14.4f %12.4f %12.4f", first.truth[i].name.c_str(),
                first.truth[i].unit.c_str(), first.truth[i].value, first.estimate[i].value,
                first.estimate[i].value - first.truth[i].value, predicted[i]);
    if (o.runs > 1) std::printf(" %12.4f", rms[i]);
    std::printf("\n");
  }
  std::printf("(pred_sigma: RMS error the noise model predicts for this plan, docs/model.md)\n");
  if (o.runs > 1) std::printf("(truth, estimate and error of the first run; rms_error over all %d runs)\n", o.runs);
  return 0;
}

}  // namespace

void add_simulate_command(CLI::App& app) {
  auto o = std::make_shared<SimulateOptions>();
  CLI::App* c = app.add_subcommand("simulate", "Run a plan on the in-process simulated bench, solve, compare with truth");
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
  c->add_option("--threads", o->threads, "Worker threads for --runs (default: all cores)")->check(CLI::NonNegativeNumber);
  c->callback([o] { throw CLI::RuntimeError(run(*o)); });
}

}  // namespace fogcal::cli
