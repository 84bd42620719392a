// The sequencer against an in-process World (tests/world_bench.hpp): the full plan, hand flips
// with a wrong flip, re-acquisition after lost frames, recovery from a stand fault, hold on an
// e-stop, and resume after the run was stopped mid-point. Estimates are compared with the World's
// truth; tolerances are 1e-6 of the noise model's predicted error (noise-free worlds).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/bench/wiring_check.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "points_at_rest.hpp"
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
    bench::SequencerOptions o = doubles::in_process_options(world);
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

// Every observation keeps the probe's own mean block temperature over its window, a turn's as a
// static point's (the fit over temperature evaluates its polynomials there, docs/model.md
// §Temperature model). Noise-free channel: the mean is the block's, to the channel's 0.01 °C.
TEST(Sequencer, EveryPointAndTurnKeepsItsMeanTemperature) {
  const calib::Plan plan = default_plan();
  sim::WorldOptions o = noise_free(3);
  Bench b(o);
  b.world.set_probe_temperature(47.3);
  const std::int64_t id = b.begin(plan);
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  const calib::Observations obs = b.store.observations(id);
  ASSERT_EQ(obs.turns.size(), 6u);
  for (const calib::StaticPoint& p : obs.points) EXPECT_NEAR(p.temperature, 47.3, 0.006);
  for (const calib::RateTurn& t : obs.turns) EXPECT_NEAR(t.temperature, 47.3, 0.006) << model::to_string(t.up);
}

TEST(Sequencer, SingleAxisWrongFlipsAreCaughtAndNoPointIsInTheWrongPosition) {
  const calib::Plan plan = default_plan();
  Bench b(noise_free(1));
  b.op.wrong_flips = 2;
  const std::int64_t id = b.begin(plan);
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  EXPECT_EQ(b.op.flips, 6 + 2);  // six positions, two of them flipped wrongly first
  // The operator is told which position of how many, and what to do.
  ASSERT_GE(b.op.instructions.size(), 3u);
  EXPECT_EQ(b.op.instructions[0].rfind("position 1 of 6 (+X up): mount the fixture with the probe's +X axis up (the accelerometers now see", 0), 0u)
      << b.op.instructions[0];
  EXPECT_TRUE(std::any_of(b.op.instructions.begin(), b.op.instructions.end(), [](const std::string& i) {
    return i.rfind("position 2 of 6 (+Y up): mount the fixture with the probe's +Y axis up", 0) == 0;
  }));
  EXPECT_EQ(std::count_if(b.store.events.begin(), b.store.events.end(),
                          [](const std::string& e) { return e.rfind("wrong flip", 0) == 0; }),
            2);
  const calib::Observations obs = b.store.observations(id);
  const double g_counts = b.world.config().site.gravity() * model::NominalScales::kSimulatedAccel;
  for (const calib::StaticPoint& p : obs.points) {
    const int k = model::axis_index(p.up);
    EXPECT_NEAR(p.accel_rate[k] / g_counts, model::axis_sign(p.up), 0.01) << model::to_string(p.up);
  }
  expect_exact(obs, b.world.config());
}

