// Modbus command-to-acknowledge latency on loopback: bench::ModbusTurntable against fogcal-sim.
// One command = one FC16 write of +0..+10 with a new sequence number, then the read of +11 that
// confirms the echo (what every ModbusTurntable command does). docs/benchmarks.md.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "fogcal/bench/modbus_turntable.hpp"
#include "sim_process.hpp"

namespace {

using Clock = std::chrono::steady_clock;

void report(benchmark::State& state, std::vector<double>& us) {
  std::sort(us.begin(), us.end());
  const auto at = [&](double q) { return us[std::min(us.size() - 1, static_cast<std::size_t>(q * static_cast<double>(us.size())))]; };
  state.counters["median_us"] = at(0.5);
  state.counters["p99_us"] = at(0.99);
  state.counters["max_us"] = us.back();
}

void run(benchmark::State& state, bool rtu) {
  fogcal::test::SimProcess sim({"--noise", "none", "--time-scale", "1"});
  fogcal::bench::TurntableConfig c;
  c.name = "sim";
  c.uri = rtu ? "rtu://" + sim.endpoints["modbus_rtu"].get<std::string>() + "?baud=115200"
              : "tcp://" + sim.endpoints["modbus_tcp"].get<std::string>();
  c.axes = 3;
  fogcal::bench::ModbusTurntable t(c);
  t.connect();
  std::vector<double> us;
  us.reserve(static_cast<std::size_t>(state.max_iterations));
  for (auto _ : state) {
    const auto t0 = Clock::now();
    t.enable(0);  // a command that moves nothing: write, stand accepts, echo confirmed
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  report(state, us);
  state.counters["timeouts"] = static_cast<double>(t.counters().timeouts);
}

void BM_CommandToAckTcp(benchmark::State& state) { run(state, false); }
void BM_CommandToAckRtuPty(benchmark::State& state) { run(state, true); }

}  // namespace

BENCHMARK(BM_CommandToAckTcp)->Iterations(1000)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_CommandToAckRtuPty)->Iterations(1000)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_MAIN();
