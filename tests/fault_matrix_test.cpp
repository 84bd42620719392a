// The fault matrix (docs/reliability.md): every fault fogcal-sim can inject, at three steps of
// the plan (a static point of the first position, its first turn, a static point of the third
// position), during a full `fogcal run` at ×100. Each run ends complete, or held with a message and
// complete after `--resume`; and then:
//   - after every hold the table is at rest within one second (it was quick-stopped),
//   - every step is in the store exactly once,
//   - no kept point was acquired across a fault that could have moved the table, and none holds a
//     frame of a moving probe (tests/points_at_rest.hpp),
//   - the coefficients are within 5 σ of the simulator's truth (tests/e2e_harness.hpp).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>

#include "e2e_harness.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "points_at_rest.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::test;

struct Fault {
  const char* name = "";
  std::vector<std::string> commands{};  // sent to the control port at each of the three steps
  std::string undo{};                   // sent 300 ms later (a fault that lasts), or empty
  std::vector<std::string> evidence{};  // the run's log says one of these at least once a fault
  std::string sim_counter{};            // or this counter of the simulator's status rose once a fault
  bool moves_table = false;           // could have moved the table: no kept point may span it
  int stand_axes = 3;
  bool probe_on_pty = false;          // the probe over its pty (serial://) instead of TCP
  /// The steps (0-based) during whose acquisition the fault is injected: by default a static point
  /// of +X, the first turn (+X up, +360°), a static point of +Z.
  std::array<std::size_t, 3> steps{2, 4, 12};
};

// The test's name in ctest and in failure messages (not its bytes).
void PrintTo(const Fault& fault, std::ostream* os) { *os << fault.name; }

class FaultMatrix : public EndToEnd, public ::testing::WithParamInterface<Fault> {};