TEST(Sequencer, TheEtaCountsTheHandFlipsStillToCome) {
  // In-process the machine's part of the ETA is milliseconds; on a single-axis table each of the
  // six flips still to come counts 30 s until the operator's own pace is known.
  const calib::Plan plan = default_plan();
  for (int axes : {1, 3}) {
    Bench b(noise_free(axes));
    const std::int64_t id = b.begin(plan);
    std::optional<double> first_eta;
    ASSERT_EQ(b.run(plan, id, [&](const bench::Progress& p) {
                if (!first_eta && p.eta_s > 0.0) first_eta = p.eta_s;
              }),
              bench::RunState::Complete);
    ASSERT_TRUE(first_eta) << axes << " axes";
    if (axes == 1) EXPECT_GE(*first_eta, 6 * 30.0 - 1e-9);
    else EXPECT_LT(*first_eta, 30.0);
  }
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
  EXPECT_NE(b.op.problems[0].find("faulted (code 16, drive fault)"), std::string::npos) << b.op.problems[0];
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
  const bench::StepRecord r = b.store.steps(id).back();  // a copy: steps() returns a temporary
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

// ---- time: which frames belong to a step (docs/sequencer.md §Time) ----------------------------

/// Whether any event contains `text`.
bool logged(const MemoryStore& store, const std::string& text) {
  return std::any_of(store.events.begin(), store.events.end(), [&](const std::string& e) { return e.find(text) != std::string::npos; });
}

/// A clean run: every step acquired once, every point at rest, the result exact.
void expect_each_step_once_at_rest_and_exact(const Bench& b, const calib::Plan& plan, std::int64_t id) {
  for (std::size_t s = 0; s < plan.steps.size(); ++s) EXPECT_EQ(b.store.attempts(id, s), 1) << "step " << s + 1;
  test::expect_points_at_rest(b.store, id, 0.1);
  expect_exact(b.store.observations(id), b.world.config());
}

TEST(SequencerTime, StaleFramesOfAMoveNeverEnterAPointWhateverTheBacklog) {
  // Right after every move command the reader stops for 40 s of probe time (fogcal SIGSTOPped,
  // or starved on a loaded machine): the frames of the move wait in the link and arrive after the
  // stand has already said it is in position. Counted by frames, they would be the orientation
  // check, the settle and the first 400 frames of the point.
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  bench::RunState state = bench::RunState::Idle;
  double hold_until = -1.0;
  int holds = 0;
  b.stand.on_move = [&](int) {
    if (state != bench::RunState::Moving) return;  // not the turns' own motion
    hold_until = b.world.time() + 40.0;
    ++holds;
  };
  b.probe.deliver_at = [&](std::uint64_t, double made) { return made < hold_until ? hold_until : made; };
  ASSERT_EQ(b.run(plan, id, [&](const bench::Progress& p) { state = p.state; }), bench::RunState::Complete);
  EXPECT_GE(holds, 24);
  expect_each_step_once_at_rest_and_exact(b, plan, id);
}

TEST(SequencerTime, ABurstyLinkIsFollowed) {
  // A USB adapter that hands the frames over seven at a time.
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  b.probe.deliver_at = [](std::uint64_t n, double made) { return made + static_cast<double>(6 - (n - 1) % 7) * 0.1; };
  ASSERT_EQ(b.run(plan, id), bench::RunState::Complete);
  expect_each_step_once_at_rest_and_exact(b, plan, id);
}

TEST(SequencerTime, TheStandMovingAndComingBackDuringADwellIsSeen) {
  // Encoders equal before and after, but the stand moved in between: the polls during the
  // window see it (before, only the two ends were compared).
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  int nudged = 0;
  auto progress = [&](const bench::Progress& p) {
    if (p.step != 7 || p.state != bench::RunState::Acquiring) return;
    if (nudged == 0 && p.frames >= 200) {
      b.world.move_by(sim::kAzimuth, 60.0 * units::kArcsec, 0.01, 0.01);
      nudged = 1;
    } else if (nudged == 1 && p.frames >= 300) {
      b.world.move_by(sim::kAzimuth, -60.0 * units::kArcsec, 0.01, 0.01);
      nudged = 2;
    }
  };
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Complete);
  ASSERT_EQ(nudged, 2);
  EXPECT_EQ(b.store.attempts(id, 7), 2);
  EXPECT_TRUE(logged(b.store, "step 8 attempt 1 not kept: the stand reported axis 0 moving")) << "events";
  expect_exact(b.store.observations(id), b.world.config());
}

struct AbsurdFrame {
  const char* name;
  std::function<void(wire::probe::DataFrame&, doubles::WorldProbe&)> make;
  const char* reason;  // in the event that gives the attempt up; empty: the frame is believed
};

class SequencerAbsurdFrames : public ::testing::TestWithParam<AbsurdFrame> {};

