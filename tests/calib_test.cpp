// Closed-form solver against the simulator's truth.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/verification.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"

namespace {

using namespace fogcal;

calib::Plan default_plan() { return bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml"); }

struct Solved {
  sim::WorldConfig world;
  std::vector<model::EngineeringValue> truth, estimate;
};

Solved solve(const sim::WorldOptions& options, const calib::Plan& plan) {
  sim::World w(sim::random_world(options));
  const calib::Observations obs = sim::run_plan(w, plan);
  return {w.config(), model::engineering_values(w.config().probe.coefficients),
          model::engineering_values(calib::solve_closed_form(obs))};
}

// RMS error of every coefficient over `runs` seeds with the default noise: the yardstick of the
// noise-free tests ("within 1e-6 of the RMS error that --noise default gives").
std::vector<double> default_noise_rms(const calib::Plan& plan, int runs) {
  std::vector<double> rms;
  for (int k = 0; k < runs; ++k) {
    sim::WorldOptions o;
    o.seed = 1000 + static_cast<std::uint64_t>(k);
    const Solved s = solve(o, plan);
    rms.resize(s.truth.size(), 0.0);
    for (std::size_t i = 0; i < rms.size(); ++i) rms[i] += std::pow(s.estimate[i].value - s.truth[i].value, 2);
  }
  for (double& v : rms) v = std::sqrt(v / runs);
  return rms;
}

class ClosedForm : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    plan_ = new calib::Plan(default_plan());
    rms_ = new std::vector<double>(default_noise_rms(*plan_, 20));
  }
  static void TearDownTestSuite() {
    delete plan_;
    delete rms_;
  }
  static calib::Plan* plan_;
  static std::vector<double>* rms_;
};
calib::Plan* ClosedForm::plan_ = nullptr;
std::vector<double>* ClosedForm::rms_ = nullptr;

TEST_F(ClosedForm, ExactWithoutNoiseTiltOrPositioningError) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    sim::WorldOptions o;
    o.seed = seed;
    o.noise = sim::NoisePreset::None;
    o.tilt = 0.0;
    o.positioning_error = 0.0;
    const Solved s = solve(o, *plan_);
    for (std::size_t i = 0; i < s.truth.size(); ++i) {
      ASSERT_GT((*rms_)[i], 0.0) << s.truth[i].name;
      EXPECT_LE(std::abs(s.estimate[i].value - s.truth[i].value), 1e-6 * (*rms_)[i])
          << s.truth[i].name << " seed " << seed << " (rms with default noise " << (*rms_)[i] << ")";
    }
  }
}

// With a tilted stand (tilt γ towards azimuth ψ) and nothing else wrong, the closed form keeps
// floors that docs/model.md §Tilt derives:
//  accelerometer scale: K cos γ is estimated, error (1 + e)(cos γ − 1)·1e6 ppm (−1.523 ppm at 6′);
//  accelerometer bias in µg is k0 / K_est, error b (1/cos γ − 1);
//  gyro g-sensitivity: the heading average of the earth rate is its component along the tilted
//  table axis, s = ω_n · a_up = Ω (sin L cos γ + cos L sin γ cos(ψ − heading of the axis lean));
//  the closed form removes only Ω sin L, and gravity along the axis is g cos γ, so
//  D_est = D cos γ + (s − Ω sin L) c_ik / g.
// Everything else stays exact.
TEST_F(ClosedForm, TiltFloorsMatchTheDerivation) {
  for (std::uint64_t seed : {4u, 5u, 6u}) {
    sim::WorldOptions o;
    o.seed = seed;
    o.noise = sim::NoisePreset::None;
    o.positioning_error = 0.0;  // tilt at the 6′ default
    const Solved s = solve(o, *plan_);
    const model::CoefficientSet& c = s.world.probe.coefficients;
    const double gamma = s.world.stand.tilt, psi = s.world.stand.tilt_direction;
    ASSERT_NEAR(gamma, 6.0 * units::kArcmin, 1e-15);
    const double g = s.world.site.gravity(), lat = s.world.site.latitude;
    // Table's up axis in NED: the tilt rotation applied to (0, 0, −1).
    const Eigen::Vector3d up_n = -Eigen::Vector3d(std::sin(gamma) * std::cos(psi), std::sin(gamma) * std::sin(psi),
                                                  std::cos(gamma));
    const double s_axis = model::earth_rate_ned(lat).dot(up_n);
    model::CoefficientSet expected = c;
    expected.accel.scale *= std::cos(gamma);
    expected.accel.bias = c.accel.bias;  // k0 itself is exact; its µg value divides by the scale estimate
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k)
        expected.gyro.g_sensitivity(i, k) = c.gyro.g_sensitivity(i, k) * std::cos(gamma) +
                                            (s_axis - model::kEarthRate * std::sin(lat)) * c.gyro.axes(i, k) / g;
    const auto predicted = model::engineering_values(expected);
    for (std::size_t i = 0; i < s.truth.size(); ++i)
      EXPECT_LE(std::abs(s.estimate[i].value - predicted[i].value), 1e-6 * (*rms_)[i])
          << s.truth[i].name << " seed " << seed << ": estimate " << s.estimate[i].value << " predicted floor "
          << predicted[i].value - s.truth[i].value;
    // The cos γ floor of the paper, ~1.5 ppm at 6′.
    EXPECT_NEAR(s.estimate[3].value - s.truth[3].value, -1.523, 0.01);
  }
}

