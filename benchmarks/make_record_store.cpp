// make_record_store STORE.db N [SEED [COUNTS]]: a run store holding one completed run whose only step is a
// record step of N frames at 10 Hz (docs/allan-input.md §Run store), for timing `fogcal allan
// STORE.db --channel gz` (scripts/bench-allantools, docs/benchmarks.md). The gyro counts are
// 100 + round(5·g) per frame, g standard normal (the simulator's generator), i.e. white angle
// noise on a constant rate: the same kind of record as allan_benchmark's streamed counts. With
// COUNTS, the gz counts are also written there as little-endian int32, one per frame, for a peer
// (allantools, scripts/bench-store-record) to read the same samples.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/sim/gaussian.hpp"

int main(int argc, char** argv) {
  using namespace fogcal;
  if (argc < 3) {
    std::fprintf(stderr, "usage: make_record_store STORE.db N [SEED [COUNTS]]\n");
    return 2;
  }
  const std::string path = argv[1];
  const auto n = static_cast<std::size_t>(std::strtod(argv[2], nullptr));
  const std::uint64_t seed = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 3;
  if (n < 8 || n > 100'000'000) {
    std::fprintf(stderr, "make_record_store: N must be 8 … 1e8\n");
    return 2;
  }
  std::FILE* counts = argc > 4 ? std::fopen(argv[4], "wb") : nullptr;
  if (argc > 4 && !counts) {
    std::fprintf(stderr, "make_record_store: cannot write %s\n", argv[4]);
    return 2;
  }
  std::filesystem::remove(path);
  const std::string plan_text = "[plan]\nname = \"noise\"\nsample_rate_hz = 10.0\ndwell_frames = 10\n\n[[position]]\nup = \"+Z\"\n"
                                "headings_deg = [0]\nrecord = { frames = " + std::to_string(n) +
                                ", settle_s = 0, label = \"noise\" }\n";
  const calib::Plan plan = bench::parse_plan(plan_text, "make_record_store");
  const auto store = bench::RunStore::open(path);
  bench::RunHeader h;
  h.software_version = "make_record_store";
  h.probe_serial = "SYNTHETIC";
  h.plan_name = plan.name;
  h.plan_text = plan_text;
  h.sample_rate = plan.sample_rate;
  h.step_count = plan.steps.size();
  const std::int64_t run = store->begin_run(h);
  const std::size_t step = plan.steps.size() - 1;  // the record (after the position's static point)

  sim::Rng rng(seed);
  std::vector<wire::probe::DataFrame> chunk;
  constexpr std::size_t kBatch = 1 << 16;
  for (std::size_t i = 0; i < n;) {
    chunk.clear();
    for (std::size_t k = 0; k < kBatch && i < n; ++k, ++i) {
      wire::probe::DataFrame f;
      f.sequence = static_cast<std::uint32_t>(i);
      f.time_us = (i + 1) * 100'000;
      f.gyro = {static_cast<std::int32_t>(std::lround(5.0 * rng.normal())), 0,
                100 + static_cast<std::int32_t>(std::lround(5.0 * rng.normal()))};
      f.accel = {0, 0, 1'000'000};
      chunk.push_back(f);
    }
    store->append_frames(run, step, 0, chunk);
    if (counts)
      for (const auto& f : chunk) {
        const std::uint32_t v = static_cast<std::uint32_t>(f.gyro[2]);
        const unsigned char b[4] = {static_cast<unsigned char>(v), static_cast<unsigned char>(v >> 8),
                                    static_cast<unsigned char>(v >> 16), static_cast<unsigned char>(v >> 24)};
        std::fwrite(b, 1, 4, counts);
      }
  }
  if (counts && std::fclose(counts) != 0) {
    std::fprintf(stderr, "make_record_store: cannot write %s\n", argv[4]);
    return 2;
  }
  bench::StepRecord r;
  r.index = step;
  r.noise_record = true;
  calib::StaticPoint point;
  point.samples = n;
  r.summary = point;
  r.first_sequence = 0;
  r.last_sequence = n - 1;
  store->complete_step(run, r);
  store->set_status(run, bench::RunStatus::Complete);
  std::printf("%s: run %lld, record 'noise' of %zu frames\n", path.c_str(), static_cast<long long>(run), n);
  return 0;
}
