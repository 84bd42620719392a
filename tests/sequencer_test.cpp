// The sequencer against an in-process World (tests/world_bench.hpp): the full plan, hand flips
// with a wrong flip, re-acquisition after lost frames, recovery from a stand fault, hold on an
// e-stop, and resume after the run was stopped mid-point. Estimates are compared with the World's
// truth; tolerances are 1e-6 of the noise model's predicted error (noise-free worlds).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "world_bench.hpp"

namespace {

using namespace fogcal;
using doubles::MemoryStore;
using doubles::ScriptedOperator;
using doubles::WorldProbe;
using doubles::WorldStand;

calib::Plan default_plan() { return bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"); }

sim::WorldOptions noise_free(int axes) {
  sim::WorldOptions o;
  o.seed = 7;
  o.noise = sim::NoisePreset::None;
  o.stand_axes = axes;
  o.tilt = 0.0;
  o.positioning_error = 0.0;
  return o;
}

bench::SequencerOptions fast_options() {
  bench::SequencerOptions o;
  o.poll_period = std::chrono::milliseconds(0);  // in-process: poll the stand at every frame
  o.operator_thread = false;                     // the World is not thread-safe
  return o;
}

struct Bench {
  explicit Bench(const sim::WorldOptions& o) : world(sim::random_world(o)), stand(world), probe(world), op(world) {}
  std::int64_t begin(const calib::Plan& plan) {
    bench::RunHeader h;
    h.plan_name = plan.name;
    h.step_count = plan.steps.size();
    h.site = world.config().site;
    h.sample_rate = plan.sample_rate;
    return store.begin_run(h);
  }
  bench::RunState run(const calib::Plan& plan, std::int64_t id, bench::Sequencer::ProgressSink progress = {},
                      const std::atomic<bool>* stop = nullptr) {
    bench::SequencerOptions o = fast_options();
    o.stop_request = stop;
    bench::Sequencer s(stand, probe, store, op, o, std::move(progress));
    return s.run(plan, id, world.config().site);
  }
  sim::World world;
  WorldStand stand;
  WorldProbe probe;
  ScriptedOperator op;
  MemoryStore store;
};

// The probe's wire carries whole counts (the remainder carried on), so even a noise-free World
// leaves each window sum off by the difference of two remainders (uniform, variance 1/6 count²).
// Bound: 1e-6 of the error the default noise model predicts, plus 6 σ of that quantisation
// alone (a sum of a few uniform terms never exceeds √3·n of its σ; 6 covers n ≤ 12).
void expect_exact(const calib::Observations& obs, const sim::WorldConfig& truth_world) {
  const model::CoefficientSet& truth = truth_world.probe.coefficients;
  const calib::Solver closed_form = [](const calib::Observations& o) { return calib::solve_closed_form(o); };
  sim::WorldConfig noisy = truth_world;
  noisy.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::Default);
  const std::vector<double> sigma = calib::predict_errors(obs, sim::noise_model_of(noisy), truth, closed_form);
  sim::WorldConfig counts_only = truth_world;
  counts_only.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::None);
  calib::ProbeNoiseModel quantisation = sim::noise_model_of(counts_only);
  quantisation.quantized = true;
  const std::vector<double> sigma_q = calib::predict_errors(obs, quantisation, truth, closed_form);
  const auto t = model::engineering_values(truth), e = model::engineering_values(calib::solve_closed_form(obs));
  for (std::size_t i = 0; i < t.size(); ++i) {
    ASSERT_GT(sigma[i], 0.0) << t[i].name;
    EXPECT_LE(std::abs(e[i].value - t[i].value), 1e-6 * sigma[i] + 6.0 * sigma_q[i])
        << t[i].name << " (predicted σ " << sigma[i] << ", of the whole counts " << sigma_q[i] << ")";
  }
}

TEST(Sequencer, ThreeAxisPlanMatchesTruth) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  EXPECT_EQ(b.store.run(id).status, bench::RunStatus::Complete);
  EXPECT_EQ(b.store.completions, static_cast<int>(plan.steps.size()));
  const calib::Observations obs = b.store.observations(id);
  EXPECT_EQ(obs.points.size(), 24u);
  EXPECT_EQ(obs.turns.size(), 6u);
  expect_exact(obs, b.world.config());
  // Every transition is logged.
  EXPECT_TRUE(std::any_of(b.store.events.begin(), b.store.events.end(), [](const std::string& e) { return e.find("Homing -> Moving") != std::string::npos; }));
  EXPECT_TRUE(std::any_of(b.store.events.begin(), b.store.events.end(), [](const std::string& e) { return e.find("-> Complete") != std::string::npos; }));
}