// Positioning errors (≤ e on every stop) leak into the cross-axis terms: an accelerometer's axis
// estimate from the ±k pair is off by the mean of the two poses' errors, so each misalignment
// error stays within e (docs/model.md §Positioning error). A test of the bound, not of a value.
TEST_F(ClosedForm, PositioningErrorBoundsTheAccelerometerMisalignment) {
  for (std::uint64_t seed : {7u, 8u, 9u, 10u}) {
    sim::WorldOptions o;
    o.seed = seed;
    o.noise = sim::NoisePreset::None;
    o.tilt = 0.0;
    const Solved s = solve(o, *plan_);
    const double bound_arcsec = o.positioning_error / units::kArcsec * (1.0 + 1e-3);
    for (std::size_t i = 6; i < 12; ++i)
      EXPECT_LE(std::abs(s.estimate[i].value - s.truth[i].value), bound_arcsec) << s.truth[i].name;
  }
}

TEST(ClosedFormInput, MissingPositionIsNamed) {
  calib::Plan plan = default_plan();
  std::erase_if(plan.steps, [](const calib::PlanStep& st) {
    const auto* s = std::get_if<calib::StaticStep>(&st);
    return s && s->up == model::UpAxis::MinusY;
  });
  sim::WorldOptions o;
  sim::World w(sim::random_world(o));
  const calib::Observations obs = sim::run_plan(w, plan);
  try {
    calib::solve_closed_form(obs);
    FAIL() << "no error for a missing position";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("-Y up"), std::string::npos) << e.what();
  }
}

TEST(ClosedFormInput, UnpairedTurnIsNamed) {
  calib::Plan plan = default_plan();
  bool removed = false;
  std::erase_if(plan.steps, [&](const calib::PlanStep& st) {
    const auto* t = std::get_if<calib::TurnStep>(&st);
    if (removed || !t || t->up != model::UpAxis::PlusZ || t->angle > 0) return false;
    return removed = true;
  });
  sim::World w(sim::random_world({}));
  const calib::Observations obs = sim::run_plan(w, plan);
  try {
    calib::solve_closed_form(obs);
    FAIL() << "no error for a turn without its opposite";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no pair of opposite rate turns with the Z axis vertical"), std::string::npos)
        << e.what();
  }
}