TEST_P(FaultMatrix, EndsCompleteWithEveryInvariant) {
  const Fault& fault = GetParam();
  auto sim = start_sim(fault.stand_axes, 100.0);
  const std::string plan = short_plan(100);
  std::vector<std::string> args = run_args(*sim, plan, false, fault.stand_axes);
  if (fault.probe_on_pty) {
    const auto at = std::find(args.begin(), args.end(), "--probe");
    *(at + 1) = "serial://" + sim->endpoints["probe_tty_link"].get<std::string>();
  }

  // A watcher: after every "-> Held" line of the run's log the stand must be at rest within 1 s.
  std::atomic<bool> done{false};
  std::mutex sim_mutex;  // the control port is one connection: one command at a time
  std::vector<std::string> slow_stops;
  std::thread watcher([&] {
    std::size_t seen = 0;
    while (!done) {
      const std::size_t holds = count_in_log(store_, "-> Held");
      for (; seen < holds; ++seen) {
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
        bool still = false;
        while (!still && std::chrono::steady_clock::now() < deadline) {
          nlohmann::json st;
          {
            std::lock_guard lock(sim_mutex);
            st = sim->status();
          }
          still = true;
          for (const auto& axis : st["axes"]) still = still && (axis["status"].get<int>() & 2) == 0;  // bit 1: moving
          if (!still) std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
        if (!still) slow_stops.push_back("hold " + std::to_string(seen + 1));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  // Stopped and joined on every way out, a failed assertion's early return too.
  const auto join = [&](std::thread* w) {
    done = true;
    w->join();
  };
  std::unique_ptr<std::thread, decltype(join)> stop_watcher(&watcher, join);

  // Held runs are resumed (the operator script gives up after three recoveries), also while the
  // faults are still being injected: a run that needed more recoveries than that has ended held
  // before the next step to inject at.
  std::vector<int> exits;
  std::vector<std::string> resume = args;
  resume.push_back("--resume");
  Child run = spawn(args, (dir_ / "run-0.log").string());
  bool ended = false;  // the run has ended for good (complete, or held too often, or failed)
  const auto on_exit = [&](int code) {
    exits.push_back(code);
    if (code != 3 || exits.size() > 6) {
      ended = true;
      return;
    }
    // As an operator's script would, a moment before resuming: a run that cannot reach a device
    // exits at once, and six resumes straight after one another could all fall within the
    // simulated probe's 500 ms unplug (they did once, on a loaded machine, and the run ended held).
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    run = spawn(resume, (dir_ / ("run-" + std::to_string(exits.size()) + ".log")).string());
  };

  // Inject at each step once its acquisition is under way (its Acquiring/Turning line is in the
  // log after the previous step's completion), remembering the probe time of each injection.
  std::vector<double> injected_at;
  std::uint64_t counter_before = 0;
  for (std::size_t step : fault.steps) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    bool ready = false;
    while (!ready && !ended && std::chrono::steady_clock::now() < deadline) {
      const std::string log = slurp(store_ + ".log");
      const std::size_t after = step == 0 ? 0 : log.find("step " + std::to_string(step) + " complete");
      ready = after != std::string::npos &&
              (log.find("-> Acquiring", after) != std::string::npos || log.find("-> Turning", after) != std::string::npos);
      if (ready) break;
      if (const std::optional<int> code = exit_code_if_ended(run)) on_exit(*code);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ASSERT_TRUE(ready) << "step " << step + 1 << " never under way (exits " << ::testing::PrintToString(exits)
                       << "): " << slurp(run.output_path);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));  // 3 s of probe time into it
    {
      std::lock_guard lock(sim_mutex);
      if (!fault.sim_counter.empty() && injected_at.empty()) counter_before = sim->status()[fault.sim_counter].get<std::uint64_t>();
      for (const std::string& c : fault.commands) ASSERT_EQ(sim->control(c).substr(0, 2), "ok") << c;
      injected_at.push_back(sim->status()["time"].get<double>());
    }
    if (!fault.undo.empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      std::lock_guard lock(sim_mutex);
      ASSERT_EQ(sim->control(fault.undo).substr(0, 2), "ok") << fault.undo;
    }
  }
  while (!ended) on_exit(wait_for(run, std::chrono::seconds(180)));
  stop_watcher.reset();
  ASSERT_EQ(exits.back(), 0) << "exits " << ::testing::PrintToString(exits) << "\n" << slurp(run.output_path);
  for (int code : exits) EXPECT_TRUE(code == 0 || code == 3) << ::testing::PrintToString(exits);
  EXPECT_TRUE(slow_stops.empty()) << "the stand still moved 1 s after: " << ::testing::PrintToString(slow_stops);

  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  expect_one_complete_run(*store, plan);
  const std::int64_t id = *store->latest_run();
  // The fault did what it says (a fault that did nothing would prove nothing).
  std::size_t evidence = 0;
  for (const std::string& e : fault.evidence) evidence += count_in_log(store_, e);
  if (!fault.sim_counter.empty()) evidence += sim->status()[fault.sim_counter].get<std::uint64_t>() - counter_before;
  EXPECT_GE(evidence, fault.steps.size()) << "the run's log never says " << ::testing::PrintToString(fault.evidence)
                                          << (fault.sim_counter.empty() ? "" : " and the simulator's " + fault.sim_counter + " did not rise");
  if (fault.moves_table) {
    for (const bench::StepRecord& r : store->steps(id)) {
      if (const auto* p = std::get_if<calib::StaticPoint>(&r.summary)) {
        for (double t : injected_at)
          EXPECT_FALSE(t >= p->start_time && t <= p->start_time + p->duration)
              << "step " << r.index + 1 << " kept across the fault at probe time " << t;
      }
    }
  }
  expect_points_at_rest(*store, id, 0.1);
  check_solution();
}

INSTANTIATE_TEST_SUITE_P(
    Kinds, FaultMatrix,
    // Five replies late or lost: the driver's retries (3) run out, or its recovery outlasts the
    // stand's watchdog (2 s), which quick-stops the stand with fault 3.
    ::testing::Values(
        Fault{.name = "ReplyPastTheTimeout", .commands = {"modbus-delay 450 5"}, .evidence = {"no reply within", "faulted (code 3, watchdog)"}},
        Fault{.name = "DroppedReplies", .commands = {"modbus-drop 5"}, .evidence = {"no reply within", "faulted (code 3, watchdog)"}},
        // The driver reconnects under the step: the simulator sees a new connection.
        Fault{.name = "StandDisconnect", .commands = {"modbus-disconnect"}, .sim_counter = "modbus_connections"},
        Fault{.name = "ControllerRestart", .commands = {"modbus-restart 500"}, .evidence = {"homing again", "no longer homed"},
              .moves_table = true},
        Fault{.name = "LatchedFault", .commands = {"fault 0 16"}, .evidence = {"faulted (code 16, drive fault)"}, .moves_table = true},
        Fault{.name = "EStop", .commands = {"estop"}, .evidence = {"-> Held: e-stop on"}, .moves_table = true},
        // Armed for the next move of the azimuth axis, which then stops off target.
        Fault{.name = "NeverSettles", .commands = {"no-settle 0"}, .evidence = {"faulted (code 1, settle timeout)"}},
        Fault{.name = "ProbeCorruption", .commands = {"probe-corrupt 0.05"}, .undo = "probe-corrupt 0", .evidence = {"corrupted packets"}},
        Fault{.name = "ProbeStall", .commands = {"probe-stall 2500"}, .evidence = {"stalled"}},
        Fault{.name = "ProbeDisconnect", .commands = {"probe-disconnect"}, .evidence = {"the probe link is lost"}},
        Fault{.name = "ProbeHangUp", .commands = {"probe-hangup 500"}, .evidence = {"the probe link is lost"}, .probe_on_pty = true},
        // Armed for the next flip: during the turn before +Y's flip, and +Y's and +Z's points.
        Fault{.name = "WrongFlip", .commands = {"wrong-flip"}, .evidence = {"wrong flip: expected"}, .stand_axes = 1, .steps = {4, 8, 14}}),
    [](const ::testing::TestParamInfo<Fault>& i) { return std::string(i.param.name); });

}  // namespace
