// fogcal plan: a plan's stand time and predicted σ before the stand is booked, and the search for
// the plan of least stand time that meets a target σ (docs/plan-design.md).
#include "plan_command.hpp"
#include "command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/plan_writer.hpp"
#include "fogcal/bench/stand_time_model.hpp"
#include "fogcal/calib/plan_design.hpp"
#include "fogcal/calib/stand_time.hpp"
#include "fogcal/sim/plan_prediction.hpp"
#include "run_selection.hpp"

namespace fogcal::cli {

namespace {

struct PlanOptions {
  std::string bench_path, plan_path, sigma_path, out_path, store_path;
  std::optional<std::int64_t> run;
  bool json = false;
  double min_settle = 1.0;
};

std::string fixed(double v, int precision) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", precision, v);
  return b;
}

/// The paper plan shipped with fogcal: installed (share/fogcal/plans) or in the source tree.
std::string default_target() {
  for (const char* dir : {FOGCAL_INSTALLED_PLANS, FOGCAL_SOURCE_PLANS}) {
    const std::filesystem::path p = std::filesystem::path(dir) / "six-position-24.toml";
    if (std::filesystem::exists(p)) return p.string();
  }
  throw bench::InputError(std::string("--target: not given, and the paper plan six-position-24.toml is in neither ") +
                          FOGCAL_INSTALLED_PLANS + " nor " + FOGCAL_SOURCE_PLANS);
}

sim::PredictionBench prediction_bench(const bench::BenchFile& b, const calib::StandTimeModel& m) {
  if (!b.probe.noise)
    throw bench::InputError(b.source + ": probe.noise: missing; the predicted σ needs the probe's noise model ([probe.noise])");
  sim::PredictionBench p;
  p.site = b.site;
  p.stand_axes = b.turntable.axes;
  p.noise = *b.probe.noise;
  for (std::size_t a = 0; a < 3; ++a)
    if (a < static_cast<std::size_t>(m.axes)) p.dynamics[a] = {m.axis[a].rate, m.axis[a].accel};
  return p;
}

/// Every fitted parameter's name, unit and predicted 1σ (the fit's order: 33 coefficients, then
/// the stand's north offset and tilt).
struct Prediction {
  std::vector<std::string> names, units;
  std::vector<double> sigma;
  std::vector<std::string> unobservable;
  std::size_t coefficients = 0;  // the first this many are the probe's coefficients (the targets)
};

Prediction predict(const calib::Plan& plan, const sim::PredictionBench& bench) {
  Prediction p;
  try {
    const calib::FullFitResult fit = sim::predict_plan(plan, bench);
    p.names = fit.parameter_names;
    p.units = fit.parameter_units;
    p.coefficients = fit.values.size();
    for (Eigen::Index i = 0; i < fit.parameter_covariance.rows(); ++i) p.sigma.push_back(std::sqrt(fit.parameter_covariance(i, i)));
  } catch (const calib::UnobservableError& e) {
    p.unobservable = e.parameters();
  }
  return p;
}

nlohmann::json time_json(const calib::StandTime& t) {
  return {{"stand_time_s", t.total()}, {"moves_s", t.moves},   {"flips_s", t.flips},   {"flip_count", t.flip_count},
          {"checks_s", t.checks},      {"settles_s", t.settles}, {"dwells_s", t.dwells}, {"turns_s", t.turns}};
}

void print_time(const calib::StandTime& t) {
  std::printf("predicted stand time %.1f s (%.1f min)\n", t.total(), t.total() / 60.0);
  std::printf("  dwells %.1f s, turns %.1f s, moves %.1f s, settles %.1f s, checks %.1f s, flips %.1f s (%zu)\n", t.dwells,
              t.turns, t.moves, t.settles, t.checks, t.flips, t.flip_count);
}

int time_command(const PlanOptions& o) {
  // With --store: the run's own bench and plan files (as it read them), and the time it took.
  std::optional<double> measured;
  bench::BenchFile b;
  calib::Plan plan;
  if (!o.store_path.empty()) {
    if (!o.bench_path.empty() || !o.plan_path.empty())
      throw bench::InputError("--store: the run's own bench and plan files are used; give neither --bench nor --plan");
    const std::unique_ptr<bench::RunStore> store = bench::RunStore::open_existing(o.store_path);
    const std::int64_t id = select_run(*store, o.run);
    const bench::RunHeader h = store->run(id);
    const std::string what = o.store_path + " run " + std::to_string(id);
    b = bench::parse_bench(h.bench_text, what + " (bench file)");
    plan = bench::parse_plan(h.plan_text, what + " (plan file)");
    if (!missing_steps(*store, id).empty()) throw bench::StoreError(what + " is incomplete: its stand time is not known");
    measured = bench::measured_stand_time(*store, id);
  } else {
    if (o.bench_path.empty() || o.plan_path.empty()) throw bench::InputError("--bench and --plan (or --store): required");
    b = bench::load_bench(o.bench_path);
    plan = bench::load_plan(o.plan_path);
  }
  const calib::StandTime t = calib::predict_stand_time(plan, bench::stand_time_model(b, plan));
  if (o.json) {
    nlohmann::json j = time_json(t);
    j["plan"] = plan.name;
    j["bench"] = b.name;
    if (measured) {
      j["measured_stand_time_s"] = *measured;
      j["predicted_over_measured"] = t.total() / *measured;
    }
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal plan time: plan %s on bench %s (%d axes)\n", plan.name.c_str(), b.name.c_str(), b.turntable.axes);
  print_time(t);
  if (measured)
    std::printf("measured stand time of the run %.1f s: predicted / measured %.4f\n", *measured, t.total() / *measured);
  return 0;
}

[[noreturn]] void refuse_unobservable(const std::string& plan_source, const std::vector<std::string>& names) {
  std::string list;
  for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
  throw bench::InputError(plan_source + ": the plan cannot determine " + list +
                          " (the full fit's Jacobian is rank-deficient or ill-conditioned): add positions, headings or turns");
}

int predict_command(const PlanOptions& o) {
  const bench::BenchFile b = bench::load_bench(o.bench_path);
  const calib::Plan plan = bench::load_plan(o.plan_path);
  const calib::StandTimeModel m = bench::stand_time_model(b, plan);
  const calib::StandTime t = calib::predict_stand_time(plan, m);
  const Prediction p = predict(plan, prediction_bench(b, m));
  if (!p.unobservable.empty()) refuse_unobservable(o.plan_path, p.unobservable);
  if (o.json) {
    nlohmann::json j = time_json(t);
    j["plan"] = plan.name;
    j["bench"] = b.name;
    j["parameters"] = nlohmann::json::array();
    for (std::size_t i = 0; i < p.sigma.size(); ++i)
      j["parameters"].push_back({{"name", p.names[i]}, {"unit", p.units[i]}, {"sigma", p.sigma[i]}});
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal plan predict: plan %s on bench %s (%d axes)\n", plan.name.c_str(), b.name.c_str(), b.turntable.axes);
  std::printf("%-28s %-16s %14s\n", "parameter", "unit", "pred_sigma");
  for (std::size_t i = 0; i < p.sigma.size(); ++i)
    std::printf("%-28s %-16s %14.4f\n", p.names[i].c_str(), p.units[i].c_str(), p.sigma[i]);
  print_time(t);
  std::printf("(pred_sigma: 1 sigma of the full fit from the bench's noise model, docs/plan-design.md)\n");
  return 0;
}

/// The target σ of `--sigma FILE`: the JSON of `fogcal plan predict --json` ("parameters": name
/// and sigma), every coefficient named (the stand's entries, nuisance parameters, are no target).
std::vector<double> read_sigma(const std::string& path, const std::vector<std::string>& names, std::size_t coefficients) {
  std::ifstream in(path);
  if (!in) throw bench::InputError(path + ": cannot open the target sigma file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw bench::InputError(path + ": not JSON (" + std::string(e.what()) + ")");
  }
  if (!j.is_object() || !j.contains("parameters") || !j["parameters"].is_array())
    throw bench::InputError(path + ": parameters: missing; expected the JSON of fogcal plan predict --json");
  std::vector<double> target(names.size(), -1.0);
  for (const auto& e : j["parameters"]) {
    if (!e.is_object() || !e.contains("name") || !e["name"].is_string() || !e.contains("sigma") || !e["sigma"].is_number())
      throw bench::InputError(path + ": parameters: each entry needs a name (string) and a sigma (number)");
    const std::string name = e["name"];
    const double s = e["sigma"];
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) throw bench::InputError(path + ": parameters: '" + name + "' is not a parameter of the fit");
    if (!(s > 0.0) || !std::isfinite(s)) throw bench::InputError(path + ": parameters: " + name + ": sigma must be positive");
    target[static_cast<std::size_t>(it - names.begin())] = s;
  }
  target.resize(coefficients);
  for (std::size_t i = 0; i < coefficients; ++i)
    if (target[i] < 0.0) throw bench::InputError(path + ": parameters: " + names[i] + ": missing");
  return target;
}

int optimize_command(const PlanOptions& o) {
  const bench::BenchFile b = bench::load_bench(o.bench_path);
  const std::string start_path = o.plan_path.empty() ? default_target() : o.plan_path;
  const calib::Plan start_plan = bench::load_plan(start_path);
  const std::optional<calib::PlanDesign> start = calib::design_of(start_plan);
  if (!start)
    throw bench::InputError(start_path + ": the search starts from a plan of [[position]] entries with static points and turns only");
  bench::check_output_file(o.out_path);
  const calib::StandTimeModel m = bench::stand_time_model(b, start_plan);
  const sim::PredictionBench pb = prediction_bench(b, m);

  const Prediction reference = predict(start_plan, pb);
  if (!reference.unobservable.empty()) refuse_unobservable(start_path, reference.unobservable);
  calib::PlanSearchOptions so;
  so.target_sigma = o.sigma_path.empty()
                        ? std::vector<double>(reference.sigma.begin(), reference.sigma.begin() + static_cast<std::ptrdiff_t>(reference.coefficients))
                        : read_sigma(o.sigma_path, reference.names, reference.coefficients);
  std::string over;
  for (std::size_t i = 0; i < so.target_sigma.size(); ++i)
    if (reference.sigma[i] > so.target_sigma[i]) over += (over.empty() ? "" : ", ") + reference.names[i];
  if (!over.empty())
    throw bench::InputError(start_path + ": the search starts from this plan, whose predicted sigma exceeds the target (" +
                            o.sigma_path + ") for " + over + ": start from a plan that meets it (--target)");
  so.turn_limit = m.axis[0];
  so.min_settle = o.min_settle;
  const double reference_time = calib::predict_stand_time(start_plan, m).total();

  const calib::DesignEvaluator evaluate = [&](const calib::PlanDesign& d) {
    const calib::Plan plan = calib::to_plan(d);
    Prediction p = predict(plan, pb);
    calib::DesignEvaluation e;
    e.sigma = std::move(p.sigma);
    e.unobservable = std::move(p.unobservable);
    e.stand_time = calib::predict_stand_time(plan, m).total();
    return e;
  };
  calib::PlanSearchResult r = calib::optimise_plan(*start, evaluate, so);
  r.design.name = std::filesystem::path(o.out_path).stem().string();
  r.design.description = "fogcal plan optimize for bench " + b.name + " from " + start_plan.name;

  std::vector<std::string> comment{
      "Written by fogcal plan optimize (docs/plan-design.md) for bench " + b.name + " (" + o.bench_path + "), target: " +
          (o.sigma_path.empty() ? "the predicted sigma of plan " + start_plan.name : o.sigma_path) + ".",
      "Predicted stand time " + fixed(r.evaluation.stand_time, 1) + " s, " + fixed(r.evaluation.stand_time / reference_time, 3) +
          " of " + start_plan.name + "'s " + fixed(reference_time, 1) + " s (" + std::to_string(r.evaluations) + " plans evaluated).",
      "Predicted 1 sigma (the bench's noise model, full fit) / target:"};
  double worst = 0.0;
  for (std::size_t i = 0; i < reference.names.size(); ++i) {
    std::string line = "  " + reference.names[i] + " " + fixed(r.evaluation.sigma[i], 4) + " " + reference.units[i];
    if (i < so.target_sigma.size()) {
      const double ratio = r.evaluation.sigma[i] / so.target_sigma[i];
      worst = std::max(worst, ratio);
      line += " (" + fixed(ratio, 3) + ")";
    } else {
      line += " (the start's " + fixed(reference.sigma[i], 4) + "; a nuisance parameter, no target)";
    }
    comment.push_back(line);
  }
  comment.push_back("Search trail:");
  for (const std::string& step : r.trail) comment.push_back("  " + step);
  bench::write_file_atomically(o.out_path, bench::plan_toml(r.design, comment));

  if (o.json) {
    nlohmann::json j{{"out", o.out_path},
                     {"start", start_plan.name},
                     {"stand_time_s", r.evaluation.stand_time},
                     {"start_stand_time_s", reference_time},
                     {"time_ratio", r.evaluation.stand_time / reference_time},
                     {"worst_sigma_ratio", worst},
                     {"evaluations", r.evaluations},
                     {"trail", r.trail}};
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal plan optimize: wrote %s: predicted stand time %.1f s, %.3f of %s's %.1f s; worst sigma / target %.3f (%zu plans evaluated)\n",
              o.out_path.c_str(), r.evaluation.stand_time, r.evaluation.stand_time / reference_time, start_plan.name.c_str(),
              reference_time, worst, r.evaluations);
  for (const std::string& step : r.trail) std::printf("  %s\n", step.c_str());
  return 0;
}

}  // namespace

void add_plan_command(CLI::App& app) {
  CLI::App* plan = app.add_subcommand("plan", "A plan's stand time and predicted sigma; the plan optimiser (docs/plan-design.md)");
  plan->require_subcommand(1);
  auto o = std::make_shared<PlanOptions>();

  CLI::App* t = plan->add_subcommand("time", "Predicted stand time of a plan on a bench (with --store: of a run, and the time it took)");
  t->add_option("--bench", o->bench_path, "Bench file (TOML)");
  t->add_option("--plan", o->plan_path, "Plan file (TOML)");
  add_store_option(t, o->store_path, "Run store: the run's bench and plan, and its measured stand time");
  add_run_option(t, o->run, "With --store: the run (default: the latest)");
  t->add_flag("--json", o->json, "Print one JSON object");
  set_action(t, o, time_command);

  CLI::App* p = plan->add_subcommand("predict", "Predicted 1 sigma of every coefficient, the tilt and the north offset, and the stand time");
  p->add_option("--bench", o->bench_path, "Bench file (TOML) with [probe.noise]")->required();
  p->add_option("--plan", o->plan_path, "Plan file (TOML)")->required();
  p->add_flag("--json", o->json, "Print one JSON object");
  set_action(p, o, predict_command);

  CLI::App* z = plan->add_subcommand("optimize", "Search for the plan of least stand time whose predicted sigma meets a target");
  z->add_option("--bench", o->bench_path, "Bench file (TOML) with [probe.noise]")->required();
  z->add_option("--target", o->plan_path,
                "Plan whose predicted sigma is the target, and where the search starts (default: the paper plan, six-position-24)");
  z->add_option("--sigma", o->sigma_path, "Target sigma instead: the JSON of fogcal plan predict --json");
  z->add_option("--out", o->out_path, "Plan file to write (TOML)")->required();
  z->add_option("--min-settle-s", o->min_settle, "No settle of the plan below this, s (default 1)")->check(CLI::Range(0.0, 3600.0));
  z->add_flag("--json", o->json, "Print one JSON object");
  set_action(z, o, optimize_command);
}

}  // namespace fogcal::cli