/// The message the closed form refuses `obs` with.
std::string closed_form_error(const calib::Observations& obs) {
  try {
    calib::solve_closed_form(obs);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(solved)";
}

// Eq 31's average over a position's headings cancels the horizontal earth rate only for headings
// evenly spread: three of the four, or one twice, are refused with the position named, as an
// unpaired turn is. Evenly spread headings other than the paper's four are accepted.
TEST(ClosedFormInput, HeadingsThatDoNotCancelAreRefusedNamingThePosition) {
  sim::World w(sim::random_world({}));
  const calib::Observations full = sim::run_plan(w, default_plan());
  ASSERT_EQ(closed_form_error(full), "(solved)");
  calib::Observations three = full;  // +X up without its last heading
  const auto last = std::find_if(three.points.rbegin(), three.points.rend(),
                                 [](const calib::StaticPoint& p) { return p.up == model::UpAxis::PlusX; });
  three.points.erase(std::next(last).base());
  EXPECT_EQ(closed_form_error(three).rfind("closed form: +X up has the headings ", 0), 0u) << closed_form_error(three);
  EXPECT_NE(closed_form_error(three).find("which do not cancel the horizontal earth rate"), std::string::npos);
  calib::Observations twice = full;  // -Y up with one heading repeated
  std::vector<calib::StaticPoint*> minus_y;
  for (auto& p : twice.points)
    if (p.up == model::UpAxis::MinusY) minus_y.push_back(&p);
  ASSERT_EQ(minus_y.size(), 4u);
  minus_y[3]->heading = minus_y[1]->heading + 2.0 * units::kPi;  // the same heading, a turn further
  EXPECT_EQ(closed_form_error(twice).rfind("closed form: -Y up has the heading ", 0), 0u) << closed_form_error(twice);
  EXPECT_NE(closed_form_error(twice).find("twice (points 2 and 4 of the position)"), std::string::npos) << closed_form_error(twice);
  // Three headings 120° apart cancel too.
  calib::Plan plan = default_plan();
  for (auto& st : plan.steps)
    if (auto* s = std::get_if<calib::StaticStep>(&st); s && s->up == model::UpAxis::PlusZ) s->heading = 0.0;
  std::erase_if(plan.steps, [n = 0](const calib::PlanStep& st) mutable {
    const auto* s = std::get_if<calib::StaticStep>(&st);
    return s && s->up == model::UpAxis::PlusZ && ++n > 3;
  });
  int k = 0;
  for (auto& st : plan.steps)
    if (auto* s = std::get_if<calib::StaticStep>(&st); s && s->up == model::UpAxis::PlusZ) s->heading = 2.0 * units::kPi / 3.0 * k++;
  sim::World w3(sim::random_world({}));
  EXPECT_EQ(closed_form_error(sim::run_plan(w3, plan)), "(solved)");
}

}  // namespace

namespace {

// The noise model's predicted error against the RMS error over seeds, on a perfect stand (no tilt,
// no positioning error) so that only noise is left. With n independent runs and Gaussian errors,
// n·(rms/σ)² is χ²(n): for n = 100, (rms/σ)² = 1 ± 4·√(2/n) at a 4σ level, i.e. rms/σ within
// [0.66, 1.25]. Every one of the 33 coefficients must pass; a wrong term in the covariance (a
// factor 2 in a variance, a missing correlation) breaks several.
TEST(ErrorPrediction, MatchesRmsErrorOverSeeds) {
  calib::Plan plan = default_plan();
  for (auto& st : plan.steps)
    if (auto* s = std::get_if<calib::StaticStep>(&st)) s->dwell_frames = 100;
  constexpr int kRuns = 100;
  std::vector<double> sq_err, sq_pred;
  for (int k = 0; k < kRuns; ++k) {
    sim::WorldOptions o;
    o.seed = 5000 + static_cast<std::uint64_t>(k);
    o.tilt = 0.0;
    o.positioning_error = 0.0;
    sim::World w(sim::random_world(o));
    const calib::Observations obs = sim::run_plan(w, plan);
    const auto truth = model::engineering_values(w.config().probe.coefficients);
    const auto est = model::engineering_values(calib::solve_closed_form(obs));
    const auto pred = calib::predict_errors(obs, sim::noise_model_of(w.config()), w.config().probe.coefficients,
                                            calib::solve_closed_form);
    sq_err.resize(truth.size(), 0.0);
    sq_pred.resize(truth.size(), 0.0);
    for (std::size_t i = 0; i < truth.size(); ++i) {
      sq_err[i] += std::pow(est[i].value - truth[i].value, 2) / kRuns;
      sq_pred[i] += pred[i] * pred[i] / kRuns;
    }
  }
  const auto names = model::engineering_values(model::CoefficientSet::ideal());
  for (std::size_t i = 0; i < sq_err.size(); ++i) {
    const double ratio = std::sqrt(sq_err[i] / sq_pred[i]);
    EXPECT_GT(ratio, 0.66) << names[i].name;
    EXPECT_LT(ratio, 1.25) << names[i].name;
  }
}

}  // namespace

