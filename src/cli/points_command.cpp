// fogcal points: export a run's static points and turns as a points CSV (docs/points-csv.md).
#include "points_command.hpp"
#include "command.hpp"

#include <cstdio>
#include <memory>
#include <optional>

#include "fogcal/bench/points_csv.hpp"
#include "fogcal/bench/run_store.hpp"
#include "run_selection.hpp"

namespace fogcal::cli {

namespace {

struct PointsOptions {
  std::string store_path;
  std::optional<std::int64_t> run;
  std::string csv_path;
};

int run(const PointsOptions& o) {
  const auto store = bench::RunStore::open_existing(o.store_path);
  const std::int64_t id = select_run(*store, o.run);
  const bench::RunHeader h = store->run(id);
  const calib::Observations obs = store->observations(id);
  bench::save_points_csv(o.csv_path, obs);
  const std::size_t done = store->steps(id).size();
  if (done < h.step_count)
    std::fprintf(stderr, "fogcal points: note: run %lld is incomplete, %zu of %zu steps exported\n",
                 static_cast<long long>(id), done, h.step_count);
  return 0;
}

}  // namespace

void add_points_command(CLI::App& app) {
  auto [c, o] = add_command<PointsOptions>(app, "points", "Export a run's static points and turns as CSV", run);
  add_store_option(c, o->store_path)->required();
  add_run_option(c, o->run);
  c->add_option("--csv", o->csv_path, "Write the points CSV to FILE (- or no value: stdout)")
      ->expected(0, 1)
      ->default_str("-")
      ->required();
}

}  // namespace fogcal::cli
