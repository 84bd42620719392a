// End to end over loopback: fogcal-sim (default noise, 6′ tilt, 10″ positioning error, random
// north offset) driven by `fogcal run` through Modbus TCP or RTU on a pty and the probe link;
// `fogcal solve` on the store; every coefficient against the simulator's --truth-out within 5 σ
// (tests/e2e_harness.hpp).
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>

#include "e2e_harness.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_session.hpp"
#include "points_at_rest.hpp"
#include "wait_for.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::test;

class RunEndToEnd : public EndToEnd {};

TEST_F(RunEndToEnd, FullPlanOverModbusTcpMatchesTheTruth) {
  auto sim = start_sim(3, 100.0);
  Child run = spawn(run_args(*sim, FOGCAL_SOURCE_DIR "/plans/six-position-24.toml", false), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 0) << slurp(run.output_path);
  // A correctly wired stand is not taken for a wrong one (docs/sequencer.md §Wiring).
  EXPECT_EQ(count_in_log(store_, "Wiring"), 0u) << slurp(store_ + ".log");
  check_solution();
}

// A stand whose azimuth turns the other way than its position says (the independent
// stand with its azimuth reversed): before, the run completed and solved to a gyro scale error
// of −2e6 ppm. Now the first turn holds the run, naming the axis and the cause, which the earth
// rate across the position's four headings confirms is the stand's; no turn is kept.
TEST_F(RunEndToEnd, AReversedAzimuthHoldsAtTheFirstTurnNamingTheAxis) {
  auto sim = start_sim(3, 100.0, {"--fault", "wiring 0 reversed"});
  const std::string plan = short_plan(200);
  Child run = spawn(run_args(*sim, plan, false), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 3) << slurp(run.output_path);
  const std::string log = slurp(store_ + ".log");
  EXPECT_NE(log.find("-> Held: step 5, the turn with +X up: azimuth axis (stand axis 0) reversed: "), std::string::npos) << log;
  EXPECT_NE(log.find("the earth rate across this position's headings turns the wrong way too"), std::string::npos) << log;
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const std::int64_t id = *store->latest_run();
  EXPECT_EQ(store->run(id).status, bench::RunStatus::Held);
  EXPECT_EQ(store->first_incomplete_step(id), 4u);  // the four headings of +X up, then the turn
  EXPECT_GE(store->attempts(id, 4), 1);             // its frames are kept all the same
  EXPECT_EQ(store->observations(id).turns.size(), 0u);
}

// Raw encoder counts that run against the position: held at the first move of the azimuth.
TEST_F(RunEndToEnd, EncoderCountsAgainstThePositionHoldAtTheFirstMove) {
  auto sim = start_sim(3, 100.0, {"--fault", "wiring 0 counts-reversed"});
  Child run = spawn(run_args(*sim, short_plan(200), false), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 3) << slurp(run.output_path);
  const std::string log = slurp(store_ + ".log");
  EXPECT_NE(log.find("-> Held: step 2, stand axis 0: its raw encoder counts went -90.0 deg while its position went +90.0 deg"),
            std::string::npos)
      << log;
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  EXPECT_EQ(store->first_incomplete_step(*store->latest_run()), 1u);
}