// ------------------------------------------------------------------ verification (docs/verification.md)
namespace {

using fogcal::calib::Angle;

/// The calibration's knowledge when it is the truth: the world's coefficients, north offset and
/// tilt (components as the fit defines them: rot_vec(tilt_north, tilt_east, 0), model::stand_tilt),
/// with no covariance.
fogcal::calib::CalibrationKnowledge truth_of(const fogcal::sim::WorldConfig& w) {
  namespace fb = fogcal::calib::fit_blocks;
  fogcal::calib::CalibrationKnowledge k;
  k.nominal = w.probe.coefficients.nominal;
  const auto values = fogcal::model::engineering_values(w.probe.coefficients);
  for (std::size_t i = 0; i < values.size(); ++i) k.values[static_cast<int>(i)] = values[i].value;
  k.values[fb::kNorthOffset.offset] = w.stand.north_offset / fogcal::units::kDeg;
  k.values[fb::kTiltNorth.offset] = -w.stand.tilt * std::sin(w.stand.tilt_direction) / fogcal::units::kArcmin;
  k.values[fb::kTiltEast.offset] = w.stand.tilt * std::cos(w.stand.tilt_direction) / fogcal::units::kArcmin;
  return k;
}

struct StationMeans {
  fogcal::calib::StationInput input;
  double duration = 0.0;
};

/// Every station of `plan` on `world` in-process: the dwell's mean count rates and encoders.
std::vector<StationMeans> run_stations(fogcal::sim::World& world, const fogcal::calib::Plan& plan) {
  std::vector<StationMeans> out(plan.steps.size());
  std::vector<std::size_t> frames(plan.steps.size(), 0);
  fogcal::sim::run_plan(world, plan, [&](std::size_t step, const fogcal::sim::Frame& f, bool summarised) {
    if (!summarised) return;
    fogcal::calib::StationInput& in = out[step].input;
    in.accel_rate += f.accel_counts;
    in.gyro_rate += f.gyro_counts;
    in.encoder = {world.encoder(fogcal::sim::kAzimuth), world.encoder(fogcal::sim::kInclination), world.encoder(fogcal::sim::kToolface)};
    ++frames[step];
  });
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto& st = std::get<fogcal::calib::StationStep>(plan.steps[i]);
    out[i].duration = static_cast<double>(frames[i]) * world.sample_period();
    out[i].input.accel_rate /= out[i].duration;
    out[i].input.gyro_rate /= out[i].duration;
    out[i].input.set = {st.azimuth, st.inclination, st.toolface};
  }
  return out;
}

fogcal::calib::Plan station_grid(std::size_t dwell) {
  fogcal::calib::Plan plan;
  plan.name = "stations";
  for (double i : {0.0, 10.0, 60.0, 90.0, 120.0})
    for (double a : {0.0, 130.0, 250.0})
      for (double t : {45.0, 225.0}) {
        const double d = fogcal::units::kDeg;
        plan.steps.push_back(fogcal::calib::StationStep{i * d, a * d, t * d, 2.0, dwell, fogcal::calib::nearest_up(i * d, t * d)});
      }
  return plan;
}

}  // namespace

// Without noise, the truth's coefficients measure exactly the attitude the stand's encoders, tilt
// and north offset give (the inverse sensor model and gyrocompassing against the world's own
// body-to-NED): errors at the 1e-9° level of floating point, at every station and angle.
TEST(Verification, TheTruthMeasuresTheStandsAttitudeExactly) {
  fogcal::sim::WorldOptions o;
  o.seed = 21;
  o.noise = fogcal::sim::NoisePreset::None;
  fogcal::sim::World world(fogcal::sim::random_world(o));
  const auto k = truth_of(world.config());
  for (const StationMeans& s : run_stations(world, station_grid(100))) {
    const fogcal::calib::StationCheck c = fogcal::calib::check_station(k, s.input);
    for (Angle a : fogcal::calib::kAngles) {
      if (!c[a].reported) continue;
      EXPECT_LT(std::abs(c[a].error), 1e-9 * fogcal::units::kDeg)
          << fogcal::calib::to_string(a) << " at inclination " << s.input.set.inclination / fogcal::units::kDeg;
      EXPECT_EQ(c[a].expanded_uncertainty, 0.0);  // nothing uncertain was given
    }
    EXPECT_TRUE(c.spec_pass && c.target_pass);
  }
}

