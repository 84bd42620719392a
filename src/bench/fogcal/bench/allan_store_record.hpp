#pragma once
// A record step of a run in a store as an Allan input (docs/allan-input.md §Run store).

#include <cstdint>
#include <optional>
#include <string>

#include "fogcal/bench/allan_input.hpp"

namespace fogcal::bench {

/// Which record of a run store to analyse (docs/allan-input.md §Run store).
struct StoreRecordChoice {
  std::optional<std::int64_t> run;  // default: the latest
  std::string record;               // the record step's label; may be empty if there is only one
  std::string channel;              // gx, gy or gz
  double rate = 0.0;                // Hz; 0: the run's (else it must agree with the run's)
};

struct StoreRecord {
  AllanInput input;                 // counts turned into rad with the probe type's nominal gyro scale
  double sample_rate = 0.0;         // Hz, the run's
};

/// True if `path` is a run store (an SQLite file: its first 16 bytes say so).
bool is_run_store(const std::string& path);

/// A completed record step of a run in a store, read a chunk at a time through a CountStream
/// (`threads` > 1: the phase is written to its file by a thread of its own). Throws InputError
/// or StoreError naming the store and run.
StoreRecord load_store_record(const std::string& path, const StoreRecordChoice& choice, int threads = 1,
                              std::int64_t memory_values = std::int64_t{1} << 21);

}  // namespace fogcal::bench
