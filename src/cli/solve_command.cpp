// fogcal solve: the coefficients from a stored run or a points CSV.
#include "solve_command.hpp"
#include "command.hpp"

#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>

#include "coefficients_json.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/points_csv.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/truth_file.hpp"
#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/build_info.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/units.hpp"
#include "run_selection.hpp"

namespace fogcal::cli {

namespace {

struct SolveOptions {
  std::string store_path;
  std::string points_path;
  std::optional<std::int64_t> run;
  std::string method = "full";
  std::string truth_path;
  std::string bench_path;  // a bench file whose [probe.noise] weights the full fit
  bool json = false;
};

/// `fogcal solve`'s exit code for a result no probe could have (docs/errors.md).
constexpr int kImplausibleExit = 4;

int run(const SolveOptions& o) {
  calib::Observations obs;
  std::optional<calib::ProbeNoiseModel> noise;  // from the bench file's [probe.noise], if any
  std::string noise_source;                     // where it came from
  std::optional<bench::ProbeConfig> probe;      // the bench file's [probe]: the plausibility bounds
  std::string source;
  nlohmann::json where;
  std::unique_ptr<bench::RunStore> store;
  std::int64_t id = 0;
  if (!o.store_path.empty()) {
    store = bench::RunStore::open_existing(o.store_path);
    id = select_run(*store, o.run);
    const bench::RunHeader h = store->run(id);
    const std::string missing = missing_steps(*store, id);
    if (!missing.empty())
      throw bench::StoreError(o.store_path + ": run " + std::to_string(id) + " is incomplete: steps " + missing +
                              " of " + std::to_string(h.step_count) + " not completed");
    obs = store->observations(id);
    if (o.method == "full" && o.bench_path.empty() && !h.bench_text.empty()) {
      probe = bench::parse_bench(h.bench_text, o.store_path + " (bench file of run " + std::to_string(id) + ")").probe;
      noise = probe->noise;
      if (noise) noise_source = "the run's bench file [probe.noise]";
    }
    source = o.store_path + " run " + std::to_string(id) + " (plan " + h.plan_name + ", probe " + h.probe_serial + ")";
    where = {{"store", o.store_path}, {"run", id}, {"plan", h.plan_name}, {"probe_serial", h.probe_serial}};
  } else {
    obs = bench::load_points_csv(o.points_path);
    source = o.points_path;
    where = {{"points", o.points_path}};
  }

  if (!o.bench_path.empty()) {
    probe = bench::load_bench(o.bench_path).probe;
    noise = probe->noise;
    noise_source = noise ? o.bench_path + " [probe.noise]" : "";
  }
  // The noise model's sample period is the observations' own (a point's duration over its frames),
  // whichever bench file the model came from.
  if (noise && !obs.points.empty() && obs.points.front().samples > 0)
    noise->sample_period = obs.points.front().duration / static_cast<double>(obs.points.front().samples);

  const std::string input = o.store_path.empty() ? o.points_path : o.store_path;
  model::CoefficientSet estimate;
  std::optional<calib::FullFitResult> fit;
  try {
    if (o.method == "full") {
      calib::FullFitOptions fo;
      fo.noise = noise;
      fit = calib::fit_full(obs, fo);
      estimate = fit->coefficients;
    } else {
      estimate = calib::solve_closed_form(obs);
    }
  } catch (const calib::UnobservableError& e) {
    throw bench::InputError(input + ": cannot solve: " + e.what());
  } catch (const std::invalid_argument& e) {
    throw bench::InputError(input + ": cannot solve: " + e.what());
  }
  const auto values = model::engineering_values(estimate);
  std::optional<std::vector<model::EngineeringValue>> truth;
  if (!o.truth_path.empty())
    truth = model::engineering_values(bench::load_truth_coefficients(o.truth_path, obs.nominal));

  // A result no probe could have (docs/model.md §Plausibility) is printed, said so, and not kept:
  // fogcal export must not make a coefficient file of it.
  std::vector<std::string> implausible;
  if (fit) {
    calib::PlausibilityBounds bounds;
    if (probe) {
      bounds.scale_error = probe->scale_error_limit_ppm * 1e-6;
      bounds.misalignment = probe->misalignment_limit_deg * units::kDeg;
    }
    implausible = calib::implausibilities(*fit, bounds);
  }
  // A stored run's full fit is kept in the store: export and report read it (docs/run-store.md).
  std::optional<std::int64_t> solution_id;
  if (store && fit && implausible.empty()) {
    bench::SavedSolution saved;
    saved.run = id;
    saved.software_version = bench::software_version();
    saved.git_commit = bench::git_commit();
    saved.noise_source = noise_source;
    saved.fit = *fit;
    solution_id = store->save_solution(saved);
  }

  if (o.json) {
    nlohmann::json j = where;
    j["method"] = o.method;
    j["static_points"] = obs.points.size();
    j["turns"] = obs.turns.size();
    j["coefficients"] = coefficients_json(values, truth ? &*truth : nullptr);
    if (fit) {
      for (std::size_t i = 0; i < values.size(); ++i) {
        j["coefficients"][i]["predicted_sigma"] = fit->values[i].sigma;
        j["coefficients"][i]["expanded_uncertainty_k2"] = fit->values[i].expanded;
      }
      j.update(full_fit_json(*fit, obs));
      if (solution_id) j["solution_id"] = *solution_id;
      j["implausible"] = implausible;
    }
    std::cout << j.dump(2) << "\n";
    return implausible.empty() ? 0 : kImplausibleExit;
  }
  std::printf("fogcal solve: %s, %zu static points, %zu turns, %s\n", source.c_str(), obs.points.size(), obs.turns.size(),
              fit ? (fit->noise_model_weights ? "full fit, weighted by the noise model" : "full fit, weighted by the sample spreads")
                  : "closed form");
  if (fit) {
    print_full_fit_table(*fit, truth ? &*truth : nullptr, !implausible.empty());
    if (solution_id) std::printf("solution %lld saved in %s\n", static_cast<long long>(*solution_id), o.store_path.c_str());
    if (!implausible.empty()) {
      std::printf("IMPLAUSIBLE: no probe has these values; this is not a calibration:\n");
      for (const std::string& line : implausible) std::printf("  %s\n", line.c_str());
      std::printf("Check the bench's wiring and conventions before re-acquiring anything (re-acquiring cannot fix "
                  "this): the stand's positive azimuth turns clockwise seen from above, its inclination and "
                  "toolface senses, the probe's channel signs and axis mapping and its nominal scales "
                  "(docs/conventions.md, docs/bench-file.md [probe]). The solution is not saved%s.\n",
                  store ? ": fogcal export will not use it" : "");
    }
    return implausible.empty() ? 0 : kImplausibleExit;
  }
  std::printf("%-24s %-16s", "coefficient", "unit");
  if (truth) std::printf(" %14s", "truth");
  std::printf(" %14s", "estimate");
  if (truth) std::printf(" %12s", "error");
  std::printf("\n");
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::printf("%-24s %-16s", values[i].name.c_str(), values[i].unit.c_str());
    if (truth) std::printf(" %14.4f", (*truth)[i].value);
    std::printf(" %14.4f", values[i].value);
    if (truth) std::printf(" %12.4f", values[i].value - (*truth)[i].value);
    std::printf("\n");
  }
  std::printf("(the closed form gives no uncertainties and is not kept in the store; the full fit, the default, does)\n");
  return 0;
}

}  // namespace

void add_solve_command(CLI::App& app) {
  auto o = std::make_shared<SolveOptions>();
  CLI::App* c = app.add_subcommand("solve", "Solve for the coefficients from a stored run or a points CSV");
  auto* store = add_store_option(c, o->store_path);
  auto* points = c->add_option("--points", o->points_path, "Points CSV (docs/points-csv.md)");
  store->excludes(points);
  add_run_option(c, o->run, "Run id in the store (default: the latest run)")->needs(store);
  c->add_option("--method", o->method, "Solver: full (default, docs/model.md §Full fit) or closed-form")
      ->check(CLI::IsMember({"closed-form", "full"}));
  c->add_option("--bench", o->bench_path,
                "Bench file whose [probe.noise] weights the full fit (default: the run's own bench file; without "
                "one, the sample spreads)");
  c->add_option("--truth", o->truth_path, "Probe truth (JSON, docs/truth-file.md): adds truth and error");
  c->add_flag("--json", o->json, "Print one JSON object");
  set_action(c, o, [store, points](const SolveOptions& options) {
    if (store->count() == 0 && points->count() == 0) throw CLI::RequiredError("--store or --points");
    return run(options);
  });
}

}  // namespace fogcal::cli