// With white noise only (angle random walk, accelerometer white noise: what the station's own
// rate covariance models exactly over its dwell), the truth's normalised errors E_n = error/U(k=2)
// are normal with σ = 1/2: of the 30 stations' ~85 reported angles at most 16 have |E_n| > 1
// (expected 4.55 %, 3.9; P(> 16) < 1e-6 for independent draws) and none |E_n| > 2.5 (5σ).
TEST(Verification, TheStationsOwnNoiseGivesItsUncertainty) {
  fogcal::sim::WorldOptions o;
  o.seed = 22;
  o.noise = fogcal::sim::NoisePreset::Default;
  fogcal::sim::WorldConfig w = fogcal::sim::random_world(o);
  for (auto& g : w.probe.noise.gyro) g.bias_instability = g.rate_random_walk = g.quantization = g.rate_ramp = 0.0;
  for (auto& a : w.probe.noise.accel) a.bias_instability = 0.0;
  w.probe.noise.quantize = false;
  fogcal::sim::World world(w);
  const auto k = truth_of(w);
  const fogcal::calib::ProbeNoiseModel noise = fogcal::sim::noise_model_of(w);
  std::size_t count = 0, beyond_one = 0;
  double largest = 0.0;
  for (StationMeans& s : run_stations(world, station_grid(600))) {
    s.input.rate_covariance = fogcal::calib::window_rate_covariance(noise, w.probe.coefficients, s.duration);
    const fogcal::calib::StationCheck c = fogcal::calib::check_station(k, s.input);
    for (Angle a : fogcal::calib::kAngles) {
      if (!c[a].reported) continue;
      EXPECT_GT(c[a].expanded_uncertainty, 0.0);
      EXPECT_EQ(c[a].calibration_part, 0.0);
      ++count;
      beyond_one += std::abs(c[a].normalised) > 1.0;
      largest = std::max(largest, std::abs(c[a].normalised));
    }
  }
  EXPECT_GE(count, 80u);
  EXPECT_LE(beyond_one, 16u) << "of " << count;
  EXPECT_LT(largest, 2.5);
}