// A probe type of its own (docs/bench-file.md §[probe.type]): half the simulated type's gyro
// counts per rad, about twice its accelerometer counts. fogcal-sim and fogcal read the same bench
// file; the run's header carries the type, the sequencer's checks, the solve and its truth use it.
TEST_F(RunEndToEnd, AProbeTypeOfItsOwnRunsAndSolvesWithinTheNoise) {
  std::string text = slurp(FOGCAL_SOURCE_DIR "/benches/sim.toml");
  text.insert(text.find("[probe.noise]"),
              "[probe.type]\nname = \"FOG-HALF\"\ngyro_counts_per_rad = 1.0e6\naccel_counts_per_m_per_s2_s = 20000.0\n\n");
  const std::string bench = (dir_ / "bench.toml").string();
  std::ofstream(bench) << text;
  auto sim = std::make_unique<SimProcess>(std::vector<std::string>{"--bench", bench, "--seed", "11", "--noise", "default",
                                                                   "--time-scale", "100", "--truth-out", truth_});
  std::vector<std::string> args = run_args(*sim, short_plan(200), false);
  ASSERT_EQ(args[2], "--bench");
  args[3] = bench;
  Child run = spawn(args, (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 0) << slurp(run.output_path);
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const bench::RunHeader h = store->run(*store->latest_run());
  EXPECT_EQ(h.probe_type.nominal().gyro, Eigen::Vector3d::Constant(1.0e6));
  EXPECT_EQ(h.probe_type.nominal().accel, Eigen::Vector3d::Constant(20000.0));
  check_solution();
}

// A probe type with its channels mapped and signed (docs/bench-file.md §[probe.type]: gyros
// carried as (+z, −y, +x), accelerometers as (+y, +x, −z) with a channel of half the scale,
// temperatures in 1/256 °C from −40 °C), as a bench file both fogcal-sim and fogcal read.
const char* const kRotatedType =
    "[probe.type]\nname = \"FOG-ROT\"\ngyro_counts_per_rad = 1.0e6\ngyro_channels = [\"+z\", \"-y\", \"+x\"]\n"
    "accel_counts_per_m_per_s2_s = [20000.0, 20000.0, 10000.0]\naccel_channels = [\"+y\", \"+x\", \"-z\"]\n"
    "temperature_degc_per_count = 0.00390625\ntemperature_offset_degc = -40.0\n\n";

/// `base` (a shipped bench file) with `type` before its [probe.noise] and its map named by an
/// absolute path (the copy is not beside benches/maps/).
std::string with_probe_type(const std::string& base, const std::string& type, const fs::path& out) {
  std::string text = slurp(base);
  text.insert(text.find("[probe.noise]"), type);
  const std::string map = "map = \"maps/plc-indexer.toml\"";
  if (const auto at = text.find(map); at != std::string::npos)
    text.replace(at, map.size(), "map = \"" FOGCAL_SOURCE_DIR "/benches/maps/plc-indexer.toml\"");
  std::ofstream(out) << text;
  return out.string();
}

// The done-when of issue 13: the full plan on fogcal-sim serving the PLC-shaped register map
// (benches/maps/plc-indexer.toml, docs/turntable-maps.md: integer positions in 0.0001°, a pulsed
// start coil and a done bit, no sequence number, no rate mode, no watchdog, no raw encoder counts)
// with a probe of a type of its own, channels mapped and signed. The run says at bring-up what the
// map cannot guarantee and that the probe's reported type agrees, stores the frames in the probe
// frame, and solves within the noise of the simulator's truth (which is in the probe frame).
TEST_F(RunEndToEnd, FullPlanOnAPlcIndexerMapWithAMappedProbeTypeMatchesTheTruth) {
  const std::string bench = with_probe_type(FOGCAL_SOURCE_DIR "/benches/sim-plc.toml", kRotatedType, dir_ / "bench.toml");
  auto sim = std::make_unique<SimProcess>(std::vector<std::string>{"--bench", bench, "--seed", "11", "--noise", "default",
                                                                   "--time-scale", "100", "--truth-out", truth_});
  std::vector<std::string> args = run_args(*sim, FOGCAL_SOURCE_DIR "/plans/six-position-24.toml", false);
  ASSERT_EQ(args[2], "--bench");
  args[3] = bench;
  Child run = spawn(args, (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(300)), 0) << slurp(run.output_path);
  const std::string log = slurp(run.output_path);
  EXPECT_NE(log.find("map 'plc-indexer'"), std::string::npos) << log;
  EXPECT_NE(log.find("no command sequence number"), std::string::npos) << log;
  EXPECT_NE(log.find("reports its type (protocol 1.2): its channels' scales, mapping and temperature scale agree"),
            std::string::npos)
      << log;
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const std::int64_t id = *store->latest_run();
  const bench::RunHeader h = store->run(id);
  EXPECT_EQ(h.probe_type.nominal().accel, Eigen::Vector3d(20000.0, 20000.0, 10000.0));
  EXPECT_EQ(h.probe_type.gyro.axis[1], (model::ChannelAxis{1, -1}));
  // The stored frames are in the probe frame: at the first point (+X up, docs/conventions.md
  // §Positions) the accelerometer along x sees +g at x's nominal scale, whichever channel
  // carried it; the temperature is the World's (25 °C ambient), not the raw 1/256 °C counts.
  const bench::StepRecord first = store->steps(id).front();
  ASSERT_EQ(std::get<calib::StaticPoint>(first.summary).up, model::UpAxis::PlusX);
  std::vector<wire::probe::DataFrame> frames;
  store->for_each_frame(id, 0, -1, [&](const wire::probe::DataFrame& f) { frames.push_back(f); });
  ASSERT_FALSE(frames.empty());
  const double g_counts = 9.79 * 20000.0 * 0.1;  // per frame, within the 6′ tilt and the biases
  EXPECT_NEAR(frames.back().accel[0], g_counts, 0.01 * g_counts);
  EXPECT_NEAR(frames.back().accel[2], 0.0, 0.01 * g_counts);
  EXPECT_NEAR(0.01 * frames.back().gyro_temperature_cdeg, 25.0, 5.0);
  check_solution();
}

// A probe of protocol 1.2 whose reported type is not the declared one is refused at bring-up,
// in one line naming the channel, before anything is written (exit 2). The same probe answering
// as a 1.1 probe reports nothing: the run starts, says the type is unchecked, and the declared
// sign of the gyro carrying x (up in the first turn) holds it at that turn, naming the channel.
TEST_F(RunEndToEnd, AProbeReportingAnotherTypeIsRefusedAndA1_1ProbeIsHeldAtTheFirstTurn) {
  const std::string simulated = with_probe_type(FOGCAL_SOURCE_DIR "/benches/sim.toml", kRotatedType, dir_ / "sim.toml");
  std::string declared_type = kRotatedType;
  declared_type.replace(declared_type.find("\"+x\"]"), 5, "\"-x\"]");  // gyro channel 2 declared −x
  const std::string declared = with_probe_type(FOGCAL_SOURCE_DIR "/benches/sim.toml", declared_type, dir_ / "declared.toml");
  {
    auto sim = std::make_unique<SimProcess>(std::vector<std::string>{"--bench", simulated, "--seed", "11", "--noise", "default",
                                                                     "--time-scale", "100", "--truth-out", truth_});
    std::vector<std::string> args = run_args(*sim, short_plan(200), false);
    args[3] = declared;
    Child run = spawn(args, (dir_ / "refused.log").string());
    ASSERT_EQ(wait_for(run, std::chrono::seconds(60)), 2) << slurp(run.output_path);
    const std::string out = slurp(run.output_path);
    EXPECT_NE(out.find(declared + ": probe SIM-11 on tcp://"), std::string::npos) << out;
    EXPECT_NE(out.find(" is not of the type [probe.type] declares: gyro channel 2: the probe reports it measures +x, "
                       "[probe.type] declares -x"),
              std::string::npos)
        << out;
    EXPECT_FALSE(fs::exists(store_));  // nothing written
  }
  auto sim = std::make_unique<SimProcess>(std::vector<std::string>{"--bench", simulated, "--seed", "11", "--noise", "default",
                                                                   "--time-scale", "100", "--truth-out", truth_,
                                                                   "--fault", "probe-identify-minor 1"});
  std::vector<std::string> args = run_args(*sim, short_plan(200), false);
  args[3] = declared;
  Child run = spawn(args, (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 3) << slurp(run.output_path);
  const std::string log = slurp(store_ + ".log");
  EXPECT_NE(log.find("reports no type (protocol 1.1): [probe.type]'s scales, channel mapping and temperature scale are "
                     "taken as declared, unchecked"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("-> Held: step 5, the turn with +X up: "), std::string::npos) << log;
  EXPECT_NE(log.find("gyro x (the frame's gyro channel 2, declared -x)"), std::string::npos) << log;
}

TEST_F(RunEndToEnd, SingleAxisTableOverRtuWithHandFlips) {
  auto sim = start_sim(1, 100.0);
  Child run = spawn(run_args(*sim, short_plan(200), true, 1), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 0) << slurp(run.output_path);
  const std::string log = slurp(run.output_path);
  EXPECT_NE(log.find("AwaitingOperator"), std::string::npos) << log;
  check_solution();
}

TEST_F(RunEndToEnd, KilledMidPointAndResumedHoldsEveryStepOnce) {
  auto sim = start_sim(3, 100.0);
  const std::string plan = short_plan(200);
  Child run = spawn(run_args(*sim, plan, false), (dir_ / "run.log").string());
  // Kill it while a step is under way after the first eight: once the store holds frames of an
  // attempt at a step that is not complete (reading the store while the run writes it: WAL).
  const bool killed = test::wait_for(
      [&] {
        if (slurp(store_ + ".log").find("step 8 complete") == std::string::npos) return false;
        const std::unique_ptr<bench::RunStore> store = bench::RunStore::open_existing(store_);
        const std::int64_t id = *store->latest_run();
        const std::size_t next = store->first_incomplete_step(id);
        if (next < 8 || store->attempts(id, next) < 1) return false;
        ::kill(run.pid, SIGKILL);
        return true;
      },
      std::chrono::seconds(120));
  ASSERT_TRUE(killed) << slurp(run.output_path);
  EXPECT_EQ(wait_for(run, std::chrono::seconds(10)), 128 + SIGKILL);
  std::size_t done_before = 0;
  {
    const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
    done_before = store->steps(*store->latest_run()).size();
    EXPECT_GE(done_before, 8u);
    EXPECT_LT(done_before, bench::load_plan(plan).steps.size());
  }
  // Killed while running: shown as interrupted (no fogcal run holds the store's lock).
  Child runs = spawn({FOGCAL_BINARY, "runs", "--store", store_, "--json"}, (dir_ / "runs.json").string());
  ASSERT_EQ(wait_for(runs, std::chrono::seconds(20)), 0);
  EXPECT_EQ(nlohmann::json::parse(slurp(runs.output_path))["runs"][0]["status"], "interrupted") << slurp(runs.output_path);
  // Resumed without the stand's and the probe's URIs: the run's own links are used.
  Child resume = spawn({FOGCAL_BINARY, "run", "--bench", bench_file(3), "--store", store_, "--resume", "--operator", "auto"},
                       (dir_ / "resume.log").string());
  ASSERT_EQ(wait_for(resume, std::chrono::seconds(240)), 0) << slurp(resume.output_path);

  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  expect_one_complete_run(*store, plan);
  const std::int64_t id = *store->latest_run();
  // The step that was under way when the run was killed was acquired again; its first frames kept.
  EXPECT_GE(store->attempts(id, done_before), 2);
  check_solution();
}

TEST_F(RunEndToEnd, StoppedRightAfterMoveCommandsKeepsNoFrameOfTheMove) {
  // The reproduction: `fogcal run` stopped (SIGSTOP) for 0.8 s right after a move
  // command, then continued. At ×100 the move ends while it is stopped and 800 frames of probe
  // time wait in the socket, the move's among them; before the frames were assigned by time,
  // the kept point held frames of the move (flagged at thousands of σ by the solve), or the
  // orientation check saw them and held the run.
  auto sim = start_sim(3, 100.0);
  Child run = spawn(run_args(*sim, short_plan(200), false), (dir_ / "run.log").string());
  int stops = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (stops < 8 && std::chrono::steady_clock::now() < deadline) {
    if (count_in_log(store_, "-> Moving") > static_cast<std::size_t>(stops)) {
      ::kill(run.pid, SIGSTOP);
      std::this_thread::sleep_for(std::chrono::milliseconds(800));
      ::kill(run.pid, SIGCONT);
      ++stops;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(stops, 8) << slurp(run.output_path);
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 0) << slurp(run.output_path);
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const std::int64_t id = *store->latest_run();
  test::expect_points_at_rest(*store, id, 0.1);
  check_solution();
}

TEST_F(RunEndToEnd, AStandLateOrSilentWhileTheProbeStreamsLosesNothing) {
  // Stand replies past the driver's timeout (300 ms) and lost ones, every 1.2 s of wall time
  // through the run (far enough apart for the driver to recover from each: a timeout costs a
  // reconnect, ≈ 0.4 s), while the probe streams at ×100 (≥ 40 s of probe time each recovery):
  // the probe is read on its own thread, so no frame is lost, and each step's frames are chosen
  // by time, so none is misassigned; the driver's retries make the stand's hiccups invisible.
  auto sim = start_sim(3, 100.0);
  Child run = spawn(run_args(*sim, short_plan(200), false), (dir_ / "run.log").string());
  // One fault armed at a time: the simulator keeps an injected fault until requests consume it,
  // so faults injected while the driver backs off between reconnects would all land on its next
  // attempts (8 failed reconnects in a row held the run once under load: a stand silent for 10 s,
  // not one late now and then, which is what this test is about).
  int faults = 0, status = 0, code = -2;
  std::uint64_t armed_delays = 0, armed_drops = 0;
  while (faults < 40) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1200));
    if (::waitpid(run.pid, &status, WNOHANG) == run.pid) {
      code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      break;
    }
    const nlohmann::json st = sim->status();
    if (st["modbus_delayed"].get<std::uint64_t>() < armed_delays || st["modbus_dropped"].get<std::uint64_t>() < armed_drops)
      continue;  // the last fault is still armed
    const bool delay = faults % 2 == 0;
    ASSERT_EQ(sim->control(delay ? "modbus-delay 450 2" : "modbus-drop 1"), "ok");
    (delay ? armed_delays : armed_drops) += delay ? 2 : 1;
    ++faults;
  }
  if (code == -2) code = wait_for(run, std::chrono::seconds(240));
  ASSERT_EQ(code, 0) << slurp(run.output_path);
  ASSERT_GE(faults, 6);
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const std::int64_t id = *store->latest_run();
  for (const bench::StepRecord& r : store->steps(id)) {
    EXPECT_EQ(r.frames_missing, 0u) << "step " << r.index + 1;
    EXPECT_EQ(store->attempts(id, r.index), 1) << "step " << r.index + 1;
  }
  test::expect_points_at_rest(*store, id, 0.1);
  check_solution();
}

// Stopped by SIGINT: held, and the resume command fogcal prints works as pasted (it names no
// URIs: the store holds the run's links).
TEST_F(RunEndToEnd, TheResumeCommandPrintedAfterAHoldWorksAsPasted) {
  auto sim = start_sim(3, 100.0);
  const std::string plan = short_plan(200);
  Child run = spawn(run_args(*sim, plan, false), (dir_ / "run.log").string());
  EXPECT_TRUE(test::wait_for([&] { return slurp(store_ + ".log").find("step 4 complete") != std::string::npos; },
                              std::chrono::seconds(120), std::chrono::milliseconds(10)))
      << slurp(run.output_path);
  ::kill(run.pid, SIGINT);
  ASSERT_EQ(wait_for(run, std::chrono::seconds(30)), 3) << slurp(run.output_path);
  const std::string out = slurp(run.output_path);
  const std::string marker = "resume with: ";
  const std::size_t at = out.rfind(marker);
  ASSERT_NE(at, std::string::npos) << out;
  std::string command = out.substr(at + marker.size(), out.find('\n', at) - at - marker.size());
  ASSERT_EQ(command.rfind("fogcal run ", 0), 0u) << command;
  EXPECT_EQ(command.find("--turntable"), std::string::npos) << command;
  command.replace(0, std::string("fogcal").size(), FOGCAL_BINARY);
  // As pasted at a terminal; a 3-axis stand asks nothing of the operator unless something fails.
  const int rc = std::system((command + " > " + (dir_ / "resume.log").string() + " 2>&1 < /dev/null").c_str());
  ASSERT_TRUE(WIFEXITED(rc));
  ASSERT_EQ(WEXITSTATUS(rc), 0) << slurp((dir_ / "resume.log").string());
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  expect_one_complete_run(*store, plan);
}

TEST_F(RunEndToEnd, OneRunPerStoreAtATime) {
  // Another fogcal run holds the store's lock: refused at once, one line, exit 2, nothing written.
  auto lock = std::make_unique<bench::RunLock>(store_);
  Child run = spawn({FOGCAL_BINARY, "run", "--bench", FOGCAL_SOURCE_DIR "/benches/sim.toml", "--plan",
                     FOGCAL_SOURCE_DIR "/plans/six-position-24.toml", "--store", store_, "--operator", "auto"},
                    (dir_ / "run.log").string());
  EXPECT_EQ(wait_for(run, std::chrono::seconds(20)), 2);
  EXPECT_EQ(slurp(run.output_path), "fogcal: " + store_ + ": in use by another fogcal run (lock " + store_ + ".lock)\n");
  EXPECT_FALSE(fs::exists(store_));
}

}  // namespace
