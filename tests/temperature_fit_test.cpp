// The temperature model (src/model) and the fit over temperature (src/calib/temperature_fit.cpp)
// against the simulator's temperature-dependent truth (docs/model.md §Temperature model).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/temperature_fit.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "probe_attitude.hpp"
#include "temperature_runs.hpp"

namespace {

using namespace fogcal;
using namespace fogcal::units;

// ---- the model ----------------------------------------------------------------------------

// A random model and its inverse: at T the values are the reference values plus each polynomial;
// evaluated back at the reference temperature, the coefficients are the reference ones.
TEST(TemperatureModel, CoefficientsAtATemperatureAreTheReferencePlusEachPolynomial) {
  std::mt19937_64 rng(5);
  const model::CoefficientSet reference = sim::random_coefficients(rng);
  const model::TemperatureModel m = sim::random_temperature_model(rng);
  model::validate(m);
  const auto v0 = model::coefficient_values(reference);
  for (double t : {-10.0, 25.0, 47.5, 85.0}) {
    const auto v = model::coefficient_values(model::coefficients_at(reference, m, t));
    std::array<double, model::kCoefficientCount> expected = v0;
    for (const model::TemperatureTerm& term : m.terms) {
      double add = 0.0;
      for (int k = 1; k <= term.degree(); ++k) add += term.slopes[static_cast<std::size_t>(k - 1)] * std::pow(t - 25.0, k);
      expected[static_cast<std::size_t>(term.coefficient)] += add;
    }
    for (std::size_t i = 0; i < v.size(); ++i)
      EXPECT_NEAR(v[i], expected[i], 1e-9 * (1.0 + std::abs(expected[i]))) << model::coefficient_name(static_cast<int>(i)) << " at " << t;
  }
  const auto back = model::coefficient_values(model::coefficients_at(reference, m, m.reference_temperature));
  for (std::size_t i = 0; i < back.size(); ++i) EXPECT_NEAR(back[i], v0[i], 1e-9 * (1.0 + std::abs(v0[i])));
  // An empty model: the reference coefficients at any temperature.
  const auto same = model::coefficient_values(model::coefficients_at(reference, {}, 60.0));
  for (std::size_t i = 0; i < same.size(); ++i) EXPECT_EQ(same[i], v0[i]);
}

TEST(TemperatureModel, NamesAndUnitsOfTheTerms) {
  EXPECT_EQ(model::temperature_term_name(0, 1), "accel.x.bias.tc1");
  EXPECT_EQ(model::temperature_term_unit(0, 1), "ug_per_degC");
  EXPECT_EQ(model::temperature_term_unit(4, 2), "ppm_per_degC2");
  EXPECT_EQ(model::temperature_term_name(model::coefficient_blocks::kGyroScaleError.offset + 2, 3), "gyro.z.scale_error.tc3");
  EXPECT_EQ(model::temperature_term_unit(model::coefficient_blocks::kGyroBias.offset, 3), "deg_per_h_per_degC3");
  EXPECT_EQ(model::coefficient_index("gyro.y.bias"), model::coefficient_blocks::kGyroBias.offset + 1);
  EXPECT_EQ(model::coefficient_index("gyro.w.bias"), -1);
  EXPECT_EQ(model::default_temperature_dependent().size(), 12u);
}

// A term's name read back (coefficient files, verification): every coefficient at every power
// round-trips; anything else is no term (a power 0 or 4, nothing or more after ".tc", an unknown
// coefficient, a bare coefficient name).
TEST(TemperatureModel, TermNamesReadBackExactlyAndNothingElseReads) {
  for (int c = 0; c < model::kCoefficientCount; ++c)
    for (int k = 1; k <= model::kMaxTemperatureDegree; ++k) {
      const auto named = model::parse_temperature_term_name(model::temperature_term_name(c, k));
      ASSERT_TRUE(named) << model::temperature_term_name(c, k);
      EXPECT_EQ(named->coefficient, c);
      EXPECT_EQ(named->power, k);
    }
  for (const char* bad : {"accel.x.bias.tc0", "accel.x.bias.tc4", "accel.x.bias.tc", "accel.x.bias.tc12", "accel.x.bias.tc1 ",
                          "accel.w.bias.tc1", "accel.x.bias", ".tc1", "", "gyro.z.scale_error.tc-1"})
    EXPECT_FALSE(model::parse_temperature_term_name(bad)) << bad;
}

TEST(TemperatureModel, ValidateNamesWhatIsWrong) {
  auto message = [](const model::TemperatureModel& m) {
    try {
      model::validate(m);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message({25.0, {{40, {1.0}}}}).find("outside the layout"), std::string::npos);
  EXPECT_NE(message({25.0, {{0, {1.0}}, {0, {2.0}}}}).find("accel.x.bias has two polynomials"), std::string::npos);
  EXPECT_NE(message({25.0, {{3, {1.0, 2.0, 3.0, 4.0}}}}).find("accel.x.scale_error has degree 4"), std::string::npos);
  EXPECT_NE(message({25.0, {{3, {}}}}).find("degree 0"), std::string::npos);
  EXPECT_NE(message({25.0, {{3, {NAN}}}}).find("non-finite"), std::string::npos);
  EXPECT_NE(message({NAN, {}}).find("reference temperature"), std::string::npos);
  EXPECT_EQ(message({25.0, {{3, {1.0, 0.1}}}}), "");
}

// ---- the simulator ------------------------------------------------------------------------

// The world's frames follow the truth at the block temperature: at rest with the default noise
// off, the accelerometer counts of one frame are those of coefficients_at(T).
TEST(TemperatureWorld, FramesFollowTheTruthAtTheBlockTemperature) {
  sim::WorldOptions o;
  o.noise = sim::NoisePreset::None;
  o.temperature_dependent = true;
  o.tilt = 0.0;
  o.positioning_error = 0.0;
  sim::World w(sim::random_world(o));
  ASSERT_FALSE(w.config().probe.temperature_model.empty());
  for (double t : {25.0, 85.0}) {
    w.set_probe_temperature(t);
    const model::CoefficientSet c =
        model::coefficients_at(w.config().probe.coefficients, w.config().probe.temperature_model, t);
    const sim::Frame f = w.next_frame();
    EXPECT_DOUBLE_EQ(f.temperature, t);
    // At rest: counts = k0·dt + Ka·Ua·(f_b·dt); the body frame's specific force from the truth.
    const Eigen::Vector3d force = w.body_to_ned().transpose() * w.config().site.specific_force_ned() * w.sample_period();
    const Eigen::Vector3d expected = c.accel.counts(c.accel.bias * w.sample_period(), force);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(f.accel_counts[j], expected[j], 1e-6 * std::abs(expected[j]) + 1e-6);
  }
  // 60 °C changes the counts by the polynomials (tens of µg/°C: > 100 counts/s per axis at 1 g).
  w.set_probe_temperature(25.0);
  const Eigen::Vector3d at25 = w.next_frame().accel_counts;
  w.set_probe_temperature(85.0);
  const Eigen::Vector3d at85 = w.next_frame().accel_counts;
  EXPECT_GT((at85 - at25).cwiseAbs().maxCoeff(), 1.0);
}

// The in-process bench over temperatures: every point and turn carries its own mean temperature,
// which drifts within a set point at the rate asked for.
TEST(TemperatureWorld, PointsAndTurnsKeepTheirOwnTemperature) {
  sim::WorldOptions o;
  o.temperature_dependent = true;
  sim::World w(sim::random_world(o));
  const calib::Plan plan = test::short_plan(50);
  const calib::Observations obs = sim::run_plan_at_temperatures(w, plan, {{25.0, 2.0}, {65.0, -2.0}});
  ASSERT_EQ(obs.points.size(), 48u);
  ASSERT_EQ(obs.turns.size(), 12u);
  const double hours = (obs.points[23].start_time - obs.points[0].start_time) / kHour;
  EXPECT_NEAR(obs.points[23].temperature - obs.points[0].temperature, 2.0 * hours, 0.02);
  EXPECT_NEAR(obs.points[24].temperature, 65.0, 0.05);
  EXPECT_LT(obs.points[47].temperature, obs.points[24].temperature);
  for (const calib::RateTurn& t : obs.turns) EXPECT_TRUE(std::isfinite(t.temperature));
  EXPECT_NEAR(obs.turns[0].temperature, 25.0, 0.5);
  EXPECT_NEAR(obs.turns[6].temperature, 65.0, 0.5);
}

// ---- the fit ------------------------------------------------------------------------------

// Without noise, four set points with drift: the degrees chosen are the truth's, the reference
// coefficients and every polynomial term are the truth's to 1e-4 of their default-noise σ.
TEST(TemperatureFit, ExactWithoutNoiseAndTheTruthsDegrees) {
  const test::ThermalRun run = test::thermal_run(41, sim::NoisePreset::None, test::short_plan(100));
  calib::TemperatureFitOptions to;
  to.fit.noise = test::default_noise_model();
  const calib::TemperatureFitResult r = calib::fit_over_temperature(run.obs, to);
  const model::TemperatureModel& truth = run.world.probe.temperature_model;
  ASSERT_TRUE(r.joint.temperature_model);
  for (const calib::DegreeChoice& d : r.degrees) {
    int expected = 0;
    for (const model::TemperatureTerm& t : truth.terms)
      if (t.coefficient == d.coefficient) expected = t.degree();
    EXPECT_EQ(d.degree, expected) << d.name;
  }
  const auto v0 = model::engineering_values(run.world.probe.coefficients);
  for (std::size_t i = 0; i < v0.size(); ++i)
    EXPECT_LE(std::abs(r.joint.values[i].value - v0[i].value), 1e-4 * r.joint.values[i].sigma) << v0[i].name;
  const std::vector<test::TermError> errors = test::term_errors(r.joint, truth);
  EXPECT_EQ(errors.size(), 19u);  // accel bias 3 × 2 + one cubic, accel scale 3 × 2, gyro bias 3, gyro scale 3
  for (const test::TermError& e : errors) EXPECT_LE(std::abs(e.error), 1e-4 * e.sigma) << e.name;
  EXPECT_DOUBLE_EQ(r.min_temperature, run.obs.points.front().temperature);
  EXPECT_NEAR(r.max_temperature, 85.0, 0.5);
  // The per-set-point fits: four, each near the truth at its mean temperature. They cannot model
  // the drift within the set point, so their accelerometer bias is off by a part of its change over
  // the set point's range of temperatures (≈ 0.2 °C × tens of µg/°C), never by more than all of it.
  ASSERT_EQ(r.set_points.size(), 4u);
  for (const calib::SetPointFit& s : r.set_points) {
    ASSERT_TRUE(s.fit) << s.error;
    EXPECT_EQ(s.points, 24u);
    EXPECT_EQ(s.turns, 6u);
    const auto lo = model::coefficient_values(model::coefficients_at(run.world.probe.coefficients, truth, s.min_temperature));
    const auto hi = model::coefficient_values(model::coefficients_at(run.world.probe.coefficients, truth, s.max_temperature));
    const auto at = model::coefficient_values(model::coefficients_at(run.world.probe.coefficients, truth, s.temperature));
    for (std::size_t i = 0; i < 3; ++i)
      EXPECT_LE(std::abs(s.fit->values[i].value - at[i]), std::abs(hi[i] - lo[i])) << s.fit->values[i].name << " at " << s.temperature;
  }
}

// A fit without the turns' temperatures is refused with the turn named.
TEST(TemperatureFit, ATurnWithoutTemperatureIsRefused) {
  test::ThermalRun run = test::thermal_run(42, sim::NoisePreset::None, test::short_plan(20));
  run.obs.turns[2].temperature = NAN;
  calib::TemperatureFitOptions to;
  to.fit.noise = test::default_noise_model();
  try {
    calib::fit_over_temperature(run.obs, to);
    FAIL() << "expected a refusal";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rate turn 2 has no temperature"), std::string::npos) << e.what();
  }
}

// With the default noise, 8 seeds at the truth's degrees (fixed, so that the test is of the
// estimator and its covariance; the choice of degree is tested above and in the 100-seed run):
// the 19 polynomial terms of each seed, 152 in all, pooled. Taking them as n = 152 independent
// Gaussian errors (terms of different coefficients are nearly uncorrelated; the powers of one
// coefficient are correlated, which widens the spread of the pooled statistic a little but not
// its mean), n·(rms/σ)² is χ²(n): (rms/σ)² = 1 ± 4·√(2/n) = 1 ± 0.46 at 4σ, i.e. rms/σ within
// [0.73, 1.21]; the k = 2 count is binomial(152, 0.9545), mean 145.1, σ 2.6: ≥ 135 at 4σ. And no
// single term beyond 5σ (p = 5.7e-7 each). The ≥ 100-seed run is benchmarks/temperature_fit_seeds
// (docs/benchmarks.md).
TEST(TemperatureFit, PolynomialsAreHonestOverSeeds) {
  const calib::Plan plan = test::short_plan(100);
  double sq_err = 0.0;
  int covered = 0, count = 0;
  for (std::uint64_t seed = 9100; seed < 9108; ++seed) {
    const test::ThermalRun run = test::thermal_run(seed, sim::NoisePreset::Default, plan);
    calib::FullFitOptions fo;
    fo.noise = sim::noise_model_of(run.world);
    fo.temperature = test::shape_of(run.world.probe.temperature_model);
    const calib::FullFitResult fit = calib::fit_full(run.obs, fo);
    for (const test::TermError& e : test::term_errors(fit, run.world.probe.temperature_model)) {
      EXPECT_LE(std::abs(e.error), 5.0 * e.sigma) << e.name << " seed " << seed;
      sq_err += e.error * e.error / (e.sigma * e.sigma);
      covered += std::abs(e.error) <= 2.0 * e.sigma;
      ++count;
    }
  }
  ASSERT_EQ(count, 152);
  const double ratio = std::sqrt(sq_err / count);
  EXPECT_GT(ratio, 0.73);
  EXPECT_LT(ratio, 1.21);
  EXPECT_GE(covered, 135);
}

// ---- the probe ----------------------------------------------------------------------------

// The simulated probe's attitude at a block temperature, from a noiseless World at rest at 60°
// inclination, with the correction `c`: the last attitude frame after 130 s.
wire::probe::AttitudeFrame probe_attitude_at(const sim::WorldConfig& config, double degc, const wire::coeff::Correction& c) {
  sim::World w(config);
  w.move_to(sim::kInclination, 60.0 * kDeg);
  w.set_probe_temperature(degc);
  while (w.moving()) w.next_frame();
  sim::ProbeAttitude probe;
  probe.configure(c, 10);
  std::array<double, 6> remainder{};
  std::optional<wire::probe::AttitudeFrame> last;
  for (std::uint32_t k = 0; k < 1300; ++k) {
    const sim::Frame f = w.next_frame();
    wire::probe::DataFrame d;
    d.sequence = k;
    d.time_us = static_cast<std::uint64_t>(std::llround(f.time * 1e6));
    for (int i = 0; i < 6; ++i) {  // whole counts, the remainder carried, as fogcal-sim's probe
      const double total = remainder[static_cast<std::size_t>(i)] + (i < 3 ? f.gyro_counts[i] : f.accel_counts[i - 3]);
      const double whole = std::floor(total);
      remainder[static_cast<std::size_t>(i)] = total - whole;
      (i < 3 ? d.gyro[static_cast<std::size_t>(i)] : d.accel[static_cast<std::size_t>(i - 3)]) = static_cast<std::int32_t>(whole);
    }
    d.gyro_temperature_cdeg = d.accel_temperature_cdeg = static_cast<std::int16_t>(std::lround(f.temperature * 100.0));
    if (auto a = probe.add(d)) last = a;
  }
  return *last;
}

// The probe applies the file's temperature section at its own temperature channel: at 55 °C its
// inclination is that of the true coefficients at 55 °C (to the wire's rounding), where the same
// file without the section (what a 1.0 probe applies) is off by the polynomials' effect; outside
// the calibrated range (25–85 °C) its attitude frames say so.
TEST(TemperatureProbe, AppliesTheModelAtItsOwnTemperatureAndFlagsOutsideTheRange) {
  sim::WorldOptions o;
  o.seed = 77;
  o.noise = sim::NoisePreset::None;
  o.temperature_dependent = true;
  const sim::WorldConfig config = sim::random_world(o);
  const model::CoefficientSet& reference = config.probe.coefficients;
  const model::TemperatureModel& tm = config.probe.temperature_model;
  wire::coeff::Correction file = bench::correction_of(reference);
  file.temperature = bench::temperature_correction_of(reference, tm, 25.0, 85.0);
  const auto with_model = probe_attitude_at(config, 55.0, file);
  const auto truth = probe_attitude_at(config, 55.0, bench::correction_of(model::coefficients_at(reference, tm, 55.0)));
  const auto stale = probe_attitude_at(config, 55.0, bench::correction_of(reference));
  namespace st = wire::probe::attitude_status;
  EXPECT_EQ(with_model.status & st::kOutsideCalibratedTemperature, 0);
  EXPECT_LE(std::abs(with_model.inclination_udeg - truth.inclination_udeg), 1);  // 1e-6°: the wire's unit
  // 30 °C × tens of µg/°C on the bias and tens of ppm/°C on the scale: ≳ 0.01° of inclination.
  EXPECT_GT(std::abs(stale.inclination_udeg - truth.inclination_udeg), 10'000);
  EXPECT_NE(probe_attitude_at(config, 95.0, file).status & st::kOutsideCalibratedTemperature, 0);
  EXPECT_NE(probe_attitude_at(config, 20.0, file).status & st::kOutsideCalibratedTemperature, 0);
  EXPECT_EQ(probe_attitude_at(config, 95.0, bench::correction_of(reference)).status & st::kOutsideCalibratedTemperature, 0);
}

}  // namespace