// Is U honest with everything the default noise has (bias instability, rate random walk, 6′ tilt,
// 10″ positioning error)? 100 worlds (seeds 9000–9099), each calibrated with the full fit on the
// default plan, then verified at two stations of 600 s: A at 0° inclination just after the
// calibration (its gyro toolface), B at 60° inclination, azimuth 130°, toolface 45° after 8 h
// (inclination, azimuth, toolface). Per world, z = 2·E_n = error/σ is one draw of N(0, 1) if U is
// honest, independent across worlds; the three angles of B rest on different sensor components
// (the accelerometers' vertical and horizontal parts, the gyros) and are taken as independent.
// Σz² over n draws is then χ²(n): by Wilson–Hilferty its 0.05 % and 99.95 % quantiles (±3.29σ)
// are [59.8, 153] for n = 100 and [226, 387] for n = 300. Without the bias's drift since the
// calibration (the station's noise of its own window alone, as before) the 8 h station gives
// Σz²/n ≈ 1.6 (these worlds: inclination 166, azimuth 168, toolface 159, pooled 492): it fails.
TEST(Verification, UncertaintyIsHonestAgainstTheTruthOverWorlds) {
  const calib::Plan calibration = default_plan();
  calib::Plan stations;
  const double d = units::kDeg;
  stations.steps.push_back(calib::StationStep{0.0, 0.0, 45.0 * d, 5.0, 6000, calib::nearest_up(0.0, 45.0 * d)});
  stations.steps.push_back(calib::StationStep{60.0 * d, 130.0 * d, 45.0 * d, 8.0 * 3600.0, 6000, calib::nearest_up(60.0 * d, 45.0 * d)});
  constexpr int kWorlds = 100;
  std::array<double, 4> chi2{};
  std::array<int, 4> draws{};
  for (int n = 0; n < kWorlds; ++n) {
    sim::WorldOptions o;
    o.seed = 9000 + static_cast<std::uint64_t>(n);
    sim::World world(sim::random_world(o));
    const calib::ProbeNoiseModel noise = sim::noise_model_of(world.config());
    const calib::Observations obs = sim::run_plan(world, calibration);
    calib::FullFitOptions fo;
    fo.noise = noise;
    const calib::FullFitResult fit = calib::fit_full(obs, fo);
    calib::CalibrationKnowledge k;
    constexpr int kP = calib::CalibrationKnowledge::kParameters;
    k.nominal = obs.nominal;
    k.values = fit.parameter_values.head(kP);
    k.covariance = fit.parameter_covariance.topLeftCorner(kP, kP);
    calib::TimeSpan span{obs.points.front().start_time, obs.points.front().start_time};
    for (const auto& p : obs.points) span.end = std::max(span.end, p.start_time + p.duration);
    for (const auto& t : obs.turns) span.end = std::max(span.end, t.start_time + t.duration);

    std::array<calib::StationInput, 2> in{};
    std::array<double, 2> start{-1.0, -1.0};
    std::array<std::size_t, 2> frames{};
    sim::run_plan(world, stations, [&](std::size_t step, const sim::Frame& f, bool summarised) {
      if (!summarised) return;
      if (frames[step]++ == 0) start[step] = f.time - world.sample_period();
      in[step].accel_rate += f.accel_counts;
      in[step].gyro_rate += f.gyro_counts;
      in[step].encoder = {world.encoder(sim::kAzimuth), world.encoder(sim::kInclination), world.encoder(sim::kToolface)};
    });
    for (std::size_t i = 0; i < 2; ++i) {
      const auto& st = std::get<calib::StationStep>(stations.steps[i]);
      const double duration = static_cast<double>(frames[i]) * world.sample_period();
      in[i].accel_rate /= duration;
      in[i].gyro_rate /= duration;
      in[i].set = {st.azimuth, st.inclination, st.toolface};
      in[i].rate_covariance = calib::station_rate_covariance(noise, k.coefficients(), start[i], duration, span);
      const calib::StationCheck c = calib::check_station(k, in[i]);
      for (Angle a : calib::kAngles) {
        if (!c[a].reported || (i == 0) != (a == Angle::GyroToolface)) continue;  // A: gyro toolface; B: the others
        const double z = 2.0 * c[a].normalised;
        chi2[static_cast<std::size_t>(a)] += z * z;
        ++draws[static_cast<std::size_t>(a)];
      }
    }
  }
  double pooled = 0.0;
  std::printf("Σz² over %d worlds: inclination %.1f, azimuth %.1f, toolface %.1f, gyro toolface %.1f\n", kWorlds, chi2[0], chi2[1],
              chi2[2], chi2[3]);
  for (Angle a : calib::kAngles) {
    const auto i = static_cast<std::size_t>(a);
    ASSERT_EQ(draws[i], kWorlds) << calib::to_string(a);
    EXPECT_GT(chi2[i], 59.8) << calib::to_string(a) << ": U too large";
    EXPECT_LT(chi2[i], 153.0) << calib::to_string(a) << ": U too small";
    if (a != Angle::GyroToolface) pooled += chi2[i];
  }
  EXPECT_GT(pooled, 226.0) << "inclination, azimuth and toolface at 8 h: U too large";
  EXPECT_LT(pooled, 387.0) << "inclination, azimuth and toolface at 8 h: U too small";
}

// The drift floor (calib::drift_floor_covariance, docs/verification.md §Dwell). With white noise
// alone nothing in the record predicts a station's noise: the best is the record's mean, so each
// station's error variance is σ²/d + σ²/T and two stations share σ²/T (the common constant).
TEST(DriftFloor, WhiteNoiseAloneLeavesTheWindowAndTheRecordsMean) {
  calib::ProbeNoiseModel noise;
  for (auto& g : noise.gyro) g.angle_random_walk = 0.006 * units::kDeg / 60.0;  // 0.006 °/√h
  for (auto& a : noise.accel) a.white = 20e-6 * 9.81;
  const model::CoefficientSet c = model::CoefficientSet::ideal();
  const double record = 7200.0, d = 600.0;
  const std::vector<calib::TimeSpan> stations{{9000.0, 9000.0 + d}, {20000.0, 20000.0 + d}};
  const Eigen::MatrixXd floor = calib::drift_floor_covariance(noise, c, record, 50, stations);
  const Eigen::Matrix<double, 6, 6> window = calib::window_rate_covariance(noise, c, d);
  const Eigen::Matrix<double, 6, 6> mean = calib::window_rate_covariance(noise, c, record);
  ASSERT_EQ(floor.rows(), 12);
  for (int ch = 0; ch < 6; ++ch) {
    for (int j = 0; j < 2; ++j) EXPECT_NEAR(floor(6 * j + ch, 6 * j + ch), window(ch, ch) + mean(ch, ch), 1e-9 * window(ch, ch)) << ch;
    EXPECT_NEAR(floor(ch, 6 + ch), mean(ch, ch), 1e-9 * window(ch, ch)) << ch;
    if (ch < 5) {
      EXPECT_EQ(floor(ch, ch + 1), 0.0);  // the channels are independent
    }
  }
}

