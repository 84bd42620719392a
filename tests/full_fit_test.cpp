// The full-model fit against the simulator's truth (docs/model.md §Full fit).
#include <gtest/gtest.h>

#include <cmath>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"

namespace {

using namespace fogcal;

calib::Plan default_plan() { return bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"); }

calib::Plan with_dwell(calib::Plan plan, std::size_t frames) {
  for (auto& st : plan.steps)
    if (auto* s = std::get_if<calib::StaticStep>(&st)) s->dwell_frames = frames;
  return plan;
}

// The noise model of the default preset: the weights of every fit here, and (through the fit's
// covariance) the yardstick "RMS error that --noise default gives".
// FullFit.StatisticalRmsAndCoverageOverSeeds checks that this σ is the RMS error over seeds.
calib::ProbeNoiseModel default_noise_model() {
  sim::WorldOptions o;
  o.noise = sim::NoisePreset::Default;
  return sim::noise_model_of(sim::random_world(o));
}

struct SimRun {
  sim::WorldConfig world;
  calib::Observations obs;
};

SimRun simulate(const sim::WorldOptions& options, const calib::Plan& plan) {
  sim::World w(sim::random_world(options));
  SimRun r{w.config(), sim::run_plan(w, plan)};
  return r;
}

// --noise none, the default 6′ tilt in a random direction, 10″ positioning error, a random north
// offset: the full fit recovers every coefficient, the tilt and the offset to within 1e-6 of the
// default-noise σ; the closed form is left with its floors (cos γ on the accelerometer scales,
// positioning error on the misalignments, docs/model.md §Tilt, §Positioning error).
void expect_exact(int stand_axes, std::uint64_t seed) {
  sim::WorldOptions o;
  o.seed = seed;
  o.noise = sim::NoisePreset::None;
  o.stand_axes = stand_axes;
  const SimRun run = simulate(o, default_plan());
  calib::FullFitOptions fo;
  fo.noise = default_noise_model();
  const calib::FullFitResult fit = calib::fit_full(run.obs, fo);
  const auto truth = model::engineering_values(run.world.probe.coefficients);
  const auto closed = model::engineering_values(calib::solve_closed_form(run.obs));
  int closed_floors = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const double sigma = fit.values[i].sigma;
    ASSERT_GT(sigma, 0.0) << truth[i].name;
    EXPECT_LE(std::abs(fit.values[i].value - truth[i].value), 1e-6 * sigma)
        << truth[i].name << " seed " << seed << ": " << fit.values[i].value << " vs " << truth[i].value;
    if (std::abs(closed[i].value - truth[i].value) > 1e-3 * sigma) ++closed_floors;
  }
  // The closed form: cos γ on the three accelerometer scales (−1.5 ppm ≈ 0.45 σ), positioning
  // error on the misalignments (several σ).
  for (int j = 3; j < 6; ++j)
    EXPECT_GT(std::abs(closed[static_cast<std::size_t>(j)].value - truth[static_cast<std::size_t>(j)].value),
              0.1 * fit.values[static_cast<std::size_t>(j)].sigma)
        << truth[static_cast<std::size_t>(j)].name;
  EXPECT_GE(closed_floors, 15) << "the closed form should keep its floors on this stand";

  const sim::StandTruth& st = run.world.stand;
  EXPECT_LE(std::abs(fit.stand.tilt - st.tilt), 1e-6 * fit.stand.tilt_sigma);
  EXPECT_LE(std::abs(model::wrap_pi(fit.stand.tilt_direction - st.tilt_direction)), 1e-6 * fit.stand.tilt_direction_sigma);
  EXPECT_LE(std::abs(model::wrap_pi(fit.stand.north_offset - st.north_offset)), 1e-6 * fit.stand.north_offset_sigma);
  EXPECT_TRUE(fit.flagged().empty());
}

TEST(FullFit, ExactWithoutNoiseOnATiltedStand) {
  for (std::uint64_t seed : {11u, 12u, 13u}) expect_exact(3, seed);
}

TEST(FullFit, ExactWithoutNoiseOnASingleAxisTable) { expect_exact(1, 21); }

// 100 seeds with the default noise (dwell 10 s to keep the test short; same model). With n = 100
// independent runs and Gaussian errors, n·(rms/σ)² is χ²(n): (rms/σ)² = 1 ± 4·√(2/n) at 4σ, i.e.
// rms/σ within [0.66, 1.25]. The k = 2 interval holds the truth with p = 0.9545; the count over
// 100 runs is binomial with σ = √(100·p·(1−p)) = 2.1, so ≥ 87 at 4σ. Each of the 33 coefficients,
// the tilt (N and E components) and the north offset must pass.
TEST(FullFit, StatisticalRmsAndCoverageOverSeeds) {
  const calib::Plan plan = with_dwell(default_plan(), 100);
  constexpr int kRuns = 100;
  constexpr std::size_t kValues = 33 + 3;
  std::vector<double> sq_err(kValues, 0.0), sq_pred(kValues, 0.0);
  std::vector<int> covered(kValues, 0);
  for (int k = 0; k < kRuns; ++k) {
    sim::WorldOptions o;
    o.seed = 7000 + static_cast<std::uint64_t>(k);
    const SimRun run = simulate(o, plan);
    calib::FullFitOptions fo;
    fo.noise = sim::noise_model_of(run.world);
    const calib::FullFitResult fit = calib::fit_full(run.obs, fo);
    const auto truth = model::engineering_values(run.world.probe.coefficients);
    std::vector<double> err(kValues), sig(kValues);
    for (std::size_t i = 0; i < 33; ++i) {
      err[i] = fit.values[i].value - truth[i].value;
      sig[i] = fit.values[i].sigma;
    }
    const double psi = run.world.stand.tilt_direction, tilt_angle = run.world.stand.tilt;
    err[33] = fit.stand.tilt_north - tilt_angle * -std::sin(psi);
    err[34] = fit.stand.tilt_east - tilt_angle * std::cos(psi);
    err[35] = model::wrap_pi(fit.stand.north_offset - run.world.stand.north_offset);
    sig[33] = fit.stand.tilt_north_sigma;
    sig[34] = fit.stand.tilt_east_sigma;
    sig[35] = fit.stand.north_offset_sigma;
    for (std::size_t i = 0; i < kValues; ++i) {
      sq_err[i] += err[i] * err[i] / kRuns;
      sq_pred[i] += sig[i] * sig[i] / kRuns;
      covered[i] += std::abs(err[i]) <= 2.0 * sig[i];
    }
  }
  auto names = model::engineering_values(model::CoefficientSet::ideal());
  std::vector<std::string> labels;
  for (const auto& n : names) labels.push_back(n.name);
  labels.insert(labels.end(), {"stand.tilt_north", "stand.tilt_east", "stand.north_offset"});
  for (std::size_t i = 0; i < kValues; ++i) {
    const double ratio = std::sqrt(sq_err[i] / sq_pred[i]);
    EXPECT_GT(ratio, 0.66) << labels[i];
    EXPECT_LT(ratio, 1.25) << labels[i];
    EXPECT_GE(covered[i], 87) << labels[i];
  }
}

// A point fed from the wrong position (its count rates replaced by those of a point with another
// axis up) is flagged, and no other.
TEST(FullFit, CorruptedPointIsFlaggedAndNoOther) {
  sim::WorldOptions o;
  o.seed = 31;
  SimRun run = simulate(o, default_plan());
  calib::FullFitOptions fo;
  fo.noise = sim::noise_model_of(run.world);
  {
    const calib::FullFitResult clean = calib::fit_full(run.obs, fo);
    EXPECT_TRUE(clean.flagged().empty());
  }
  for (std::size_t bad : {std::size_t{5}, std::size_t{17}}) {
    calib::Observations obs = run.obs;
    const std::size_t source = (bad + 8) % obs.points.size();  // two positions further on in the plan
    ASSERT_NE(obs.points[source].up, obs.points[bad].up);
    obs.points[bad].accel_rate = obs.points[source].accel_rate;
    obs.points[bad].gyro_rate = obs.points[source].gyro_rate;
    const calib::FullFitResult fit = calib::fit_full(obs, fo);
    const auto flagged = fit.flagged();
    ASSERT_EQ(flagged.size(), 1u) << "corrupted point " << bad;
    EXPECT_EQ(fit.diagnostics[flagged[0]].kind, calib::ObservationDiagnostic::Kind::StaticPoint);
    EXPECT_EQ(fit.diagnostics[flagged[0]].index, bad);
  }
  // A subtler error: the point taken at the wrong heading (90° off): the earth rate and the tilt
  // are seen in the wrong direction.
  {
    calib::Observations obs = run.obs;
    obs.points[9].encoder.azimuth += 0.5 * units::kPi;
    const auto flagged = calib::fit_full(obs, fo).flagged();
    ASSERT_EQ(flagged.size(), 1u);
    EXPECT_EQ(flagged[0], 9u);
  }
}

// One heading per position (each taken twice) and no turns: per gyro six distinct observations for bias, three g-sensitivities,
// scale and two axis components — the fit must refuse and name gyro parameters, not accelerometer ones.
TEST(FullFit, RankDeficientPlanNamesTheUnobservableParameters) {
  calib::Plan plan;
  plan.name = "one-heading";
  for (model::UpAxis up : {model::UpAxis::PlusX, model::UpAxis::PlusY, model::UpAxis::PlusZ, model::UpAxis::MinusX,
                           model::UpAxis::MinusY, model::UpAxis::MinusZ})
    for (int repeat = 0; repeat < 2; ++repeat) plan.steps.push_back(calib::StaticStep{up, 0.0, 1.0, 100});
  sim::WorldOptions o;
  o.seed = 41;
  const SimRun run = simulate(o, plan);
  calib::FullFitOptions fo;
  fo.noise = sim::noise_model_of(run.world);
  try {
    calib::fit_full(run.obs, fo);
    FAIL() << "a rank-deficient plan was fitted";
  } catch (const calib::UnobservableError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("cannot determine"), std::string::npos) << what;
    ASSERT_FALSE(e.parameters().empty());
    for (const std::string& p : e.parameters()) EXPECT_EQ(p.rfind("accel.", 0), std::string::npos) << what;
    bool gyro = false;
    for (const std::string& p : e.parameters()) gyro = gyro || p.rfind("gyro.", 0) == 0;
    EXPECT_TRUE(gyro) << what;
  }
}