TEST_P(SequencerAbsurdFrames, AreNotKeptAndAreNamed) {
  // One CRC-valid frame of nonsense in the dwell of step 3: that attempt is given up with the
  // frame and the reason named, the step acquired again, and the run's result exact.
  const calib::Plan plan = default_plan();
  Bench b(noise_free(3));
  const std::int64_t id = b.begin(plan);
  std::uint64_t target = 0;
  auto progress = [&](const bench::Progress& p) {
    if (target == 0 && p.step == 2 && p.state == bench::RunState::Acquiring && p.frames >= 100) target = b.probe.frames_made + 1;
  };
  std::uint32_t sequence = 0;
  b.probe.mangle = [&](std::uint64_t n, wire::probe::DataFrame& d) {
    if (n != target) return;
    GetParam().make(d, b.probe);
    sequence = d.sequence;
  };
  ASSERT_EQ(b.run(plan, id, progress), bench::RunState::Complete);
  ASSERT_NE(target, 0u);
  const std::string reason = GetParam().reason;
  if (reason.empty()) {
    EXPECT_EQ(b.store.attempts(id, 2), 1);
  } else {
    EXPECT_EQ(b.store.attempts(id, 2), 2);
    EXPECT_TRUE(logged(b.store, "step 3 attempt 1 not kept: frame " + std::to_string(sequence) + ": " + reason))
        << [&] { std::string all; for (const auto& e : b.store.events) if (e.find("not kept") != std::string::npos) all += e + "\n"; return all; }();
  }
  EXPECT_FALSE(logged(b.store, "4294967295"));  // a repeated frame is not 2³² − 1 frames missing
  EXPECT_FALSE(logged(b.store, "8589934590"));
  for (const bench::StepRecord& r : b.store.steps(id)) EXPECT_EQ(r.frames_missing, 0u) << "step " << r.index + 1;
  expect_exact(b.store.observations(id), b.world.config());
}

