// The stand-time model, plan designs and their files, the plan search, and the predicted σ of a
// plan (docs/plan-design.md). The agreement of the stand-time model with a run on fogcal-sim is
// tests/plan_e2e_test.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <variant>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/plan_writer.hpp"
#include "fogcal/bench/stand_time_model.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/plan_design.hpp"
#include "fogcal/calib/stand_time.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/sim/plan_prediction.hpp"

namespace {

using namespace fogcal;
using units::kDeg;

calib::StandTimeModel three_axis() {
  calib::StandTimeModel m;
  m.axes = 3;
  m.axis.fill({20.0 * kDeg, 20.0 * kDeg});
  m.in_position_settle = 0.2;
  m.reply_latency = 0.05;
  m.sample_period = 0.1;
  return m;
}

TEST(StandTime, ProfileDurationOfTriangleAndTrapezoid) {
  // 10° at 20°/s and 20°/s² never reaches the rate: 2·√(10/20) s; 90°: 2·1 s ramps + 70°/20 °/s.
  EXPECT_NEAR(calib::profile_duration(10.0 * kDeg, 20.0 * kDeg, 20.0 * kDeg), 2.0 * std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(calib::profile_duration(-90.0 * kDeg, 20.0 * kDeg, 20.0 * kDeg), 5.5, 1e-12);
}

TEST(StandTime, OneStaticPointAsTheSequencerMakesIt) {
  calib::Plan plan;
  plan.steps.push_back(calib::StaticStep{model::UpAxis::PlusZ, 90.0 * kDeg, 2.0, 100});
  const calib::StandTime t = calib::predict_stand_time(plan, three_axis());
  // +Z up from home: the inclination 180° (2 + 160/20 = 10 s) and the azimuth 90° (5.5 s) together,
  // then the stand's settle and the poll's latency.
  EXPECT_NEAR(t.moves, 10.0 + 0.2 + 0.05, 1e-9);
  // The settle from one period after the reply, and half a period to the next frame's start; the
  // check (one period, then 10 frames: 1.15 s) ends within it.
  EXPECT_NEAR(t.settles, 2.0 + 0.15, 1e-9);
  EXPECT_DOUBLE_EQ(t.checks, 0.0);
  EXPECT_NEAR(t.dwells, 10.0, 1e-9);
  EXPECT_NEAR(t.total(), 22.4, 1e-9);
}

TEST(StandTime, TurnWindowIsTheSequencers) {
  calib::Plan plan;
  plan.steps.push_back(calib::StaticStep{model::UpAxis::MinusZ, 0.0, 0.0, 10});
  plan.steps.push_back(calib::TurnStep{model::UpAxis::MinusZ, 2.0 * units::kPi, 10.0 * kDeg, 10.0 * kDeg, 2.0, 10});
  const calib::StandTime t = calib::predict_stand_time(plan, three_axis());
  // ceil(37 s / 0.1 s) + 2·10 margins + 1 + ceil(2 s slack / 0.1 s) = 411 frames (the window the
  // sequencer stored for this turn in a run on fogcal-sim).
  EXPECT_NEAR(t.turns, 41.1, 1e-9);
  EXPECT_DOUBLE_EQ(t.moves, 0.0);  // -Z up is home; no move before the point or the turn
}

TEST(StandTime, ASingleAxisTableCountsAFlipPerFace) {
  calib::StandTimeModel m = three_axis();
  m.axes = 1;
  m.flip = 60.0;
  calib::Plan plan;
  for (auto up : {model::UpAxis::PlusX, model::UpAxis::PlusX, model::UpAxis::MinusX})
    plan.steps.push_back(calib::StaticStep{up, 0.0, 2.0, 100});
  const calib::StandTime t = calib::predict_stand_time(plan, m);
  EXPECT_EQ(t.flip_count, 2u);
  EXPECT_DOUBLE_EQ(t.flips, 120.0);
  EXPECT_DOUBLE_EQ(t.moves, 0.0);
}

TEST(StandTime, TheBenchFileGivesTheModelOrSaysWhichKeyIsMissing) {
  const bench::BenchFile b = bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim.toml");
  const calib::Plan plan = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  const calib::StandTimeModel m = bench::stand_time_model(b, plan);
  EXPECT_NEAR(m.axis[1].rate, 20.0 * kDeg, 1e-12);
  EXPECT_DOUBLE_EQ(m.in_position_settle, 0.2);
  EXPECT_NEAR(m.reply_latency, 0.5 * 0.005 * 20.0, 1e-12);  // half a 5 ms poll, at the simulator's ×20
  bench::BenchFile no_profile = b;
  no_profile.turntable.motion[2].reset();
  try {
    bench::stand_time_model(no_profile, plan);
    FAIL() << "a bench without the toolface's profile gave a model";
  } catch (const bench::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("turntable.toolface"), std::string::npos) << e.what();
  }
  const bench::BenchFile single = bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim-single-axis.toml");
  EXPECT_DOUBLE_EQ(bench::stand_time_model(single, plan).flip, 60.0);
}

TEST(StandTime, BenchFileRefusesHalfAProfile) {
  const std::string text = R"(
[bench]
name = "b"
[site]
latitude_deg = 30.0
height_m = 0.0
[turntable]
uri = "tcp://127.0.0.1:1502"
[turntable.azimuth]
rate_deg_per_s = 20.0
[probe]
uri = "tcp://127.0.0.1:4001"
)";
  try {
    bench::parse_bench(text, "b.toml");
    FAIL();
  } catch (const bench::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("b.toml:9: turntable.azimuth: give both"), std::string::npos) << e.what();
  }
}

