// Allan deviation benchmarks (docs/benchmarks.md). Compare with scripts/bench-allantools
// (allantools.oadev on the same kind of data, with its peak memory).
//
// BM_OverlappingAdevOctave: N white-noise rate samples held in memory (the record itself is
//   16 B/sample: not a memory figure), octave τ (m ≤ N/4), one thread.
// BM_StreamedCountsOctave: N integer counts made one at a time and streamed through the count
//   hook of fogcal_bench (bench::allan_input_from_counts: exact 64-bit phase, spilled to an
//   unnamed temporary file), then ADEV (and MDEV) at octave τ and the fit of Q, N, B, K, R: the
//   path of `fogcal allan` and of a run store's record step. Counter peak_rss_mb is the process's
//   maximum resident set size (getrusage) after the run: run one benchmark per process
//   (--benchmark_filter) for it to mean that benchmark.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <random>

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/calib/allan.hpp"
#include "fogcal/sim/gaussian.hpp"

namespace {

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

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
  state.counters["peak_rss_mb"] = peak_rss_mb();
}

// Counts 100 + round(5·g), g standard normal (the simulator's generator, ≈ 3 ns a draw), made
// on demand: no array of the record anywhere.
class GeneratedCounts final : public fogcal::bench::CountStream {
 public:
  explicit GeneratedCounts(std::int64_t n) : left_(n) {}
  std::size_t next(std::span<std::int64_t> out) override {
    const auto k = static_cast<std::size_t>(std::min<std::int64_t>(left_, static_cast<std::int64_t>(out.size())));
    // 100 + round(5 g): rounding by truncation of a positive value (5g > −100.5 always here).
    for (std::size_t i = 0; i < k; ++i) out[i] = static_cast<std::int64_t>(100.5 + 5.0 * rng_.normal());
    left_ -= static_cast<std::int64_t>(k);
    return k;
  }
  std::string name() const override { return "generated counts"; }

 private:
  std::int64_t left_;
  fogcal::sim::Rng rng_{3};
};

void BM_StreamedCountsOctave(benchmark::State& state) {
  const std::int64_t n = state.range(0);
  const int threads = static_cast<int>(state.range(2));
  for (auto _ : state) {
    GeneratedCounts counts(n);
    fogcal::bench::AllanInputOptions io;
    io.kind = fogcal::bench::AllanInputKind::counts;
    io.threads = threads;
    const auto in = fogcal::bench::allan_input_from_counts(counts, io);
    fogcal::calib::DeviationOptions o;
    o.modified = state.range(1) != 0;
    o.threads = threads;
    auto r = fogcal::calib::allan_deviation(*in.phase, fogcal::calib::averaging_factors(n, fogcal::calib::TauSpacing::octave), o);
    fogcal::calib::identify_noise(*in.phase, r);
    benchmark::DoNotOptimize(fogcal::calib::fit_noise_terms(r));
    state.counters["taus"] = static_cast<double>(r.points.size());
  }
  state.counters["peak_rss_mb"] = peak_rss_mb();
}

// The counts alone: what GeneratedCounts costs inside BM_StreamedCountsOctave.
void BM_GeneratedCounts(benchmark::State& state) {
  std::vector<std::int64_t> chunk(1 << 16);
  for (auto _ : state) {
    GeneratedCounts counts(state.range(0));
    std::int64_t sum = 0;
    while (const std::size_t k = counts.next(chunk)) sum += chunk[k - 1];
    benchmark::DoNotOptimize(sum);
  }
}

}  // namespace

BENCHMARK(BM_OverlappingAdevOctave)->Args({10'000'000, 0})->Args({10'000'000, 1})->Args({100'000'000, 0})
    ->Unit(benchmark::kMillisecond)->Iterations(3);
// Args: N, MDEV (0/1), threads.
BENCHMARK(BM_StreamedCountsOctave)->Args({10'000'000, 0, 1})->Args({100'000'000, 0, 1})->Args({100'000'000, 0, 2})
    ->Args({100'000'000, 1, 2})->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_GeneratedCounts)->Arg(100'000'000)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_MAIN();
