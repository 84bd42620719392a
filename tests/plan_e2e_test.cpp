// The optimised plan over the wire: fogcal-sim (benches/sim.toml: default noise, 6′ tilt, 10″
// positioning error) driven by `fogcal run` over Modbus TCP with plans/optimised-sim-3-axis.toml;
// `fogcal solve` within the noise of its own predicted σ; and the run's stand time against
// `fogcal plan time`'s prediction (docs/plan-design.md §Stand time).
#include <gtest/gtest.h>

#include "e2e_harness.hpp"
#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/stand_time_model.hpp"
#include "fogcal/calib/stand_time.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::test;

class PlanEndToEnd : public EndToEnd {};

/// `fogcal solve --store --json --truth`: every coefficient within 5 σ of the truth, σ the full
/// fit's own (from the noise model; the prediction that tests/plan_design_test.cpp and
/// docs/benchmarks.md check over seeds): 33 values at 5 σ fail by chance with p < 2e-5.
void expect_within_five_sigma(const fs::path& dir, const std::string& store, const std::string& truth) {
  Child solve = spawn({FOGCAL_BINARY, "solve", "--store", store, "--json", "--truth", truth}, (dir / "solve.json").string());
  ASSERT_EQ(wait_for(solve, std::chrono::seconds(60)), 0) << slurp(solve.output_path);
  const nlohmann::json out = nlohmann::json::parse(slurp(solve.output_path));
  ASSERT_EQ(out["coefficients"].size(), 33u);
  for (const nlohmann::json& c : out["coefficients"])
    EXPECT_LE(std::abs(c["error"].get<double>()), 5.0 * c["predicted_sigma"].get<double>()) << c.dump();
}

TEST_F(PlanEndToEnd, OptimisedPlanSolvesWithinItsSigmaAndTakesItsPredictedTime) {
  const double scale = 50.0;
  const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/optimised-sim-3-axis.toml";
  auto sim = start_sim(3, scale);
  Child run = spawn(run_args(*sim, plan_path, false), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(300)), 0) << slurp(run.output_path);

  expect_within_five_sigma(dir_, store_, truth_);

  // The stand time. The model knows everything the sequencer waits for in probe time; what it
  // cannot know is the wall time spent between steps (the store's commit with its fsync, Modbus
  // round trips, a loaded machine), which a simulator at ×50 stretches fifty-fold. So: never more
  // than 3 % below the prediction (that wall time only adds), and at most 3 % plus 50 ms of wall
  // time per step above it (measured on this machine: ≈ 20 ms per step; docs/benchmarks.md has a
  // full run at ×20 within 0.7 %).
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open(store_);
  const double measured = bench::measured_stand_time(*store, *store->latest_run());
  const calib::Plan plan = bench::load_plan(plan_path);
  const double predicted =
      calib::predict_stand_time(plan, bench::stand_time_model(bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim.toml"), plan)).total();
  const double wall_allowance = static_cast<double>(plan.steps.size()) * 0.050 * scale;
  EXPECT_GE(measured, 0.97 * predicted) << "measured " << measured << " s, predicted " << predicted << " s";
  EXPECT_LE(measured, 1.03 * predicted + wall_allowance) << "measured " << measured << " s, predicted " << predicted << " s";
  std::printf("stand time: measured %.1f s, predicted %.1f s (ratio %.4f) at x%.0f\n", measured, predicted, predicted / measured, scale);
}

// The single-axis table's optimised plan: its +X face is two positions (one heading of its own
// dwell, then three with the turns), which must run without a second flip.
TEST_F(PlanEndToEnd, SingleAxisOptimisedPlanSolvesWithinItsSigma) {
  const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/optimised-sim-single-axis.toml";
  auto sim = start_sim(1, 100.0);
  Child run = spawn(run_args(*sim, plan_path, false, 1), (dir_ / "run.log").string());
  ASSERT_EQ(wait_for(run, std::chrono::seconds(300)), 0) << slurp(run.output_path);
  EXPECT_EQ(count_in_log(store_, "-> AwaitingOperator"), 6u);  // one flip per face
  expect_within_five_sigma(dir_, store_, truth_);
}

}  // namespace
