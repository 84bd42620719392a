// fogcal solve: the coefficients from a stored run or a points CSV.
#include "solve_command.hpp"
#include "command.hpp"

#include <algorithm>
#include <cmath>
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
#include "fogcal/calib/temperature_fit.hpp"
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
  std::string temperature = "auto";  // auto: the fit over temperature when the points span set points; off
  int max_degree = model::kMaxTemperatureDegree;  // of each polynomial, chosen from the data up to it
  bool json = false;
};

/// How many set points the static points span (calib::split_by_temperature's 3 °C gap): more than
/// one makes `fogcal solve` fit over temperature (docs/model.md §Temperature model).
std::size_t set_points_of(const calib::Observations& obs) {
  calib::Observations points = obs;
  points.turns.clear();
  if (points.points.empty()) return 0;
  for (const calib::StaticPoint& p : points.points)
    if (!std::isfinite(p.temperature)) return 1;
  return calib::split_by_temperature(points, calib::TemperatureFitOptions{}.set_point_gap).size();
}

nlohmann::json estimated_json(const calib::EstimatedValue& v) {
  return {{"name", v.name}, {"unit", v.unit}, {"estimate", v.value}, {"sigma", v.sigma}, {"expanded_uncertainty_k2", v.expanded}};
}

/// `over_temperature` of `fogcal solve --json` (docs/model.md §fogcal solve over temperature).
/// A term's truth (0 where the truth lists none) when solving with --truth.
double term_truth(const bench::TruthTemperatureModel& truth, const std::string& name) {
  const auto it = truth.terms.find(name);
  return it == truth.terms.end() ? 0.0 : it->second;
}

/// The truth's terms the fit did not estimate (its degree chosen lower), with their values.
std::vector<std::pair<std::string, double>> terms_not_estimated(const calib::TemperatureFitResult& r,
                                                                const bench::TruthTemperatureModel& truth) {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& [name, value] : truth.terms)
    if (std::none_of(r.joint.temperature_values.begin(), r.joint.temperature_values.end(),
                     [&](const calib::EstimatedValue& v) { return v.name == name; }))
      out.emplace_back(name, value);
  return out;
}

nlohmann::json over_temperature_json(const calib::TemperatureFitResult& r, const bench::TruthTemperatureModel* truth) {
  nlohmann::json terms = nlohmann::json::array(), degrees = nlohmann::json::array(), set_points = nlohmann::json::array();
  for (const calib::EstimatedValue& v : r.joint.temperature_values) {
    nlohmann::json t = estimated_json(v);
    if (truth) {
      const double error = v.value - term_truth(*truth, v.name);
      t["truth"] = term_truth(*truth, v.name);
      t["error"] = error;
      t["normalised_error"] = error / v.expanded;
    }
    terms.push_back(std::move(t));
  }
  for (const calib::DegreeChoice& d : r.degrees)
    degrees.push_back({{"coefficient", d.name}, {"degree", d.degree}, {"statistics", d.statistics}});
  for (const calib::SetPointFit& sp : r.set_points) {
    nlohmann::json e{{"temperature_degc", sp.temperature},
                     {"min_temperature_degc", sp.min_temperature},
                     {"max_temperature_degc", sp.max_temperature},
                     {"static_points", sp.points},
                     {"turns", sp.turns}};
    if (sp.fit) {
      e["chi2_per_dof"] = sp.fit->chi2_per_dof;
      e["coefficients"] = nlohmann::json::array();
      for (const calib::EstimatedValue& v : sp.fit->values) e["coefficients"].push_back(estimated_json(v));
    } else {
      e["error"] = sp.error;
    }
    set_points.push_back(std::move(e));
  }
  nlohmann::json out{{"reference_temperature_degc", r.joint.temperature_model->reference_temperature},
                     {"calibrated_range_degc", {{"min", r.min_temperature}, {"max", r.max_temperature}}},
                     {"joint_fits", r.fits},
                     {"terms", terms},
                     {"degrees", degrees},
                     {"set_points", set_points}};
  if (truth) {
    out["truth_terms_not_estimated"] = nlohmann::json::array();
    for (const auto& [name, value] : terms_not_estimated(r, *truth))
      out["truth_terms_not_estimated"].push_back({{"name", name}, {"truth", value}});
  }
  return out;
}