TEST(Sequencer, SingleAxisWrongFlipsAreCaughtAndNoPointIsInTheWrongPosition) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(1));
  b.op.wrong_flips = 2;
  const std::int64_t id = b.begin(plan);
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  EXPECT_EQ(b.op.flips, 6 + 2);  // six positions, two of them flipped wrongly first
  EXPECT_EQ(std::count_if(b.store.events.begin(), b.store.events.end(),
                          [](const std::string& e) { return e.rfind("wrong flip", 0) == 0; }),
            2);
  const calib::Observations obs = b.store.observations(id);
  const double g_counts = b.world.config().site.gravity() * model::NominalScales{}.accel;
  for (const calib::StaticPoint& p : obs.points) {
    const int k = model::axis_index(p.up);
    EXPECT_NEAR(p.accel_rate[k] / g_counts, model::axis_sign(p.up), 0.01) << model::to_string(p.up);
  }
  expect_exact(obs, b.world.config());
}

TEST(Sequencer, LostFramesMeanTheStepIsAcquiredAgainAndNothingIsLost) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  bool dropped = false;
  auto progress = [&](const bench::Progress& p) {
    if (!dropped && p.state == bench::RunState::Acquiring && p.step == 2 && p.frames >= 300) {
      b.probe.drop.insert(b.probe.frames_made + 1);
      dropped = true;
    }
  };
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Complete);
  ASSERT_TRUE(dropped);
  EXPECT_EQ(b.store.attempts(id, 2), 2);
  EXPECT_EQ(b.store.steps(id).at(2).attempt, 1);
  for (std::size_t s = 0; s < plan.steps.size(); ++s)
    if (s != 2) {
      EXPECT_EQ(b.store.attempts(id, s), 1) << s;
    }
  // The frames of the discarded attempt are kept.
  std::size_t first = 0;
  b.store.for_each_frame(id, 2, 0, [&](const wire::probe::DataFrame&) { ++first; });
  EXPECT_GE(first, 300u);
  expect_exact(b.store.observations(id), b.world.config());
}

TEST(Sequencer, StandFaultDuringATurnIsRecoveredAndTheTurnAcquiredAgain) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  bool faulted = false;
  std::size_t turn_step = 0;
  auto progress = [&](const bench::Progress& p) {
    if (!faulted && p.state == bench::RunState::Turning && p.frames >= 50) {
      b.stand.inject_fault(0, 16, /*restart=*/true);
      faulted = true;
      turn_step = p.step;
    }
  };
  const int homings_before = b.stand.homings;
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Complete);
  ASSERT_TRUE(faulted);
  EXPECT_GT(b.stand.homings, homings_before + 3);  // homed at the start, and again after the fault
  EXPECT_EQ(b.store.attempts(id, turn_step), 2);
  ASSERT_EQ(b.op.problems.size(), 1u);
  EXPECT_NE(b.op.problems[0].find("faulted (code 16)"), std::string::npos) << b.op.problems[0];
  EXPECT_EQ(b.store.steps(id).size(), plan.steps.size());
}

TEST(Sequencer, EStopDuringATurnStopsTheStandAndHoldsTheRunResumably) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  b.op.recoveries = 0;  // the operator does not continue
  const std::int64_t id = b.begin(plan);
  std::optional<double> turn_start;
  auto progress = [&](const bench::Progress& p) {
    if (p.step == 4 && p.state == bench::RunState::Turning && p.frames >= 50 && !turn_start) {
      turn_start = b.world.encoder(sim::kAzimuth);  // mid-turn
      b.stand.estop = true;
    }
  };
  EXPECT_EQ(b.run(plan, id, progress), bench::RunState::Held);
  ASSERT_TRUE(turn_start);
  EXPECT_EQ(b.store.run(id).status, bench::RunStatus::Held);
  EXPECT_EQ(b.store.first_incomplete_step(id), 4u);
  ASSERT_EQ(b.op.problems.size(), 1u);
  EXPECT_NE(b.op.problems[0].find("e-stop"), std::string::npos);
  EXPECT_GE(b.stand.quick_stops, 1);
  // 10 s later (the World advances only as frames are made) the table is at rest: a turn left to
  // itself would still be going for another 20 s.
  for (int k = 0; k < 100; ++k) b.world.next_frame();
  EXPECT_FALSE(b.world.moving());
  // Stopped short of the turn's end (it was under way at 10 °/s): the quick stop acted.
  EXPECT_LT(b.world.encoder(sim::kAzimuth), 270.0 * units::kDeg + 2.0 * units::kPi - 0.5);
}

