// End to end over loopback: fogcal-sim (default noise, 6′ tilt, 10″ positioning error, random
// north offset) driven by `fogcal run` through Modbus TCP or RTU on a pty and the probe link;
// `fogcal solve` on the store; every coefficient against the simulator's --truth-out.
//
// Tolerance: 5 σ, σ being the closed form's error predicted from the noise model of the
// simulator's default preset for these very observations (calib::predict_errors). The default
// solver (the full fit) is at least as good as the closed form where the closed form has no
// floor, and has none of its floors; 5 σ over 33 values fails by chance with p < 2e-5.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/file.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_session.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/truth_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/sim/world.hpp"
#include "sim_process.hpp"
#include "temp_dir.hpp"

namespace {

using namespace fogcal;
namespace fs = std::filesystem;

struct Child {
  pid_t pid = -1;
  std::string output_path;
};

/// Starts a program with stdout and stderr to `output_path`.
Child spawn(const std::vector<std::string>& args, const std::string& output_path) {
  Child c;
  c.output_path = output_path;
  c.pid = ::fork();
  if (c.pid == 0) {
    const int fd = ::open(output_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    const int null = ::open("/dev/null", O_RDONLY);
    ::dup2(null, 0);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return c;
}

/// Waits for the child; its exit code, or −1 after `timeout` (then it is killed).
int wait_for(Child& c, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(c.pid, &status, WNOHANG) == c.pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(c.pid, SIGKILL);
  ::waitpid(c.pid, nullptr, 0);
  return -1;
}

class RunEndToEnd : public ::testing::Test {
 protected:
  void TearDown() override {
    if (HasFailure()) tmp_.keep();  // its logs and store, to look at
  }
  static std::string slurp(const std::string& path) { return test::read_file(path); }

  std::unique_ptr<test::SimProcess> start_sim(int stand_axes, double time_scale) {
    return std::make_unique<test::SimProcess>(std::vector<std::string>{
        "--bench", FOGCAL_SOURCE_DIR "/benches/sim.toml", "--seed", "11", "--noise", "default", "--time-scale",
        std::to_string(time_scale), "--stand-axes", std::to_string(stand_axes), "--truth-out", truth_});
  }

  static std::string bench_file(int stand_axes) {
    return stand_axes == 3 ? FOGCAL_SOURCE_DIR "/benches/sim.toml" : FOGCAL_SOURCE_DIR "/benches/sim-single-axis.toml";
  }

  std::vector<std::string> run_args(const test::SimProcess& sim, const std::string& plan, bool rtu, int stand_axes = 3) {
    const std::string stand = rtu ? "rtu://" + sim.endpoints["modbus_rtu"].get<std::string>() + "?baud=115200"
                                  : "tcp://" + sim.endpoints["modbus_tcp"].get<std::string>();
    return {FOGCAL_BINARY, "run", "--bench", bench_file(stand_axes), "--plan", plan, "--store", store_,
            "--turntable", stand, "--probe", "tcp://" + sim.endpoints["probe_tcp"].get<std::string>(), "--operator", "auto",
            "--sim-control", sim.endpoints["control"].get<std::string>()};
  }

  /// `fogcal solve --store --json` against the truth, 5 σ of the closed form's predicted error.
  void check_solution() {
    Child solve = spawn({FOGCAL_BINARY, "solve", "--store", store_, "--json", "--truth", truth_}, (dir_ / "solve.json").string());
    ASSERT_EQ(wait_for(solve, std::chrono::seconds(60)), 0) << slurp(solve.output_path);
    const nlohmann::json out = nlohmann::json::parse(slurp(solve.output_path));

    const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
    const calib::Observations obs = store->observations(*store->latest_run());
    const model::CoefficientSet truth = bench::load_truth_coefficients(truth_);
    sim::WorldConfig w;
    w.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::Default);
    w.probe.sample_rate = 10.0;
    const std::vector<double> sigma = calib::predict_errors(obs, sim::noise_model_of(w), truth,
                                                            [](const calib::Observations& o) { return calib::solve_closed_form(o); });
    const auto t = model::engineering_values(truth);
    ASSERT_EQ(out["coefficients"].size(), t.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      const nlohmann::json& c = out["coefficients"][i];
      ASSERT_EQ(c["name"], t[i].name);
      EXPECT_LE(std::abs(c["estimate"].get<double>() - t[i].value), 5.0 * sigma[i])
          << t[i].name << ": estimate " << c["estimate"] << ", truth " << t[i].value << ", σ " << sigma[i];
    }
  }

  std::string short_plan(std::size_t dwell_frames) {
    std::string text = slurp(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
    const std::string key = "dwell_frames = 600";
    text.replace(text.find(key), key.size(), "dwell_frames = " + std::to_string(dwell_frames));
    const std::string path = (dir_ / "plan.toml").string();
    std::ofstream(path) << text;
    return path;
  }

  test::TempDir tmp_{"fogcal-e2e"};
  const fs::path& dir_ = tmp_.dir();
  std::string store_ = tmp_.file("runs.db"), truth_ = tmp_.file("truth.json");
};

TEST_F(RunEndToEnd, FullPlanOverModbusTcpMatchesTheTruth) {
  auto sim = start_sim(3, 100.0);
  Child run = spawn(run_args(*sim, FOGCAL_SOURCE_DIR "/plans/six-position-24.toml", false), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(240)), 0) << slurp(run.output_path);
  check_solution();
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
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  bool killed = false;
  while (!killed && std::chrono::steady_clock::now() < deadline) {
    if (slurp(store_ + ".log").find("step 8 complete") != std::string::npos) {
      const std::unique_ptr<bench::RunStore> store = bench::RunStore::open_existing(store_);
      const std::int64_t id = *store->latest_run();
      const std::size_t next = store->first_incomplete_step(id);
      if (next >= 8 && store->attempts(id, next) >= 1) {
        ::kill(run.pid, SIGKILL);
        killed = true;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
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
  const std::int64_t id = *store->latest_run();
  EXPECT_EQ(store->runs().size(), 1u);
  EXPECT_EQ(store->run(id).status, bench::RunStatus::Complete);
  const std::vector<bench::StepRecord> steps = store->steps(id);
  ASSERT_EQ(steps.size(), bench::load_plan(plan).steps.size());
  for (std::size_t i = 0; i < steps.size(); ++i) EXPECT_EQ(steps[i].index, i);
  // The step that was under way when the run was killed was acquired again; its first frames kept.
  EXPECT_GE(store->attempts(id, done_before), 2);
  check_solution();
}

// Stopped by SIGINT: held, and the resume command fogcal prints works as pasted (it names no
// URIs: the store holds the run's links).
TEST_F(RunEndToEnd, TheResumeCommandPrintedAfterAHoldWorksAsPasted) {
  auto sim = start_sim(3, 100.0);
  const std::string plan = short_plan(200);
  Child run = spawn(run_args(*sim, plan, false), (dir_ / "run.log").string());
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (slurp(store_ + ".log").find("step 4 complete") == std::string::npos && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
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
  EXPECT_EQ(store->runs().size(), 1u);
  EXPECT_EQ(store->run(1).status, bench::RunStatus::Complete);
  EXPECT_EQ(store->steps(1).size(), bench::load_plan(plan).steps.size());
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
