// Fuzz target: the Allan text/CSV record reader, bench::load_allan_input (docs/allan-input.md).
// Input: byte 0 chooses the options (rate or counts; no channel, channel "gz" or "1"), the rest
// is the file.
//
// Properties:
//  1. It returns a record or throws bench::InputError with one line naming the file; never
//     another exception and no crash.
//  2. A returned record has at least 8 samples and samples + 1 phase values starting at 0, all
//     finite; for counts the phase values are whole numbers and the scale is the one asked for.
//  3. Memory does not change the result: the same file read with a memory bound of 3 values
//     (spilled to a temporary file) gives the same phase, bit for bit.
#include <bit>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "fogcal/bench/allan_input.hpp"
#include "fuzz_reader.hpp"

namespace bench = fogcal::bench;

namespace {

std::vector<double> phase_of(const bench::AllanInput& in) {
  std::vector<double> out(static_cast<std::size_t>(in.phase->size()));
  in.phase->read(0, out);
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static fogcal::fuzz::MemoryFile file;
  bench::AllanInputOptions options;
  options.kind = (data[0] & 1) ? bench::AllanInputKind::counts : bench::AllanInputKind::rate;
  options.channel = (data[0] & 6) == 2 ? "gz" : (data[0] & 6) == 4 ? "1" : "";
  options.sample_period = 0.1;
  options.scale = options.kind == bench::AllanInputKind::counts ? 4.84813681109536e-7 : 1.0;
  const std::string& path = file.write(data + 1, size - 1);

  bench::AllanInput in;
  if (!fogcal::fuzz::reads_or_refuses(path, [&] { in = bench::load_allan_input(path, options); })) return 0;
  FUZZ_CHECK(in.samples >= 8);
  FUZZ_CHECK(in.phase && in.phase->size() == in.samples + 1);
  FUZZ_CHECK(!in.column.empty());
  const std::vector<double> phase = phase_of(in);
  FUZZ_CHECK(phase[0] == 0.0);
  for (double v : phase) FUZZ_CHECK(std::isfinite(v), "a phase value is not finite");
  if (options.kind == bench::AllanInputKind::counts) {
    FUZZ_CHECK(in.phase_scale == options.scale);
    for (double v : phase) FUZZ_CHECK(v == std::round(v), "a count phase is not a whole number");
  }

  bench::AllanInputOptions spilled = options;
  spilled.memory_values = 3;
  const bench::AllanInput small = bench::load_allan_input(path, spilled);
  FUZZ_CHECK(small.samples == in.samples && small.phase_scale == in.phase_scale && small.column == in.column);
  const std::vector<double> small_phase = phase_of(small);
  for (std::size_t i = 0; i < phase.size(); ++i)
    FUZZ_CHECK(std::bit_cast<std::uint64_t>(small_phase[i]) == std::bit_cast<std::uint64_t>(phase[i]),
               "phase " + std::to_string(i) + " differs when spilled");
  return 0;
}