TEST(Sequencer, EStopIsReleasedWhenTheOperatorContinuesAndTheRunCompletes) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  b.op.recoveries = 1;
  const std::int64_t id = b.begin(plan);
  bool pressed = false;
  auto progress = [&](const bench::Progress& p) {
    if (!pressed && p.step == 7 && p.state == bench::RunState::Acquiring && p.frames >= 100) b.stand.estop = pressed = true;
  };
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Complete);
  EXPECT_FALSE(b.stand.estop);
  EXPECT_EQ(b.store.attempts(id, 7), 2);
  EXPECT_TRUE(std::any_of(b.store.events.begin(), b.store.events.end(),
                          [](const std::string& e) { return e == "releasing the stand's e-stop latch"; }));
  expect_exact(b.store.observations(id), b.world.config());
}

TEST(Sequencer, ResumeAfterALostProbeHoldsEveryStepExactlyOnce) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  b.op.recoveries = 0;
  const std::int64_t id = b.begin(plan);
  std::size_t interrupted = 0;
  auto progress = [&](const bench::Progress& p) {
    if (b.probe.lose_link_at == 0 && p.step == 9 && p.state == bench::RunState::Acquiring && p.frames >= 200) {
      b.probe.lose_link_at = b.probe.frames_made + 1;
      interrupted = p.step;
    }
  };
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Held);
  EXPECT_EQ(b.store.first_incomplete_step(id), interrupted);
  // The bench comes back: resume with a willing operator.
  b.op.recoveries = 3;
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  EXPECT_EQ(b.store.steps(id).size(), plan.steps.size());
  EXPECT_EQ(b.store.completions, static_cast<int>(plan.steps.size()));
  EXPECT_EQ(b.store.attempts(id, interrupted), 2);  // the half-acquired point was acquired again
  expect_exact(b.store.observations(id), b.world.config());
}

TEST(Sequencer, RetriesConnectingAndHoldsWhenTheStandNeverAnswers) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  b.op.recoveries = 2;
  b.stand.refuse_connect = 10;
  const std::int64_t id = b.begin(plan);
  EXPECT_EQ(b.run(plan, id), bench::RunState::Held);
  EXPECT_EQ(b.op.problems.size(), 3u);  // the first refusal and two failed retries
  EXPECT_NE(b.op.problems[0].find("connection refused"), std::string::npos);
  EXPECT_EQ(b.store.first_incomplete_step(id), 0u);
}

TEST(Sequencer, NoiseRecordIsStoredWholeButIsNoObservation) {
  calib::Plan plan = default_plan();
  plan.steps.push_back(calib::RecordStep{model::UpAxis::PlusZ, 0.0, 2.0, 3000, "noise-z"});
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  const bench::StepRecord& r = b.store.steps(id).back();
  EXPECT_TRUE(r.noise_record);
  EXPECT_EQ(r.last_sequence - r.first_sequence + 1, 3000u);
  EXPECT_EQ(std::get<calib::StaticPoint>(r.summary).samples, 3000u);
  std::size_t in_range = 0;
  b.store.for_each_frame(id, plan.steps.size() - 1, -1, [&](const wire::probe::DataFrame& f) {
    if (f.sequence >= r.first_sequence && f.sequence <= r.last_sequence) ++in_range;
  });
  EXPECT_EQ(in_range, 3000u);
  const calib::Observations obs = b.store.observations(id);
  EXPECT_EQ(obs.points.size(), 24u);  // the record is not a point of the solvers
  expect_exact(obs, b.world.config());
}

TEST(Sequencer, StopRequestHoldsAtTheNextFrameAndKeepsItsFrames) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  std::atomic<bool> stop{false};
  auto progress = [&](const bench::Progress& p) {
    if (p.step == 3 && p.state == bench::RunState::Acquiring && p.frames >= 100) stop = true;
  };
  EXPECT_EQ(b.run(plan, id, progress, &stop), bench::RunState::Held);
  EXPECT_EQ(b.store.run(id).status, bench::RunStatus::Held);
  EXPECT_EQ(b.store.first_incomplete_step(id), 3u);
  std::size_t kept = 0;
  b.store.for_each_frame(id, 3, 0, [&](const wire::probe::DataFrame&) { ++kept; });
  EXPECT_GE(kept, 100u);
  EXPECT_FALSE(b.world.moving());
  EXPECT_TRUE(b.op.problems.empty());  // a stop is not a fault to recover from
}

}  // namespace