// With the default noise: the floor is at least the station's white noise, at most what the
// calibration's estimator (the mean over its span, as calib::station_rate_covariance assumes)
// leaves, and it grows with the time since the record (the rate random walk, the slow stages).
TEST(DriftFloor, BetweenTheWhiteNoiseAndTheSpansMeanAndGrowingWithTime) {
  sim::WorldOptions o;
  const sim::WorldConfig w = sim::random_world(o);
  const calib::ProbeNoiseModel noise = sim::noise_model_of(w);
  calib::ProbeNoiseModel white = noise;
  for (auto& g : white.gyro) g.bias_instability = g.rate_random_walk = 0.0;
  for (auto& a : white.accel) a.bias_instability = 0.0;
  const model::CoefficientSet& c = w.probe.coefficients;
  const double record = 6.0 * 3600.0, d = 600.0;
  const std::vector<calib::TimeSpan> stations{{record + 60.0, record + 60.0 + d}, {record + 3 * 3600.0, record + 3 * 3600.0 + d},
                                              {record + 9 * 3600.0, record + 9 * 3600.0 + d}};
  const Eigen::MatrixXd floor = calib::drift_floor_covariance(noise, c, record, 150, stations);
  const Eigen::Matrix<double, 6, 6> window_white = calib::window_rate_covariance(white, c, d);
  calib::Observations span;
  span.points.resize(1);
  span.points[0].duration = record;
  const Eigen::MatrixXd span_mean = calib::observation_errors(span, noise, c).covariance;
  for (std::size_t j = 0; j < stations.size(); ++j) {
    const Eigen::Matrix<double, 6, 6> by_mean =
        calib::station_rate_covariance(noise, c, stations[j].begin, d, calib::TimeSpan{0.0, record}) + span_mean;
    for (int ch = 0; ch < 6; ++ch) {
      const double f = floor(6 * static_cast<Eigen::Index>(j) + ch, 6 * static_cast<Eigen::Index>(j) + ch);
      EXPECT_GT(f, window_white(ch, ch)) << "station " << j << " channel " << ch;
      EXPECT_LE(f, by_mean(ch, ch) * (1.0 + 1e-9)) << "station " << j << " channel " << ch;
      if (j > 0 && ch >= 3) {
        EXPECT_GT(f, floor(6 * static_cast<Eigen::Index>(j - 1) + ch, 6 * static_cast<Eigen::Index>(j - 1) + ch));
      }
    }
  }
  // Just after the record the slow bias is nearly known: the gyro floor is far below the span
  // mean's (the mean over 6 h misses the drift within them); 9 h later it is most of it.
  const Eigen::Matrix<double, 6, 6> first = calib::station_rate_covariance(noise, c, stations[0].begin, d, calib::TimeSpan{0.0, record}) + span_mean;
  EXPECT_LT(floor(3, 3), 0.8 * first(3, 3));
}

// The consistency rule of the target: the binomial allowance at 1 % and the 4σ limit.
TEST(Verification, NormalisedConsistencyAllowsWhatChanceGives) {
  const auto none = fogcal::calib::normalised_consistency({});
  EXPECT_TRUE(none.consistent);
  std::vector<double> e(136, 0.3);
  // n = 136, p = 0.0455: mean 6.2; P(X > 12) ≈ 0.9 %, P(X > 11) ≈ 2 %: 12 allowed.
  EXPECT_EQ(fogcal::calib::normalised_consistency(e).allowed, 12u);
  for (int i = 0; i < 12; ++i) e[static_cast<std::size_t>(i)] = 1.5;
  EXPECT_TRUE(fogcal::calib::normalised_consistency(e).consistent);
  e[12] = 1.5;
  EXPECT_FALSE(fogcal::calib::normalised_consistency(e).consistent);
  std::vector<double> one(10, 0.1);
  one[3] = -2.01;  // beyond 4σ
  EXPECT_FALSE(fogcal::calib::normalised_consistency(one).consistent);
}
