// Overlapping ADEV at octave τ (m ≤ N/4) of N white-noise rate samples, in memory, one thread.
// Compare with scripts/bench-allantools (allantools.oadev on the same kind of data). docs/benchmarks.md.
#include <benchmark/benchmark.h>

#include <random>

#include "fogcal/calib/allan.hpp"

namespace {
void BM_OverlappingAdevOctave(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  std::vector<double> y(n);
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g;
  for (double& v : y) v = g(rng);
  const auto x = fogcal::calib::phase_from_rate(y, 1.0);
  y = {};
  const auto m = fogcal::calib::averaging_factors(static_cast<std::int64_t>(n), fogcal::calib::TauSpacing::octave);
  fogcal::calib::SpanPhaseSource src(x);
  fogcal::calib::DeviationOptions o;
  o.modified = state.range(1) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(fogcal::calib::allan_deviation(src, m, o));
  state.counters["taus"] = static_cast<double>(m.size());
}
}  // namespace

BENCHMARK(BM_OverlappingAdevOctave)->Args({10'000'000, 0})->Args({10'000'000, 1})->Args({100'000'000, 0})
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_MAIN();
