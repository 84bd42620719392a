// fogcal solve: the coefficients from a stored run or a points CSV.
#include "solve_command.hpp"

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

int run(const SolveOptions& o) {
  calib::Observations obs;
  std::optional<calib::ProbeNoiseModel> noise;  // from the bench file's [probe.noise], if any
  std::string source;
  nlohmann::json where;
  if (!o.store_path.empty()) {
    const auto store = bench::RunStore::open_existing(o.store_path);
    const std::int64_t id = select_run(*store, o.run);
    const bench::RunHeader h = store->run(id);
    const std::string missing = missing_steps(*store, id);
    if (!missing.empty())
      throw bench::StoreError(o.store_path + ": run " + std::to_string(id) + " is incomplete: steps " + missing +
                              " of " + std::to_string(h.step_count) + " not completed");
    obs = store->observations(id);
    if (o.method == "full" && o.bench_path.empty() && !h.bench_text.empty())
      noise = bench::parse_bench(h.bench_text, o.store_path + " (bench file of run " + std::to_string(id) + ")").probe.noise;
    source = o.store_path + " run " + std::to_string(id) + " (plan " + h.plan_name + ", probe " + h.probe_serial + ")";
    where = {{"store", o.store_path}, {"run", id}, {"plan", h.plan_name}, {"probe_serial", h.probe_serial}};
  } else {
    obs = bench::load_points_csv(o.points_path);
    source = o.points_path;
    where = {{"points", o.points_path}};
  }

  if (!o.bench_path.empty()) noise = bench::load_bench(o.bench_path).probe.noise;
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
      j["weights"] = fit->noise_model_weights ? "noise model" : "sample spread";
      j["chi2_per_dof"] = fit->chi2_per_dof;
      j["covariance_scale"] = fit->covariance_scale;
      const calib::StandEstimate& st = fit->stand;
      j["stand"] = {{"tilt_arcmin", {{"estimate", st.tilt / units::kArcmin}, {"sigma", st.tilt_sigma / units::kArcmin}}},
                    {"tilt_direction_deg", {{"estimate", st.tilt_direction / units::kDeg}, {"sigma", st.tilt_direction_sigma / units::kDeg}}},
                    {"north_offset_deg", {{"estimate", st.north_offset / units::kDeg}, {"sigma", st.north_offset_sigma / units::kDeg}}}};
      nlohmann::json diagnostics = nlohmann::json::array(), reacquire = nlohmann::json::array();
      for (const calib::ObservationDiagnostic& d : fit->diagnostics) {
        const bool point = d.kind == calib::ObservationDiagnostic::Kind::StaticPoint;
        nlohmann::json e{{"kind", point ? "static" : "turn"},
                         {"index", d.index},
                         {"up", model::to_string(d.up)},
                         {point ? "heading_deg" : "angle_deg", d.heading / units::kDeg},
                         {"normalised_residual", d.normalised},
                         {"reacquire", d.reacquire}};
        if (d.reacquire) reacquire.push_back(e);
        diagnostics.push_back(std::move(e));
      }
      j["diagnostics"] = diagnostics;
      j["reacquire"] = reacquire;
      nlohmann::json correlation = nlohmann::json::array();
      for (Eigen::Index r = 0; r < fit->correlation.rows(); ++r) {
        nlohmann::json row = nlohmann::json::array();
        for (Eigen::Index c = 0; c < fit->correlation.cols(); ++c) row.push_back(fit->correlation(r, c));
        correlation.push_back(row);
      }
      j["correlation"] = correlation;
    }
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal solve: %s, %zu static points, %zu turns, %s\n", source.c_str(), obs.points.size(), obs.turns.size(),
              fit ? (fit->noise_model_weights ? "full fit, weighted by the noise model" : "full fit, weighted by the sample spreads")
                  : "closed form");
  std::printf("%-24s %-16s %14s", "coefficient", "unit", "estimate");
  if (fit) std::printf(" %10s %10s", "sigma", "U(k=2)");
  if (truth) std::printf(" %14s %12s", "truth", "error");
  std::printf("\n");
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::printf("%-24s %-16s %14.4f", values[i].name.c_str(), values[i].unit.c_str(), values[i].value);
    if (fit) std::printf(" %10.4f %10.4f", fit->values[i].sigma, fit->values[i].expanded);
    if (truth) std::printf(" %14.4f %12.4f", (*truth)[i].value, values[i].value - (*truth)[i].value);
    std::printf("\n");
  }
  if (fit) {
    const calib::StandEstimate& st = fit->stand;
    std::printf("stand: tilt %.3f ± %.3f arcmin towards %.1f deg, north offset %.4f ± %.4f deg; chi2/dof %.3f\n",
                st.tilt / units::kArcmin, st.tilt_sigma / units::kArcmin, st.tilt_direction / units::kDeg,
                st.north_offset / units::kDeg, st.north_offset_sigma / units::kDeg, fit->chi2_per_dof);
    for (const calib::ObservationDiagnostic& d : fit->diagnostics)
      if (d.reacquire)
        std::printf("re-acquire: %s %zu (%s up, %.1f deg): normalised residual %.1f sigma\n",
                    d.kind == calib::ObservationDiagnostic::Kind::StaticPoint ? "static point" : "turn", d.index,
                    model::to_string(d.up).c_str(), d.heading / units::kDeg, d.normalised);
  }
  return 0;
}

}  // namespace

void add_solve_command(CLI::App& app) {
  auto o = std::make_shared<SolveOptions>();
  CLI::App* c = app.add_subcommand("solve", "Solve for the coefficients from a stored run or a points CSV");
  auto* store = c->add_option("--store", o->store_path, "Run store (SQLite, docs/run-store.md)");
  auto* points = c->add_option("--points", o->points_path, "Points CSV (docs/points-csv.md)");
  store->excludes(points);
  c->add_option("--run", o->run, "Run id in the store (default: the latest run)")->needs(store);
  c->add_option("--method", o->method, "Solver: full (default, docs/model.md §Full fit) or closed-form")
      ->check(CLI::IsMember({"closed-form", "full"}));
  c->add_option("--bench", o->bench_path,
                "Bench file whose [probe.noise] weights the full fit (default: the run's own bench file; without "
                "one, the sample spreads)");
  c->add_option("--truth", o->truth_path, "Probe truth (JSON, docs/truth-file.md): adds truth and error");
  c->add_flag("--json", o->json, "Print one JSON object");
  c->callback([o, store, points] {
    if (store->count() == 0 && points->count() == 0) throw CLI::RequiredError("--store or --points");
    throw CLI::RuntimeError(run(*o));
  });
}

}  // namespace fogcal::cli
