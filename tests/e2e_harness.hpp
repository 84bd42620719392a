#pragma once
// The end-to-end harness: fogcal-sim and `fogcal run` as child processes over loopback, a
// temporary directory per test, and the solution checked against the simulator's --truth-out.
//
// Tolerance of check_solution(): 5 σ, σ being the closed form's error predicted from the noise
// model of the simulator's default preset for these very observations (calib::predict_errors).
// The default solver (the full fit) is at least as good as the closed form where the closed form
// has no floor, and has none of its floors; 5 σ over 33 values fails by chance with p < 2e-5.
#include <gtest/gtest.h>

#include <optional>

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/truth_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/sim/world.hpp"
#include "sim_process.hpp"

namespace fogcal::test {

namespace fs = std::filesystem;

struct Child {
  pid_t pid = -1;
  std::string output_path;
};

/// Starts a program with stdout and stderr to `output_path`.
inline Child spawn(const std::vector<std::string>& args, const std::string& output_path) {
  Child c;
  c.output_path = output_path;
  c.pid = ::fork();
  if (c.pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // dies with the test (see SimProcess)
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

inline std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// The child's exit code (128 + the signal that ended it) if it has ended, reaping it; else nothing.
inline std::optional<int> exit_code_if_ended(Child& c) {
  int status = 0;
  if (::waitpid(c.pid, &status, WNOHANG) != c.pid) return std::nullopt;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// Waits for the child; its exit code, or −1 after `timeout` (then it is killed).
inline int wait_for(Child& c, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (const std::optional<int> code = exit_code_if_ended(c)) return *code;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(c.pid, SIGKILL);
  ::waitpid(c.pid, nullptr, 0);
  return -1;
}

class EndToEnd : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::replace(name.begin(), name.end(), '/', '-');  // parameterised: "Test/Param"
    dir_ = fs::temp_directory_path() / ("fogcal-e2e-" + std::to_string(::getpid()) + "-" + name);
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    store_ = (dir_ / "runs.db").string();
    truth_ = (dir_ / "truth.json").string();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  std::unique_ptr<SimProcess> start_sim(int stand_axes, double time_scale, std::vector<std::string> extra = {}) {
    std::vector<std::string> args{"--bench", FOGCAL_SOURCE_DIR "/benches/sim.toml", "--seed", "11", "--noise", "default",
                                  "--time-scale", std::to_string(time_scale), "--stand-axes", std::to_string(stand_axes),
                                  "--truth-out", truth_};
    args.insert(args.end(), extra.begin(), extra.end());
    return std::make_unique<SimProcess>(args);
  }

  static std::string bench_file(int stand_axes) {
    return stand_axes == 3 ? FOGCAL_SOURCE_DIR "/benches/sim.toml" : FOGCAL_SOURCE_DIR "/benches/sim-single-axis.toml";
  }

  std::vector<std::string> run_args(const SimProcess& sim, const std::string& plan, bool rtu, int stand_axes = 3) {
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

  fs::path dir_;
  std::string store_, truth_;
};


/// The store holds one complete run of `plan_path` with every step exactly once, in order.
inline void expect_one_complete_run(const bench::RunStore& store, const std::string& plan_path) {
  ASSERT_EQ(store.runs().size(), 1u);
  const std::int64_t id = *store.latest_run();
  EXPECT_EQ(store.run(id).status, bench::RunStatus::Complete);
  const std::vector<bench::StepRecord> steps = store.steps(id);
  ASSERT_EQ(steps.size(), bench::load_plan(plan_path).steps.size());
  for (std::size_t i = 0; i < steps.size(); ++i) EXPECT_EQ(steps[i].index, i);
}

/// Counts the occurrences of `what` in the run's log beside the store.
inline std::size_t count_in_log(const std::string& store, const std::string& what) {
  const std::string log = slurp(store + ".log");
  std::size_t n = 0;
  for (std::size_t at = log.find(what); at != std::string::npos; at = log.find(what, at + 1)) ++n;
  return n;
}

}  // namespace fogcal::test