// The parameter vector's layout (calib::fit_blocks): the coefficient blocks, then the stand's,
// then the drift, tiling the vector; its names are engineering_values()' and the stand's, and the
// ones an UnobservableError gives.
TEST(FullFit, ParameterBlocksTileTheVectorAndNameTheParameters) {
  const auto coefficients = model::engineering_values(model::CoefficientSet::ideal());
  for (const bool drift : {false, true}) {
    const std::vector<model::ParameterBlock> blocks = calib::fit_parameter_blocks(drift);
    int next = 0;
    for (const model::ParameterBlock& b : blocks) {
      EXPECT_EQ(b.offset, next) << b.prefix << "." << b.quantity;
      next = b.end();
    }
    EXPECT_EQ(next, drift ? 39 : 36);
    const std::vector<std::string> names = model::element_names(blocks);
    ASSERT_EQ(names.size(), static_cast<std::size_t>(next));
    for (std::size_t i = 0; i < coefficients.size(); ++i) EXPECT_EQ(names[i], coefficients[i].name);
    EXPECT_EQ(names[33], "stand.north_offset");
    EXPECT_EQ(names[34], "stand.tilt_north");
    EXPECT_EQ(names[35], "stand.tilt_east");
    if (drift) {
      EXPECT_EQ(names[37], "gyro.y.bias_drift");
    }
  }
  // Three static points (18 observations) for 36 parameters: every parameter is named.
  calib::Plan plan;
  for (model::UpAxis up : {model::UpAxis::PlusX, model::UpAxis::PlusY, model::UpAxis::PlusZ})
    plan.steps.push_back(calib::StaticStep{up, 0.0, 1.0, 100});
  sim::WorldOptions o;
  o.seed = 43;
  const SimRun run = simulate(o, plan);
  try {
    calib::fit_full(run.obs, {});
    FAIL() << "18 observations fitted 36 parameters";
  } catch (const calib::UnobservableError& e) {
    EXPECT_EQ(e.parameters(), model::element_names(calib::fit_parameter_blocks(false))) << e.what();
  }
}

