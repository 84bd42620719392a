// fogcal runs: the runs in a store.
#include "runs_command.hpp"
#include "command.hpp"

#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "fogcal/bench/run_session.hpp"
#include "fogcal/bench/run_store.hpp"

namespace fogcal::cli {

namespace {

struct RunsOptions {
  std::string store_path;
  bool json = false;
};

int run(const RunsOptions& o) {
  const auto store = bench::RunStore::open_existing(o.store_path);
  const auto runs = store->runs();
  const std::optional<std::int64_t> active = bench::RunLock::holder(o.store_path);
  if (o.json) {
    nlohmann::json j = nlohmann::json::array();
    for (const bench::RunHeader& h : runs)
      j.push_back({{"id", h.id},
                   {"started_at", h.started_at},
                   {"status", bench::shown_status(h, active)},
                   {"probe_serial", h.probe_serial},
                   {"probe_firmware", h.probe_firmware},
                   {"plan", h.plan_name},
                   {"plan_sha256", h.plan_hash},
                   {"software_version", h.software_version},
                   {"steps_completed", store->steps(h.id).size()},
                   {"step_count", h.step_count}});
    std::cout << nlohmann::json{{"store", o.store_path}, {"runs", j}}.dump(2) << "\n";
    return 0;
  }
  std::printf("%6s  %-24s  %-16s  %-24s  %-11s  %s\n", "id", "started (UTC)", "probe", "plan", "status", "steps");
  for (const bench::RunHeader& h : runs)
    std::printf("%6lld  %-24s  %-16s  %-24s  %-11s  %zu/%zu\n", static_cast<long long>(h.id), h.started_at.c_str(),
                h.probe_serial.c_str(), h.plan_name.c_str(), bench::shown_status(h, active).c_str(), store->steps(h.id).size(),
                h.step_count);
  if (runs.empty()) std::printf("(no runs)\n");
  return 0;
}

}  // namespace

void add_runs_command(CLI::App& app) {
  auto [c, o] = add_command<RunsOptions>(app, "runs", "List the runs in a run store", run);
  add_store_option(c, o->store_path)->required();
  c->add_flag("--json", o->json, "Print one JSON object");
}

}  // namespace fogcal::cli
