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
#include "fogcal/calib/closed_form.hpp"
#include "run_selection.hpp"

namespace fogcal::cli {

namespace {

struct SolveOptions {
  std::string store_path;
  std::string points_path;
  std::optional<std::int64_t> run;
  std::string method = "closed-form";
  std::string truth_path;
  bool json = false;
};

int run(const SolveOptions& o) {
  if (o.method != "closed-form") throw bench::InputError("--method " + o.method + ": not available in this build");
  calib::Observations obs;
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
    source = o.store_path + " run " + std::to_string(id) + " (plan " + h.plan_name + ", probe " + h.probe_serial + ")";
    where = {{"store", o.store_path}, {"run", id}, {"plan", h.plan_name}, {"probe_serial", h.probe_serial}};
  } else {
    obs = bench::load_points_csv(o.points_path);
    source = o.points_path;
    where = {{"points", o.points_path}};
  }

  model::CoefficientSet estimate;
  try {
    estimate = calib::solve_closed_form(obs);
  } catch (const std::invalid_argument& e) {
    throw bench::InputError((o.store_path.empty() ? o.points_path : o.store_path) + ": cannot solve: " + e.what());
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
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal solve: %s, %zu static points, %zu turns, closed form\n", source.c_str(), obs.points.size(),
              obs.turns.size());
  std::printf("%-24s %-16s %14s", "coefficient", "unit", "estimate");
  if (truth) std::printf(" %14s %12s", "truth", "error");
  std::printf("\n");
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::printf("%-24s %-16s %14.4f", values[i].name.c_str(), values[i].unit.c_str(), values[i].value);
    if (truth) std::printf(" %14.4f %12.4f", (*truth)[i].value, values[i].value - (*truth)[i].value);
    std::printf("\n");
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
  c->add_option("--method", o->method, "Solver: closed-form (full: not available in this build)")
      ->check(CLI::IsMember({"closed-form", "full"}));
  c->add_option("--truth", o->truth_path, "Probe truth (JSON, docs/truth-file.md): adds truth and error");
  c->add_flag("--json", o->json, "Print one JSON object");
  c->callback([o, store, points] {
    if (store->count() == 0 && points->count() == 0) throw CLI::RequiredError("--store or --points");
    throw CLI::RuntimeError(run(*o));
  });
}

}  // namespace fogcal::cli