// Without a noise model the weights are the sample spreads, blind to the correlated bias
// instability: χ²/ν comes out above 1 and the covariance is scaled by it.
TEST(FullFit, SpreadWeightsReportChi2AndScaleTheCovariance) {
  sim::WorldOptions o;
  o.seed = 51;
  const SimRun run = simulate(o, default_plan());
  const calib::FullFitResult fit = calib::fit_full(run.obs, {});
  EXPECT_FALSE(fit.noise_model_weights);
  EXPECT_GT(fit.chi2_per_dof, 1.0);
  EXPECT_DOUBLE_EQ(fit.covariance_scale, fit.chi2_per_dof);
  EXPECT_EQ(fit.dof, 6 * 30 - 36);
  for (const auto& v : fit.values) EXPECT_GT(v.sigma, 0.0) << v.name;
}

TEST(FullFit, BadInputIsNamed) {
  calib::Observations obs;
  EXPECT_THROW(calib::fit_full(obs, {}), std::invalid_argument);
  sim::WorldOptions o;
  o.seed = 61;
  SimRun run = simulate(o, default_plan());
  run.obs.turns[2].peak_rate = 0.0;
  try {
    calib::fit_full(run.obs, {});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rate turn 2"), std::string::npos) << e.what();
  }
}

}  // namespace

namespace {

using namespace fogcal;

// The bias drift option: estimated, it is consistent with none (the truth has none: rate random
// walk only), it can only widen the σ of the coefficients, and it leaves them within 4σ of the truth.
TEST(FullFitOptions, DriftLeavesACleanFitAlone) {
  sim::WorldOptions o;
  o.seed = 71;
  sim::World w(sim::random_world(o));
  const calib::Observations obs = sim::run_plan(w, bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"));
  calib::FullFitOptions plain;
  plain.noise = sim::noise_model_of(w.config());
  const calib::FullFitResult a = calib::fit_full(obs, plain);
  calib::FullFitOptions drift = plain;
  drift.bias_drift = true;
  const calib::FullFitResult c = calib::fit_full(obs, drift);
  ASSERT_TRUE(c.bias_drift.has_value());
  for (int j = 0; j < 3; ++j) EXPECT_LT(std::abs((*c.bias_drift)[j]), 4.0 * (*c.bias_drift_sigma)[j]);
  const auto truth = model::engineering_values(w.config().probe.coefficients);
  for (std::size_t i = 0; i < a.values.size(); ++i) {
    EXPECT_GE(c.values[i].sigma, a.values[i].sigma * (1.0 - 1e-9)) << c.values[i].name;
    EXPECT_LT(std::abs(c.values[i].value - truth[i].value), 4.0 * c.values[i].sigma) << c.values[i].name;
  }
}

}  // namespace
