#pragma once
// Which run of a store an offline command works on: --run ID, or the latest.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/bench/run_store.hpp"

namespace fogcal::cli {

inline std::int64_t select_run(const bench::RunStore& store, std::optional<std::int64_t> requested) {
  if (requested) {
    store.run(*requested);  // throws "FILE: no run N"
    return *requested;
  }
  const auto latest = store.latest_run();
  if (!latest) throw bench::StoreError(store.path() + ": no runs in this store");
  return *latest;
}

/// The plan steps of `run` with no completed record, as "0-4, 7, 9-35"; empty when none.
inline std::string missing_steps(const bench::RunStore& store, std::int64_t run) {
  const std::size_t count = store.run(run).step_count;
  std::vector<bool> done(count, false);
  for (const bench::StepRecord& r : store.steps(run))
    if (r.index < count) done[r.index] = true;
  std::string out;
  for (std::size_t i = 0; i < count;) {
    if (done[i]) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j + 1 < count && !done[j + 1]) ++j;
    // Numbered from 1, as `fogcal run` numbers its steps.
    out += (out.empty() ? "" : ", ") + std::to_string(i + 1) + (j > i ? "-" + std::to_string(j + 1) : "");
    i = j + 1;
  }
  return out;
}

}  // namespace fogcal::cli
