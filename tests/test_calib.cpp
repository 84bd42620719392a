// Closed-form solver against the simulator's truth.
#include <gtest/gtest.h>

#include <cmath>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/closed_form.hpp"
#include "fogcal/calib/error_prediction.hpp"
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