TEST(PlanDesign, ThePaperPlanIsADesignAndItsFileReadsBackAsTheSameSteps) {
  const calib::Plan paper = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  const std::optional<calib::PlanDesign> d = calib::design_of(paper);
  ASSERT_TRUE(d);
  ASSERT_EQ(d->positions.size(), 6u);
  auto same_steps = [](const calib::Plan& a, const calib::Plan& b) {
    ASSERT_EQ(a.steps.size(), b.steps.size());
    for (std::size_t i = 0; i < a.steps.size(); ++i) {
      ASSERT_EQ(a.steps[i].index(), b.steps[i].index()) << "step " << i;
      if (const auto* s = std::get_if<calib::StaticStep>(&a.steps[i])) {
        const auto& t = std::get<calib::StaticStep>(b.steps[i]);
        EXPECT_EQ(s->up, t.up);
        EXPECT_NEAR(s->heading, t.heading, 1e-12);
        EXPECT_EQ(s->dwell_frames, t.dwell_frames);
        EXPECT_DOUBLE_EQ(s->settle, t.settle);
      } else {
        const auto& u = std::get<calib::TurnStep>(a.steps[i]);
        const auto& v = std::get<calib::TurnStep>(b.steps[i]);
        EXPECT_EQ(u.up, v.up);
        EXPECT_DOUBLE_EQ(u.angle, v.angle);
        EXPECT_NEAR(u.rate, v.rate, 1e-12);
        EXPECT_NEAR(u.accel, v.accel, 1e-12);
        EXPECT_EQ(u.margin_frames, v.margin_frames);
      }
    }
  };
  same_steps(calib::to_plan(*d), paper);
  // Another design, with a dwell per point and odd headings, through the file and back.
  calib::PlanDesign odd = *d;
  odd.positions[1].dwell_frames = 123;
  odd.positions[2].headings = {12.345 * kDeg, -200.0 * kDeg};
  odd.turns.rate = 17.5 * kDeg;
  same_steps(bench::parse_plan(bench::plan_toml(odd, {"a comment"}), "odd.toml"), calib::to_plan(odd));
}

TEST(PlanDesign, PlansWithRecordsOrStationsAreNoDesign) {
  EXPECT_FALSE(calib::design_of(bench::load_plan(FOGCAL_SOURCE_DIR "/plans/verify-grid.toml")));
  calib::Plan lone_turn;
  lone_turn.steps.push_back(calib::TurnStep{model::UpAxis::PlusZ, 2.0 * units::kPi, 0.1, 0.1, 0.0, 10});
  EXPECT_FALSE(calib::design_of(lone_turn));
}