void print_over_temperature(const calib::TemperatureFitResult& r, const bench::TruthTemperatureModel* truth) {
  std::printf("fit over temperature: %zu set points, %.2f to %.2f degC; coefficients above at the reference %.1f degC\n",
              r.set_points.size(), r.min_temperature, r.max_temperature, r.joint.temperature_model->reference_temperature);
  std::printf("%-28s %-20s %14s %12s %12s", "temperature term", "unit", "estimate", "pred_sigma", "U(k=2)");
  if (truth) std::printf(" %14s %12s %8s", "truth", "error", "E_n");
  std::printf("\n");
  for (const calib::EstimatedValue& v : r.joint.temperature_values) {
    std::printf("%-28s %-20s %14.6g %12.4g %12.4g", v.name.c_str(), v.unit.c_str(), v.value, v.sigma, v.expanded);
    if (truth) {
      const double t = term_truth(*truth, v.name);
      std::printf(" %14.6g %12.4g %8.3f", t, v.value - t, (v.value - t) / v.expanded);
    }
    std::printf("\n");
  }
  if (truth)
    for (const auto& [name, value] : terms_not_estimated(r, *truth))
      std::printf("%-28s not estimated (its degree was chosen lower); truth %.6g\n", name.c_str(), value);
  std::printf("degrees chosen (Wald test of the highest term at 1 %%, %d joint fits):", r.fits);
  for (const calib::DegreeChoice& d : r.degrees) std::printf(" %s %d", d.name.c_str(), d.degree);
  std::printf("\n");
  for (const calib::SetPointFit& sp : r.set_points) {
    std::printf("set point %.2f degC (%.2f to %.2f): %zu static points, %zu turns, ", sp.temperature, sp.min_temperature,
                sp.max_temperature, sp.points, sp.turns);
    if (sp.fit)
      std::printf("its own full fit chi2/dof %.3f\n", sp.fit->chi2_per_dof);
    else
      std::printf("no full fit of its own: %s\n", sp.error.c_str());
  }
}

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
  std::vector<int> dependent;                   // the run's plan's [temperature_model], if it names any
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
    if (!h.plan_text.empty())
      dependent = bench::parse_plan(h.plan_text, o.store_path + " (plan of run " + std::to_string(id) + ")").temperature_dependent;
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
  std::optional<calib::TemperatureFitResult> over_temperature;
  const bool several_temperatures = o.temperature == "auto" && set_points_of(obs) > 1;
  if (several_temperatures && o.method != "full")
    throw bench::InputError(input + ": the points span several temperatures: the closed form has no temperature model; "
                            "solve with --method full, or --temperature off for one ordinary fit of them all");
  try {
    if (o.method == "full" && several_temperatures) {
      calib::TemperatureFitOptions to;
      to.fit.noise = noise;
      to.max_degree = o.max_degree;
      if (!dependent.empty()) to.dependent = dependent;
      over_temperature = calib::fit_over_temperature(obs, to);
      fit = over_temperature->joint;
      estimate = fit->coefficients;
    } else if (o.method == "full") {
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
    const std::string hint = std::string(e.what()).find("has no temperature") != std::string::npos
                                 ? " (stored before turns kept their temperature: solve with --temperature off for one "
                                   "ordinary fit of them all)"
                                 : "";
    throw bench::InputError(input + ": cannot solve: " + e.what() + hint);
  }
  const auto values = model::engineering_values(estimate);
  std::optional<std::vector<model::EngineeringValue>> truth;
  std::optional<bench::TruthTemperatureModel> truth_temperature;
  if (!o.truth_path.empty()) {
    truth = model::engineering_values(bench::load_truth_coefficients(o.truth_path, obs.nominal));
    // Over temperature: the truth's polynomials against the fit's terms (0 where it has none), at the same reference.
    if (over_temperature) {
      truth_temperature = bench::load_truth_temperature_model(o.truth_path);
      if (!truth_temperature) truth_temperature = bench::TruthTemperatureModel{over_temperature->joint.temperature_model->reference_temperature, {}};
      if (truth_temperature->reference_degc != over_temperature->joint.temperature_model->reference_temperature)
        throw bench::InputError(o.truth_path + ": temperature_model.reference_temperature_degC is " +
                                std::to_string(truth_temperature->reference_degc) + ", the fit's is " +
                                std::to_string(over_temperature->joint.temperature_model->reference_temperature) +
                                ": the terms cannot be compared");
    }
  }
  const bench::TruthTemperatureModel* truth_terms = truth_temperature ? &*truth_temperature : nullptr;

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
    if (over_temperature)
      saved.over_temperature = bench::SavedTemperatureFit{over_temperature->min_temperature, over_temperature->max_temperature,
                                                          over_temperature->degrees, over_temperature->set_points,
                                                          over_temperature->fits};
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
      if (over_temperature) j["over_temperature"] = over_temperature_json(*over_temperature, truth_terms);
      if (solution_id) j["solution_id"] = *solution_id;
      j["implausible"] = implausible;
    }
    std::cout << j.dump(2) << "\n";
    return implausible.empty() ? 0 : kImplausibleExit;
  }
  std::printf("fogcal solve: %s, %zu static points, %zu turns, %s%s\n", source.c_str(), obs.points.size(), obs.turns.size(),
              fit ? (fit->noise_model_weights ? "full fit, weighted by the noise model" : "full fit, weighted by the sample spreads")
                  : "closed form",
              over_temperature ? ", jointly over temperature" : "");
  if (fit) {
    print_full_fit_table(*fit, truth ? &*truth : nullptr, !implausible.empty());
    if (over_temperature) print_over_temperature(*over_temperature, truth_terms);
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
  c->add_option("--temperature", o->temperature,
                "auto (default): points at several temperatures are fitted jointly over temperature "
                "(docs/model.md §Temperature model); off: one ordinary full fit of them all")
      ->check(CLI::IsMember({"auto", "off"}));
  c->add_option("--max-degree", o->max_degree,
                "Over temperature: the highest degree of each polynomial, 1 to 3 (default 3); the degree is chosen "
                "from the data up to it")
      ->check(CLI::Range(1, model::kMaxTemperatureDegree));
  c->add_option("--truth", o->truth_path, "Probe truth (JSON, docs/truth-file.md): adds truth and error");
  c->add_flag("--json", o->json, "Print one JSON object");
  set_action(c, o, [store, points](const SolveOptions& options) {
    if (store->count() == 0 && points->count() == 0) throw CLI::RequiredError("--store or --points");
    return run(options);
  });
}

}  // namespace fogcal::cli
