// The full-model fit: solve time for one 24-point plan with six ±360° turns (default noise), and
// the wall time of 1000 simulated calibrations (simulate the run frame by frame, then fit) on two
// threads. docs/benchmarks.md.
#include <benchmark/benchmark.h>

#include <atomic>
#include <thread>
#include <vector>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/sim/in_process_bench.hpp"

namespace {

using namespace fogcal;

calib::Plan plan() { return bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"); }

// job(k) for k = 0 … 999 on `threads` threads, each taking the next k.
template <class Job>
void thousand_on_threads(unsigned threads, const Job& job) {
  std::atomic<int> next{0};
  std::vector<std::jthread> pool;
  for (unsigned t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      for (int k = next++; k < 1000; k = next++) job(k);
    });
}

// One fit of one plan's observations, the noise model's covariance included (it is part of the fit).
void BM_FullFitSolve(benchmark::State& state) {
  sim::WorldOptions o;
  o.seed = 1;
  sim::World world(sim::random_world(o));
  const calib::Observations obs = sim::run_plan(world, plan());
  calib::FullFitOptions options;
  options.noise = sim::noise_model_of(world.config());
  for (auto _ : state) benchmark::DoNotOptimize(calib::fit_full(obs, options));
  state.counters["points"] = static_cast<double>(obs.points.size());
  state.counters["turns"] = static_cast<double>(obs.turns.size());
}

// Simulating the plan alone (24 × 60 s dwells and 6 turns at 10 Hz ≈ 30k frames).
void BM_SimulateRun(benchmark::State& state) {
  const calib::Plan p = plan();
  std::uint64_t seed = 1;
  for (auto _ : state) {
    sim::WorldOptions o;
    o.seed = seed++;
    sim::World world(sim::random_world(o));
    benchmark::DoNotOptimize(sim::run_plan(world, p));
  }
}

// 1000 full fits on `threads` threads, of 50 pre-simulated runs cycled (the simulation excluded).
void BM_ThousandFits(benchmark::State& state) {
  const calib::Plan p = plan();
  std::vector<calib::Observations> runs;
  std::vector<calib::ProbeNoiseModel> noise;
  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    sim::WorldOptions o;
    o.seed = seed;
    sim::World world(sim::random_world(o));
    runs.push_back(sim::run_plan(world, p));
    noise.push_back(sim::noise_model_of(world.config()));
  }
  const auto threads = static_cast<unsigned>(state.range(0));
  for (auto _ : state)
    thousand_on_threads(threads, [&](int k) {
      calib::FullFitOptions options;
      options.noise = noise[static_cast<std::size_t>(k) % runs.size()];
      benchmark::DoNotOptimize(calib::fit_full(runs[static_cast<std::size_t>(k) % runs.size()], options));
    });
}

// 1000 calibrations, simulate + full fit each, on `threads` threads.
void BM_ThousandCalibrations(benchmark::State& state) {
  const calib::Plan p = plan();
  const auto threads = static_cast<unsigned>(state.range(0));
  for (auto _ : state)
    thousand_on_threads(threads, [&](int k) {
      sim::WorldOptions o;
      o.seed = static_cast<std::uint64_t>(k) + 1;
      sim::World world(sim::random_world(o));
      const calib::Observations obs = sim::run_plan(world, p);
      calib::FullFitOptions options;
      options.noise = sim::noise_model_of(world.config());
      benchmark::DoNotOptimize(calib::fit_full(obs, options));
    });
}

}  // namespace

BENCHMARK(BM_FullFitSolve)->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK(BM_SimulateRun)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ThousandFits)->Arg(2)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK(BM_ThousandCalibrations)->Arg(2)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_MAIN();