/// A search from `start` that must do at least as well as it: the start's σ as the target, turns
/// at the three-axis stand's 20°/s and 20°/s².
calib::PlanSearchOptions as_good_as(const calib::PlanDesign& start, const calib::DesignEvaluator& evaluate) {
  calib::PlanSearchOptions o;
  o.target_sigma = evaluate(start).sigma;
  o.turn_limit = {20.0 * kDeg, 20.0 * kDeg};
  return o;
}

// A synthetic evaluator whose optimum is known: one parameter whose σ is 1/√(total dwell), and a
// stand time of the dwell plus 10 s per point. Fewer points at the same total dwell are better.
TEST(PlanSearch, FindsFewerPointsOfTheSameTotalDwellAndNeverMissesTheTarget) {
  const std::optional<calib::PlanDesign> start =
      calib::design_of(bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"));
  ASSERT_TRUE(start);
  auto evaluate = [](const calib::PlanDesign& d) {
    double dwell = 0.0, points = 0.0;
    for (const auto& p : d.positions) {
      dwell += static_cast<double>(p.dwell_frames * p.headings.size());
      points += static_cast<double>(p.headings.size());
    }
    calib::DesignEvaluation e;
    e.sigma = {1.0 / std::sqrt(dwell)};
    e.stand_time = 0.1 * dwell + 10.0 * points;
    return e;
  };
  calib::PlanSearchOptions o = as_good_as(*start, evaluate);
  const calib::PlanSearchResult r = calib::optimise_plan(*start, evaluate, o);
  EXPECT_TRUE(r.evaluation.meets(o.target_sigma));
  std::size_t points = 0;
  for (const auto& p : r.design.positions) points += p.headings.size();
  EXPECT_EQ(points, 12u);  // two headings per face: the fewest the search tries
  EXPECT_LT(r.evaluation.stand_time, evaluate(*start).stand_time - 100.0);

  o.target_sigma[0] *= 0.5;  // the start does not meet it
  EXPECT_THROW(calib::optimise_plan(*start, evaluate, o), std::invalid_argument);
}

// A g-sensitivity-like coefficient from differences of opposite faces, under slow noise: its
// error grows with the time between a face's points and its opposite's. A model evaluator: σ² =
// 1/total dwell + (mean separation, in points, of each point from the nearest point on the
// opposite face)² / 1e6; time 0.1 s a frame + 10 s a point. Keeping each face's points together
// (the paper's order, or opposite faces adjacent) leaves a separation of 2.5 points at four
// headings; only alternating the opposite faces one heading at a time brings it to 1, which is
// what the search must find.
TEST(PlanSearch, AlternatesOppositeFacesWhenTheSlowNoiseRewardsIt) {
  const std::optional<calib::PlanDesign> start =
      calib::design_of(bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"));
  ASSERT_TRUE(start);
  auto sequence = [](const calib::PlanDesign& d) {
    std::vector<model::UpAxis> ups;
    for (const auto& p : d.positions)
      for (std::size_t h = 0; h < p.headings.size(); ++h) ups.push_back(p.up);
    return ups;
  };
  auto evaluate = [&](const calib::PlanDesign& d) {
    double dwell = 0.0;
    for (const auto& p : d.positions) dwell += static_cast<double>(p.dwell_frames * p.headings.size());
    const std::vector<model::UpAxis> ups = sequence(d);
    double separation = 0.0;
    for (std::size_t i = 0; i < ups.size(); ++i) {
      double nearest = 1e9;
      for (std::size_t j = 0; j < ups.size(); ++j)
        if (model::up_vector(ups[j]).dot(model::up_vector(ups[i])) < -0.5)
          nearest = std::min(nearest, std::abs(static_cast<double>(i) - static_cast<double>(j)));
      separation += nearest / static_cast<double>(ups.size());
    }
    calib::DesignEvaluation e;
    e.sigma = {std::sqrt(1.0 / dwell + separation * separation / 1e6)};
    e.stand_time = 0.1 * dwell + 10.0 * static_cast<double>(ups.size());
    return e;
  };
  calib::PlanSearchOptions o = as_good_as(*start, evaluate);
  const calib::PlanSearchResult r = calib::optimise_plan(*start, evaluate, o);
  ASSERT_TRUE(r.evaluation.meets(o.target_sigma));
  // Every point is next to a point on the opposite face.
  const std::vector<model::UpAxis> ups = sequence(r.design);
  ASSERT_GE(ups.size(), 12u);
  for (std::size_t i = 0; i < ups.size(); ++i) {
    const Eigen::Vector3d up = model::up_vector(ups[i]);
    const bool before = i > 0 && model::up_vector(ups[i - 1]).dot(up) < -0.5;
    const bool after = i + 1 < ups.size() && model::up_vector(ups[i + 1]).dot(up) < -0.5;
    EXPECT_TRUE(before || after) << "point " << i << " (" << model::to_string(ups[i]) << ")";
  }
  EXPECT_TRUE(std::any_of(r.trail.begin(), r.trail.end(), [](const std::string& t) { return t.find("alternating") != std::string::npos; }));
}

sim::PredictionBench sim_bench() {
  const bench::BenchFile b = bench::load_bench(FOGCAL_SOURCE_DIR "/benches/sim.toml");
  sim::PredictionBench p;
  p.site = b.site;
  p.noise = *b.probe.noise;
  for (std::size_t a = 0; a < 3; ++a) p.dynamics[a] = {b.turntable.motion[a]->rate, b.turntable.motion[a]->accel};
  return p;
}

TEST(PlanPrediction, APlanThatCannotDetermineACoefficientIsRefusedWithItsName) {
  // Only ±Z up, no turns: nothing tells the gyros' scales from the earth rate's sine.
  calib::Plan plan;
  for (auto up : {model::UpAxis::PlusZ, model::UpAxis::MinusZ})
    for (double h : {0.0, 90.0, 180.0, 270.0}) plan.steps.push_back(calib::StaticStep{up, h * kDeg, 1.0, 100});
  try {
    sim::predict_plan(plan, sim_bench());
    FAIL() << "a ±Z plan was found to determine every coefficient";
  } catch (const calib::UnobservableError& e) {
    ASSERT_FALSE(e.parameters().empty());
    bool named = false;
    for (const std::string& n : e.parameters()) named |= n.find("accel.x") == 0 || n.find("gyro") == 0;
    EXPECT_TRUE(named) << e.what();
  }
}

// The predicted σ of the shipped optimised plan against the errors of noisy runs of it: the
// in-process world with the bench's default noise, seeds 1…48, the full fit weighted by the noise
// model. Bound: e/σ is N(0, 1) for each of 33 coefficients; the pooled mean square of 48 × 33
// values, were they independent, has sd √(2/1584) = 0.036. The coefficients' errors of one run
// are correlated (|ρ| up to ~0.5 for a few pairs), which at most doubles that sd; 0.75–1.30 is
// more than 3.5 such sd either side (RMS/σ 0.87–1.14). docs/benchmarks.md has 500 seeds.
TEST(PlanPrediction, TheOptimisedPlansSigmaHoldsOverSeeds) {
  const calib::Plan plan = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/optimised-sim-3-axis.toml");
  const sim::PredictionBench pb = sim_bench();
  const calib::FullFitResult predicted = sim::predict_plan(plan, pb);
  double sum = 0.0, covered = 0.0;
  const int seeds = 48;
  for (int seed = 1; seed <= seeds; ++seed) {
    sim::WorldOptions w;
    w.seed = static_cast<std::uint64_t>(seed);
    sim::World world(sim::random_world(w));
    const calib::Observations obs = sim::run_plan(world, plan);
    calib::FullFitOptions fo;
    fo.noise = sim::noise_model_of(world.config());
    const calib::FullFitResult fit = calib::fit_full(obs, fo);
    const auto truth = model::engineering_values(world.config().probe.coefficients);
    for (std::size_t i = 0; i < truth.size(); ++i) {
      const double z = (fit.values[i].value - truth[i].value) / predicted.values[i].sigma;
      sum += z * z;
      covered += std::abs(z) <= 2.0 ? 1.0 : 0.0;
    }
  }
  const double n = seeds * 33.0;
  EXPECT_GT(sum / n, 0.75);
  EXPECT_LT(sum / n, 1.30);
  // k = 2 coverage 95.45 %; binomial sd over 1584 values 0.5 %, doubled for the correlation: 3 sd.
  EXPECT_GT(covered / n, 0.925);
  EXPECT_LT(covered / n, 0.984);
}

}  // namespace
