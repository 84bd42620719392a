// A record step's counts read back from a run store as an Allan input (docs/allan-input.md
// §Run store): fogcal_bench, since it reads the store; the text readers are in allan_input.cpp.
#include "fogcal/bench/allan_store_record.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <variant>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/record_stream.hpp"
#include "fogcal/bench/run_store.hpp"

namespace fogcal::bench {

bool is_run_store(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char head[16] = {};
  in.read(head, sizeof head);
  return in.gcount() == 16 && std::memcmp(head, "SQLite format 3", 16) == 0;
}

StoreRecord load_store_record(const std::string& path, const StoreRecordChoice& c, int threads, std::int64_t memory_values) {
  const auto store = RunStore::open_existing(path);
  const std::int64_t id = c.run ? *c.run : store->latest_run().value_or(0);
  if (id == 0) throw InputError(path + ": the store holds no run");
  const RunHeader h = store->run(id);
  const std::string where = path + " run " + std::to_string(id);
  if (c.rate > 0.0 && std::abs(c.rate - h.sample_rate) > 1e-9 * h.sample_rate)
    throw InputError(where + ": --rate " + std::to_string(c.rate) + " Hz, but the run's probe ran at " +
                     std::to_string(h.sample_rate) + " Hz (leave --rate out)");
  const calib::Plan plan = parse_plan(h.plan_text, where + " (plan)");
  std::vector<std::pair<std::string, StepRecord>> records;
  for (const StepRecord& r : store->steps(id))
    if (r.noise_record && r.index < plan.steps.size())
      if (const auto* re = std::get_if<calib::RecordStep>(&plan.steps[r.index])) records.emplace_back(re->label, r);
  std::string labels;
  for (const auto& [label, r] : records) labels += (labels.empty() ? "'" : ", '") + label + "'";
  if (records.empty())
    throw InputError(where + ": no completed record step (a plan position's `record = {...}`, docs/plan-format.md)");
  const StepRecord* chosen = nullptr;
  std::string label;
  for (const auto& [l, r] : records)
    if (c.record.empty() ? records.size() == 1 : l == c.record) chosen = &r, label = l;
  if (!chosen)
    throw InputError(where + (c.record.empty() ? ": several record steps, choose one with --record: "
                                               : ": no completed record step '" + c.record + "'; it has ") +
                     labels);
  const std::array<std::string, 3> channels = {"gx", "gy", "gz"};
  const auto channel = static_cast<std::size_t>(std::find(channels.begin(), channels.end(), c.channel) - channels.begin());
  if (channel == channels.size())
    throw InputError(where + ": --channel " + (c.channel.empty() ? std::string("is needed") : "'" + c.channel + "' is not a gyro") +
                     " (gx, gy or gz)");
  AllanInputOptions io;
  io.kind = AllanInputKind::counts;
  io.sample_period = 1.0 / h.sample_rate;
  // rad per count, the probe type's nominal scale of the gyro along that probe axis (the stored
  // frames are in the probe frame: gx is probe axis x, whichever channel carried it)
  io.scale = 1.0 / h.probe_type.nominal().gyro[static_cast<Eigen::Index>(channel)];
  io.memory_values = memory_values;
  io.threads = threads;
  StoreRecordStream stream(store->read_frames(id, chosen->index, chosen->attempt), channel,
                           static_cast<std::uint32_t>(chosen->first_sequence),
                           std::get<calib::StaticPoint>(chosen->summary).samples, where + " record '" + label + "' " + c.channel,
                           threads);
  StoreRecord out{allan_input_from_counts(stream, io), h.sample_rate};
  out.input.column = "record '" + label + "' " + c.channel;
  return out;
}

}  // namespace fogcal::bench
