// Kills (docs/reliability.md): `fogcal run` SIGKILLed at random instants (10 by default, from a
// fixed seed) and resumed each time, and fogcal-sim killed and started again half-way (new ports,
// the same seed: the same probe and stand), against the full plan at ×100. Then:
//   - one run in the store, complete, every step exactly once;
//   - every kept summary equals the one recomputed from its own stored frames, exactly (nothing
//     acquired is lost, nothing is summarised from frames that are not in the store);
//   - no kept point holds a frame of a moving probe; the coefficients are within 5 σ of the truth.
// (No one quick-stops a stand when fogcal is killed: the stand's watchdog does, in 2 s.)
// FOGCAL_SOAK_KILLS and FOGCAL_SOAK_SEED make it a long soak (scripts/soak-kills): rounds of ten
// kills, each round a complete run in a store of its own, every invariant checked after each.
#include <gtest/gtest.h>

#include <cstdlib>
#include <iostream>
#include <random>

#include "e2e_harness.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/observations.hpp"
#include "points_at_rest.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::test;

std::uint64_t env_or(const char* name, std::uint64_t fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::strtoull(v, nullptr, 10) : fallback;
}

class KillAndResume : public EndToEnd {
 protected:
  void round(std::size_t number, std::uint64_t kills, std::mt19937_64& rng);
};

/// Every kept summary against its own frames, recomputed as the sequencer does.
void expect_summaries_from_their_frames(const bench::RunStore& store, std::int64_t id, double dt) {
  for (const bench::StepRecord& r : store.steps(id)) {
    std::vector<wire::probe::DataFrame> frames;
    store.for_each_frame(id, r.index, r.attempt, [&](const wire::probe::DataFrame& f) {
      if (f.sequence >= r.first_sequence && f.sequence <= r.last_sequence) frames.push_back(f);
    });
    ASSERT_FALSE(frames.empty()) << "step " << r.index + 1;
    EXPECT_EQ(frames.size(), r.last_sequence - r.first_sequence + 1) << "step " << r.index + 1;
    if (const auto* p = std::get_if<calib::StaticPoint>(&r.summary)) {
      calib::StaticAccumulator acc;
      for (const auto& f : frames)
        acc.add(dt, Eigen::Vector3d(f.gyro[0], f.gyro[1], f.gyro[2]), Eigen::Vector3d(f.accel[0], f.accel[1], f.accel[2]),
                0.01 * f.gyro_temperature_cdeg);
      calib::StaticPoint q = *p;
      acc.finish(q);
      EXPECT_EQ(q.samples, p->samples) << "step " << r.index + 1;
      EXPECT_EQ(q.accel_rate, p->accel_rate) << "step " << r.index + 1;
      EXPECT_EQ(q.gyro_rate, p->gyro_rate) << "step " << r.index + 1;
      EXPECT_EQ(q.accel_spread, p->accel_spread) << "step " << r.index + 1;
      EXPECT_EQ(q.gyro_spread, p->gyro_spread) << "step " << r.index + 1;
      EXPECT_EQ(q.duration, p->duration) << "step " << r.index + 1;
      EXPECT_EQ(q.temperature, p->temperature) << "step " << r.index + 1;
      EXPECT_EQ(p->start_time, static_cast<double>(frames.front().time_us) * 1e-6 - dt) << "step " << r.index + 1;
    } else {
      const auto& t = std::get<calib::RateTurn>(r.summary);
      Eigen::Vector3d gyro = Eigen::Vector3d::Zero(), accel = Eigen::Vector3d::Zero();
      for (const auto& f : frames)
        for (int i = 0; i < 3; ++i) {
          gyro[i] += f.gyro[static_cast<std::size_t>(i)];
          accel[i] += f.accel[static_cast<std::size_t>(i)];
        }
      EXPECT_EQ(t.samples, frames.size()) << "step " << r.index + 1;
      EXPECT_EQ(t.gyro_counts, gyro) << "step " << r.index + 1;
      EXPECT_EQ(t.accel_counts, accel) << "step " << r.index + 1;
    }
  }
}

/// One round: a complete run in its own store, `kills` SIGKILLs at random instants on the way
/// (the simulator killed and restarted after half of them), every invariant at the end.
void KillAndResume::round(std::size_t number, std::uint64_t kills, std::mt19937_64& rng) {
  store_ = (dir_ / ("round-" + std::to_string(number) + ".db")).string();
  std::uniform_int_distribution<int> instant_ms(250, 1000);
  const std::string plan = short_plan(300);  // ≈ 11 s at ×100: it outlives ten kills
  auto sim = start_sim(3, 100.0);
  std::vector<std::string> args = run_args(*sim, plan, false);
  std::uint64_t killed = 0;
  std::vector<int> exits;
  for (int launch = 0; exits.empty() || exits.back() != 0; ++launch) {
    ASSERT_LT(launch, static_cast<int>(kills) + 8) << "no end: exits " << ::testing::PrintToString(exits);
    std::vector<std::string> a = args;
    // Resume once the run is in the store (a launch killed during its bring-up left none).
    if (launch > 0 && fs::exists(store_) && bench::RunStore::open_existing(store_)->latest_run()) a.push_back("--resume");
    Child run = spawn(a, (dir_ / ("round-" + std::to_string(number) + "-run-" + std::to_string(launch) + ".log")).string());
    if (killed == kills) {
      exits.push_back(wait_for(run, std::chrono::seconds(240)));
      continue;
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(instant_ms(rng));
    int status = 0;
    bool ended = false;
    while (!ended && std::chrono::steady_clock::now() < until) {
      if (::waitpid(run.pid, &status, WNOHANG) == run.pid) ended = true;
      else std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    if (ended) {
      exits.push_back(WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status));
      continue;
    }
    ::kill(run.pid, SIGKILL);
    exits.push_back(wait_for(run, std::chrono::seconds(10)));
    if (++killed == kills / 2) {
      // The simulator too: killed, and started again (new ports, same seed: same probe, same
      // stand, not homed, its clock from 0 again).
      sim.reset();
      sim = start_sim(3, 100.0);
      args = run_args(*sim, plan, false);
    }
  }
  EXPECT_EQ(killed, kills) << "the run ended before every kill: exits " << ::testing::PrintToString(exits);
  for (int code : exits) EXPECT_TRUE(code == 0 || code == 3 || code == 128 + SIGKILL) << ::testing::PrintToString(exits);

  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  expect_one_complete_run(*store, plan);
  const std::int64_t id = *store->latest_run();
  // The kills landed in acquisitions: attempts whose frames were kept and that were not finished.
  int interrupted = 0;
  for (const bench::StepRecord& r : store->steps(id)) interrupted += store->attempts(id, r.index) - 1;
  EXPECT_GE(interrupted, static_cast<int>(kills / 3)) << "interrupted attempts";
  std::cout << "round " << number << ": kills " << killed << ", interrupted attempts " << interrupted << ", exits "
            << ::testing::PrintToString(exits) << std::endl;
  expect_summaries_from_their_frames(*store, id, 0.1);
  expect_points_at_rest(*store, id, 0.1);
  check_solution();
}

TEST_F(KillAndResume, RandomKillsAndASimulatorRestartLoseNothing) {
  const std::uint64_t kills = env_or("FOGCAL_SOAK_KILLS", 10);
  std::mt19937_64 rng(env_or("FOGCAL_SOAK_SEED", 2026));
  for (std::uint64_t done = 0, number = 1; done < kills && !HasFailure(); ++number) {
    const std::uint64_t now = std::min<std::uint64_t>(10, kills - done);
    round(number, now, rng);
    done += now;
  }
}

}  // namespace