using Frame = wire::probe::DataFrame;
INSTANTIATE_TEST_SUITE_P(
    Kinds, SequencerAbsurdFrames,
    ::testing::Values(
        AbsurdFrame{"GyroOverRange", [](Frame& d, auto&) { d.status |= wire::probe::data_status::kGyroOverrange; }, "gyro over-range (status 0x0001)"},
        AbsurdFrame{"AccelOverRange", [](Frame& d, auto&) { d.status |= wire::probe::data_status::kAccelOverrange; },
                    "accelerometer over-range (status 0x0002)"},
        AbsurdFrame{"ReservedStatusBit", [](Frame& d, auto&) { d.status |= 0x0100; }, "unknown status bits 0x0100"},
        AbsurdFrame{"CoefficientsInvalidIsNoReason", [](Frame& d, auto&) { d.status |= wire::probe::data_status::kCoefficientsInvalid; }, ""},
        AbsurdFrame{"GyroCountsAtTheI32Limit", [](Frame& d, auto&) { d.gyro[1] = 2147483647; }, "gyro y counts 2147483647 beyond what the probe type can measure"},
        AbsurdFrame{"AccelCountsAtTheI32Limit", [](Frame& d, auto&) { d.accel[0] = -2147483647 - 1; },
                    "accelerometer x counts -2147483648 beyond what the probe type can measure"},
        AbsurdFrame{"ProbeTimeZero", [](Frame& d, auto&) { d.time_us = 0; }, "probe time 0"},
        AbsurdFrame{"ProbeTimeBack", [](Frame& d, auto&) { d.time_us -= 1'000'000; }, "probe time went back"},
        AbsurdFrame{"ProbeTimeJump", [](Frame& d, auto&) { d.time_us += 300'000; }, "probe time advanced 400000 µs over 1 period"},
        AbsurdFrame{"Repeated", [](Frame& d, doubles::WorldProbe& p) { p.repeat.insert(d.sequence); }, "sequence repeated"},
        AbsurdFrame{"SequenceBack", [](Frame& d, auto&) { d.sequence -= 5; }, "sequence went back"}),
    [](const ::testing::TestParamInfo<AbsurdFrame>& i) { return std::string(i.param.name); });

// ---- the wiring checks (docs/sequencer.md §Wiring) on a default-noise World's observations ----

namespace wiring {

using namespace fogcal;

struct Position {
  calib::RateTurn turn;                   // the first +360° turn of the plan, +X up
  std::vector<calib::StaticPoint> points;  // the four headings of +X up before it
};

Position first_position(std::uint64_t seed) {
  sim::WorldOptions o;
  o.seed = seed;
  o.noise = sim::NoisePreset::Default;
  sim::World world(sim::random_world(o));
  const calib::Observations obs = sim::run_plan(world, default_plan());
  Position p;
  p.turn = obs.turns.front();
  for (const calib::StaticPoint& s : obs.points)
    if (s.up == p.turn.up) p.points.push_back(s);
  return p;
}

/// As a stand reports it whose azimuth turns the other way than its position says.
Position azimuth_reversed(Position p) {
  p.turn.angle = -p.turn.angle;
  for (calib::StaticPoint& s : p.points) s.encoder.azimuth = -s.encoder.azimuth;
  return p;
}

/// As a probe reports it whose gyro channel `axis` has the opposite sign.
Position gyro_reversed(Position p, int axis) {
  p.turn.gyro_counts[axis] = -p.turn.gyro_counts[axis];
  for (calib::StaticPoint& s : p.points) s.gyro_rate[axis] = -s.gyro_rate[axis];
  return p;
}

std::string check(const Position& p) {
  return bench::check_turn_wiring(p.turn, model::ProbeType{}, p.points, 0.1).value_or("");
}

TEST(Wiring, ACorrectBenchPassesOverSeeds) {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const Position p = first_position(seed);
    ASSERT_EQ(p.points.size(), 4u);
    ASSERT_EQ(p.turn.up, model::UpAxis::PlusX);
    EXPECT_EQ(check(p), "") << "seed " << seed;
    EXPECT_EQ(bench::earth_rate_sense(p.points, p.turn.up), 1) << "seed " << seed;
  }
}

TEST(Wiring, AReversedAzimuthIsTheStandsByTheEarthRate) {
  const Position p = azimuth_reversed(first_position(3));
  EXPECT_EQ(bench::earth_rate_sense(p.points, p.turn.up), -1);
  EXPECT_EQ(check(p).rfind("the turn with +X up: azimuth axis (stand axis 0) reversed: the stand reported a turn of ", 0), 0u)
      << check(p);
}

TEST(Wiring, AReversedUpGyroIsTheProbesByTheEarthRate) {
  const Position p = gyro_reversed(first_position(3), 0);
  EXPECT_EQ(check(p).rfind("the turn with +X up: probe gyro x reversed: ", 0), 0u) << check(p);
}

TEST(Wiring, AReversedHorizontalGyroTurnsTheEarthRateAlone) {
  const Position p = gyro_reversed(first_position(3), 1);
  EXPECT_NE(check(p).find("the earth rate across this position's headings turns against the stand's azimuth"), std::string::npos)
      << check(p);
}

TEST(Wiring, WithoutTheHeadingsEitherCauseIsNamed) {
  Position p = azimuth_reversed(first_position(3));
  p.points.clear();
  EXPECT_NE(check(p).find("azimuth axis (stand axis 0) or probe gyro x reversed"), std::string::npos) << check(p);
}

TEST(Wiring, ATurnOnAnotherChannelOrScaleIsNamed) {
  Position p = first_position(3);
  std::swap(p.turn.gyro_counts[0], p.turn.gyro_counts[2]);
  EXPECT_NE(check(p).find("the probe's gyro z saw"), std::string::npos) << check(p);
  p = first_position(3);
  p.turn.gyro_counts *= 1.25;  // a probe of another gyro scale than the declared one
  EXPECT_NE(check(p).find("the probe's gyro scale is not the probe type's nominal"), std::string::npos) << check(p);
}

TEST(Wiring, EncoderCountsAgainstThePosition) {
  EXPECT_FALSE(bench::check_encoder_direction(0, 90.0 * units::kDeg, 90.0 * units::kDeg));
  EXPECT_FALSE(bench::check_encoder_direction(0, 0.5 * units::kDeg, -0.5 * units::kDeg));  // too small to judge
  EXPECT_EQ(bench::check_encoder_direction(2, 90.0 * units::kDeg, -90.0 * units::kDeg).value_or("").rfind(
                "stand axis 2: its raw encoder counts went -90.0 deg while its position went +90.0 deg", 0),
            0u);
}

}  // namespace wiring
