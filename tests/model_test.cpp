// Tests of the physical model: earth, rotations, attitude, sensor model, positions, Allan terms.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "fogcal/model/attitude.hpp"
#include "fogcal/model/earth.hpp"
#include "fogcal/model/noise_model.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"

namespace {

using namespace fogcal::model;
namespace units = fogcal::units;
constexpr double kPi = units::kPi;
constexpr double kTwoPi = 2.0 * units::kPi;

/// Distance between two angles on the circle, in [0, π].
double angle_diff(double a, double b) { return std::abs(wrap_pi(a - b)); }

// ---------------------------------------------------------------------------------------------
// earth

TEST(Earth, NormalGravityAtEquatorAndPole) {
  EXPECT_DOUBLE_EQ(normal_gravity(0.0, 0.0), 9.7803253359);
  // At the pole the closed form reduces to b γp / (a √(1 − e²)); the published e² matches
  // 2f − f² to ~1e-14, so the value agrees to far better than 1e-9.
  EXPECT_NEAR(normal_gravity(kPi / 2, 0.0), 9.8321849378, 1e-9);
  EXPECT_NEAR(normal_gravity(-kPi / 2, 0.0), 9.8321849378, 1e-9);
}

TEST(Earth, FreeAirGradientNearSurface) {
  const double lat = 45.0 * units::kDeg;
  const double h = 10.0;  // central difference; the h² term cancels in it
  const double dgdh = (normal_gravity(lat, h) - normal_gravity(lat, -h)) / (2.0 * h);
  EXPECT_NEAR(dgdh, -3.086e-6, 0.01 * 3.086e-6);
  EXPECT_LT(dgdh, 0.0);
}

TEST(Earth, SomiglianaTextbookFormAtBenchSite) {
  // Independent textbook Somigliana: γ = (a γe cos²φ + b γp sin²φ) / √(a² cos²φ + b² sin²φ).
  const double a = 6378137.0, f = 1.0 / 298.257223563, b = a * (1.0 - f);
  const double ge = 9.7803253359, gp = 9.8321849378;
  const double phi = 30.67 * units::kDeg, h = 500.0;
  const double c = std::cos(phi), s = std::sin(phi);
  const double gamma0 = (a * ge * c * c + b * gp * s * s) / std::sqrt(a * a * c * c + b * b * s * s);
  EXPECT_NEAR(normal_gravity(phi, 0.0), gamma0, 1e-9);
  // Second independent check, the 1980 series form γe (1 + 0.0053024 sin²φ − 0.0000058 sin²2φ),
  // good to ~1e-6 m/s². Note: the value at 30.67° is 9.79377, not the 9.7915 sometimes quoted.
  const double s2phi = std::sin(2.0 * phi);
  EXPECT_NEAR(gamma0, 9.780327 * (1.0 + 0.0053024 * s * s - 0.0000058 * s2phi * s2phi), 2e-6);
  EXPECT_NEAR(gamma0, 9.79377, 1e-5);
  // Linear free-air correction with the conventional −3.086e-6 s⁻². The true gradient at 30.67°
  // differs from it by ~0.1 % (≈1.5e-6 m/s² over 500 m) and the second-order term 3γh²/a² is
  // ≈1.8e-7 m/s², so 3e-6 m/s² bounds the difference while the correction itself is 1.54e-3.
  const double expected = gamma0 - 3.086e-6 * h;
  EXPECT_NEAR(normal_gravity(phi, h), expected, 3e-6);
  EXPECT_NEAR(normal_gravity(phi, 0.0) - normal_gravity(phi, h), 0.00154, 1e-5);
}

TEST(Earth, SiteGravityAndSurveyedOverride) {
  Site site;
  site.latitude = 30.67 * units::kDeg;
  site.height = 500.0;
  EXPECT_DOUBLE_EQ(site.gravity(), normal_gravity(site.latitude, site.height));
  site.surveyed_gravity = 9.79123;
  EXPECT_DOUBLE_EQ(site.gravity(), 9.79123);
  const Eigen::Vector3d f = site.specific_force_ned();
  EXPECT_EQ(f, Eigen::Vector3d(0.0, 0.0, -9.79123));
}

TEST(Earth, EarthRateNed) {
  for (double lat_deg : {-80.0, -30.0, 0.0, 30.67, 45.0, 89.0}) {
    const double lat = lat_deg * units::kDeg;
    const Eigen::Vector3d w = earth_rate_ned(lat);
    EXPECT_NEAR(w.norm(), 7.2921150e-5, 1e-18);
    EXPECT_NEAR(w.x(), 7.2921150e-5 * std::cos(lat), 1e-18);
    EXPECT_EQ(w.y(), 0.0);
    EXPECT_NEAR(w.z(), -7.2921150e-5 * std::sin(lat), 1e-18);
    Site site;
    site.latitude = lat;
    EXPECT_EQ(site.earth_rate(), w);
  }
  // Northern hemisphere: the vertical component points up (negative down).
  EXPECT_LT(earth_rate_ned(0.5).z(), 0.0);
  EXPECT_GT(earth_rate_ned(-0.5).z(), 0.0);
  EXPECT_NEAR(earth_rate_ned(0.0).x(), kEarthRate, 1e-20);
}

// ---------------------------------------------------------------------------------------------
// rotation

TEST(Rotation, ElementaryRotationsAreProperAndActive) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> angle(-10.0, 10.0);
  for (int k = 0; k < 100; ++k) {
    const double a = angle(rng);
    for (const Eigen::Matrix3d& r : {rot_x(a), rot_y(a), rot_z(a), rot_vec(Eigen::Vector3d(a, -0.3 * a, 0.7))}) {
      EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-14);
      EXPECT_NEAR(r.determinant(), 1.0, 1e-14);
    }
  }
  // Active, right-handed: a quarter turn about z takes x to y, about x takes y to z, about y z to x.
  const double q = kPi / 2;
  EXPECT_LT((rot_z(q) * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 1e-15);
  EXPECT_LT((rot_x(q) * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitZ()).norm(), 1e-15);
  EXPECT_LT((rot_y(q) * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitX()).norm(), 1e-15);
  EXPECT_LT((rot_vec(Eigen::Vector3d(0, 0, 0.3)) - rot_z(0.3)).norm(), 1e-15);
  EXPECT_LT((rot_vec(Eigen::Vector3d(-0.2, 0, 0)) - rot_x(-0.2)).norm(), 1e-15);
  EXPECT_EQ(rot_vec(Eigen::Vector3d::Zero()), Eigen::Matrix3d::Identity());
}

TEST(Rotation, WrapFunctions) {
  EXPECT_DOUBLE_EQ(wrap_two_pi(-0.5), kTwoPi - 0.5);
  EXPECT_DOUBLE_EQ(wrap_two_pi(kTwoPi + 0.25), 0.25);
  EXPECT_EQ(wrap_two_pi(0.0), 0.0);
  EXPECT_LT(wrap_two_pi(-1e-300), kTwoPi);
  EXPECT_GE(wrap_two_pi(-1e-300), 0.0);
  EXPECT_DOUBLE_EQ(wrap_pi(1.5 * kPi), -0.5 * kPi);
  EXPECT_DOUBLE_EQ(wrap_pi(-0.25), -0.25);
}

/// Checks body_to_ned → attitude_from_matrix for one attitude, see the test below for tolerances.
void check_round_trip(const ToolAttitude& t) {
  constexpr double kEps = 1e-15;  // a few ulp: absolute rounding of the matrix entries
  const Eigen::Matrix3d c = body_to_ned(t);
  const ToolAttitude r = attitude_from_matrix(c);
  SCOPED_TRACE("A=" + std::to_string(t.azimuth) + " I=" + std::to_string(t.inclination) +
               " T=" + std::to_string(t.toolface));
  // Ranges promised by the header.
  EXPECT_GE(r.azimuth, 0.0);
  EXPECT_LT(r.azimuth, kTwoPi);
  EXPECT_GE(r.toolface, 0.0);
  EXPECT_LT(r.toolface, kTwoPi);
  EXPECT_GE(r.inclination, 0.0);
  EXPECT_LE(r.inclination, kPi);
  // Inclination from atan2(|(C02, C12)|, C22) is well conditioned everywhere.
  EXPECT_NEAR(r.inclination, t.inclination, 1e-12);
  // The matrix is always reproduced, whatever split of azimuth and toolface was chosen.
  EXPECT_LT((body_to_ned(r) - c).norm(), 1e-12);
  const double s = std::sin(t.inclination);
  const double sin_i = std::hypot(c(0, 2), c(1, 2));
  if (sin_i > 1e-12) {
    // Azimuth = atan2(C12, C02) and toolface = atan2(C21, −C20) take the angle of a vector of
    // length sin I whose entries carry ~kEps absolute error: the angle error is ≲ kEps / sin I.
    // Away from the ends this is ~1e-15; only near I = 0 or π it grows, hence the 1e-9 floor plus
    // the derived term.
    const double tol = 1e-9 + 8.0 * kEps / s;
    EXPECT_LT(angle_diff(r.azimuth, t.azimuth), tol);
    EXPECT_LT(angle_diff(r.toolface, t.toolface), tol);
  }
  if (std::cos(t.inclination) > 0.0) {
    // Gyro toolface A + T is well conditioned down to exactly vertical (denominator 1 + cos I ≥ 1).
    EXPECT_LT(angle_diff(gyro_toolface(c), t.azimuth + t.toolface), 1e-12);
  }
  if (sin_i <= 1e-12 && c(2, 2) > 0.0) {  // exactly vertical: all of A + T goes into the azimuth
    EXPECT_LT(angle_diff(r.azimuth, t.azimuth + t.toolface), 1e-12);
    EXPECT_EQ(r.toolface, 0.0);
  }
  if (sin_i <= 1e-12 && c(2, 2) < 0.0) {  // pointing up: only A − T is defined (see rotation.cpp)
    EXPECT_LT(angle_diff(r.azimuth, t.azimuth - t.toolface), 1e-12);
    EXPECT_EQ(r.toolface, 0.0);
  }
}

TEST(Rotation, AttitudeRoundTripRandom) {
  std::mt19937_64 rng(20240601);
  std::uniform_real_distribution<double> full(0.0, kTwoPi), half(0.0, kPi);
  for (int k = 0; k < 20000; ++k) check_round_trip({full(rng), half(rng), full(rng)});
}

TEST(Rotation, AttitudeRoundTripSingularAndSpecial) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> full(0.0, kTwoPi);
  const double special[] = {0.0, 1e-14, 1e-10, 1e-6, 1e-3, kPi / 2, kPi - 1e-3, kPi - 1e-6, kPi - 1e-10, kPi};
  for (double inc : special)
    for (int k = 0; k < 500; ++k) check_round_trip({full(rng), inc, full(rng)});
  // Exactly vertical: the whole turn lands in the azimuth.
  const ToolAttitude v = attitude_from_matrix(body_to_ned({1.0, 0.0, 2.0}));
  EXPECT_NEAR(v.azimuth, 3.0, 1e-14);
  EXPECT_EQ(v.toolface, 0.0);
  EXPECT_EQ(v.inclination, 0.0);
  EXPECT_NEAR(gyro_toolface(body_to_ned({5.0, 0.0, 2.0})), 7.0 - kTwoPi, 1e-14);
  // Pointing up: C = Rz(A) Ry(π) Rz(T) depends on A − T only.
  const ToolAttitude u = attitude_from_matrix(body_to_ned({1.0, kPi, 0.25}));
  EXPECT_NEAR(u.azimuth, 0.75, 1e-14);
  EXPECT_NEAR(u.inclination, kPi, 1e-15);
}

// ---------------------------------------------------------------------------------------------
// attitude

TEST(Attitude, AccelHandComputedCases) {
  const double g = 9.8;
  // Horizontal, toolface 0: body x is the high side, so it points up and senses +g.
  {
    const Eigen::Vector3d f = static_motion(body_to_ned({0.3, kPi / 2, 0.0}), {0, 0, -g}, {0, 0, 0}).specific_force;
    EXPECT_LT((f - Eigen::Vector3d(g, 0, 0)).norm(), 1e-14);
  }
  EXPECT_NEAR(inclination_from_accel({g, 0, 0}), kPi / 2, 1e-15);
  EXPECT_NEAR(toolface_from_accel({g, 0, 0}), 0.0, 1e-15);
  // Vertical, pointing down: f_b = (0, 0, −g).
  EXPECT_NEAR(inclination_from_accel({0, 0, -g}), 0.0, 1e-15);
  // Pointing up.
  EXPECT_NEAR(inclination_from_accel({0, 0, g}), kPi, 1e-15);
  // Inclination 30°, toolface 0: f_b = (g sin 30°, 0, −g cos 30°).
  EXPECT_NEAR(inclination_from_accel({g * 0.5, 0, -g * std::sqrt(3.0) / 2}), kPi / 6, 1e-15);
  // Horizontal, toolface 90°: body x turned right-handed about z away from the high side, which
  // is now −y: f_b = (0, −g, 0).
  EXPECT_NEAR(toolface_from_accel({0, -g, 0}), kPi / 2, 1e-15);
  EXPECT_NEAR(toolface_from_accel({0, g, 0}), 1.5 * kPi, 1e-15);
  EXPECT_NEAR(toolface_from_accel({-g, 0, 0}), kPi, 1e-15);
  // Inclination 60°, toolface 45°: f_b = g (sin60 cos45, −sin60 sin45, −cos60).
  const double s60 = std::sqrt(3.0) / 2, r2 = std::sqrt(0.5);
  const Eigen::Vector3d f(g * s60 * r2, -g * s60 * r2, -g * 0.5);
  EXPECT_NEAR(inclination_from_accel(f), kPi / 3, 1e-15);
  EXPECT_NEAR(toolface_from_accel(f), kPi / 4, 1e-15);
  const Eigen::Vector3d fm = static_motion(body_to_ned({2.0, kPi / 3, kPi / 4}), {0, 0, -g}, {0, 0, 0}).specific_force;
  EXPECT_LT((fm - f).norm(), 1e-14);
}

TEST(Attitude, SurveyFromIdealSensorsRecoversAttitude) {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> full(0.0, kTwoPi), half(0.0, kPi);
  int checked_az = 0, checked_gtf = 0;
  for (double lat_deg : {-70.0, -30.0, 0.0, 30.67, 60.0, 85.0}) {
    Site site;
    site.latitude = lat_deg * units::kDeg;
    site.height = 500.0;
    for (int k = 0; k < 3000; ++k) {
      ToolAttitude t{full(rng), half(rng), full(rng)};
      if (k % 10 == 0) t.inclination = 0.0;                   // exactly vertical
      if (k % 10 == 1) t.inclination = 1e-4 * (k % 7 + 1);    // near vertical
      if (k % 10 == 2) t.inclination = kPi / 2;               // exactly horizontal
      const Eigen::Matrix3d c = body_to_ned(t);
      const BodyMotion m = static_motion(c, site.specific_force_ned(), site.earth_rate());
      // The sensors see what the stated conventions say.
      EXPECT_LT((m.specific_force - c.transpose() * Eigen::Vector3d(0, 0, -site.gravity())).norm(), 1e-13);
      EXPECT_LT((m.rate - c.transpose() * earth_rate_ned(site.latitude)).norm(), 1e-18);
      const Survey s = survey_from_sensors(m.specific_force, m.rate);
      SCOPED_TRACE("lat=" + std::to_string(lat_deg) + " k=" + std::to_string(k));
      EXPECT_NEAR(s.inclination, t.inclination, 1e-12);
      EXPECT_LT((s.body_to_ned - c).norm(), 1e-11);
      EXPECT_NEAR(s.inclination, inclination_from_accel(m.specific_force), 1e-12);
      const double sin_i = std::sin(t.inclination);
      // The TRIAD east axis is down × ω, of length Ω cos L; the relative error of its direction is
      // ~1e-16/cos L, small at all tested latitudes (cos 85° = 0.087).
      if (sin_i > 1e-2) {
        // Away from vertical: the angle error is ≲ (matrix error ~1e-15) / sin I ≤ 1e-13.
        EXPECT_LT(angle_diff(s.azimuth, t.azimuth), 1e-9);
        EXPECT_LT(angle_diff(s.toolface, t.toolface), 1e-9);
        EXPECT_LT(angle_diff(s.toolface, toolface_from_accel(m.specific_force)), 1e-9);
        ++checked_az;
      }
      if (std::cos(t.inclination) > 0.5) {
        EXPECT_LT(angle_diff(s.gyro_toolface, t.azimuth + t.toolface), 1e-9);
        ++checked_gtf;
      }
    }
  }
  EXPECT_GT(checked_az, 10000);
  EXPECT_GT(checked_gtf, 5000);
}

// ---------------------------------------------------------------------------------------------
// sensor model

/// Plausible random coefficients, drawn here independently of the simulator's generator.
CoefficientSet random_set(std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  CoefficientSet c = CoefficientSet::ideal();
  auto axes = [&] {
    Eigen::Matrix3d u = Eigen::Matrix3d::Identity();
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b)
        if (a != b) u(a, b) = 100.0 * units::kArcsec * gauss(rng);
      u.row(a).normalize();
    }
    return u;
  };
  for (int j = 0; j < 3; ++j) {
    c.accel.scale[j] = c.nominal.accel[j] * (1.0 + 100.0 * units::kPpm * gauss(rng));
    c.accel.bias[j] = 1000.0 * units::kMicroG * uni(rng) * c.accel.scale[j];
    c.gyro.scale[j] = c.nominal.gyro[j] * (1.0 + 100.0 * units::kPpm * gauss(rng));
    c.gyro.bias[j] = 0.1 * units::kDegPerHour * (1.0 + 0.5 * uni(rng)) * (uni(rng) < 0 ? -1 : 1);
    for (int k = 0; k < 3; ++k)
      c.gyro.g_sensitivity(j, k) = 0.05 * gauss(rng) * units::kDegPerHour / units::kStandardGravity;
  }
  c.accel.axes = axes();
  c.gyro.axes = axes();
  return c;
}

TEST(SensorModel, ForwardInverseRoundTrip) {
  std::mt19937_64 rng(314159);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int k = 0; k < 2000; ++k) {
    const CoefficientSet c = random_set(rng);
    BodyMotion m;
    // Specific force of order g (any direction) and rates from earth rate up to ~20°/s.
    for (int j = 0; j < 3; ++j) m.specific_force[j] = 9.8 * gauss(rng);
    const double rate_scale = (k % 2 == 0) ? 7.3e-5 : 0.35;
    for (int j = 0; j < 3; ++j) m.rate[j] = rate_scale * gauss(rng);
    const CountRates r = c.count_rates(m);
    // (That the forward model is the documented one: SensorModel.TemplatedModelEqualsTheFormerForwardModel.)
    // It is not the identity map.
    EXPECT_GT((r.accel - c.nominal.accel.cwiseProduct(m.specific_force)).norm(), 1e-6 * r.accel.norm());
    const BodyMotion back = c.motion(r);
    // Both systems are near-identity (condition number ~1 + 1e-3), so the round trip loses only
    // a few ulp relative to the count magnitudes.
    EXPECT_LT((back.specific_force - m.specific_force).norm(), 1e-12 * m.specific_force.norm());
    EXPECT_LT((back.rate - m.rate).norm(), 1e-12 * std::max(m.rate.norm(), 1e-4));
  }
}

TEST(SensorModel, EngineeringValuesRoundTrip) {
  std::mt19937_64 rng(2718);
  for (int k = 0; k < 500; ++k) {
    const CoefficientSet c = random_set(rng);
    const std::vector<EngineeringValue> v = engineering_values(c);
    ASSERT_EQ(v.size(), 33u);
    const CoefficientSet d = from_engineering_values(v);
    EXPECT_LT((d.accel.bias - c.accel.bias).norm(), 1e-12 * c.accel.bias.norm());
    EXPECT_LT((d.accel.scale - c.accel.scale).norm(), 1e-12 * c.accel.scale.norm());
    EXPECT_LT((d.accel.axes - c.accel.axes).norm(), 1e-14);
    EXPECT_LT((d.gyro.bias - c.gyro.bias).norm(), 1e-12 * c.gyro.bias.norm());
    EXPECT_LT((d.gyro.g_sensitivity - c.gyro.g_sensitivity).norm(), 1e-12 * c.gyro.g_sensitivity.norm());
    EXPECT_LT((d.gyro.scale - c.gyro.scale).norm(), 1e-12 * c.gyro.scale.norm());
    EXPECT_LT((d.gyro.axes - c.gyro.axes).norm(), 1e-14);
    const std::vector<EngineeringValue> w = engineering_values(d);
    for (std::size_t i = 0; i < v.size(); ++i) {
      EXPECT_EQ(w[i].name, v[i].name);
      EXPECT_EQ(w[i].unit, v[i].unit);
      EXPECT_NEAR(w[i].value, v[i].value, 1e-9 * std::max(1.0, std::abs(v[i].value)));
    }
  }
}

TEST(SensorModel, EngineeringValuesOfIdealAreZero) {
  const std::vector<EngineeringValue> v = engineering_values(CoefficientSet::ideal());
  ASSERT_EQ(v.size(), 33u);
  for (const EngineeringValue& e : v) EXPECT_EQ(e.value, 0.0) << e.name;
  // Names and units in the documented order (docs/model.md, the JSON contract).
  struct Expected {
    std::size_t index;
    const char* name;
    const char* unit;
  };
  for (const Expected& e : {Expected{0, "accel.x.bias", "ug"}, Expected{3, "accel.x.scale_error", "ppm"},
                            Expected{6, "accel.x.misalign_y", "arcsec"}, Expected{12, "gyro.x.bias", "deg_per_h"},
                            Expected{15, "gyro.x.g_sens_x", "deg_per_h_per_g"}, Expected{24, "gyro.x.scale_error", "ppm"},
                            Expected{27, "gyro.x.misalign_y", "arcsec"}, Expected{32, "gyro.z.misalign_y", "arcsec"}}) {
    EXPECT_EQ(v[e.index].name, e.name);
    EXPECT_EQ(v[e.index].unit, e.unit) << e.name;
  }
}

const EngineeringValue& find(const std::vector<EngineeringValue>& v, const std::string& name) {
  for (const EngineeringValue& e : v)
    if (e.name == name) return e;
  throw std::runtime_error("no " + name);
}

// The expected values are built from π and the definitions of the units (180, 3600, 9.80665), not
// from units.hpp, so that this test checks the constants as well as the conversions.
TEST(SensorModel, EngineeringValuesHandBuilt) {
  CoefficientSet c = CoefficientSet::ideal();
  // 1 mg accelerometer bias on x: k0 is in counts/s, i.e. 1e-3 g × scale.
  c.accel.bias.x() = 1e-3 * units::kStandardGravity * c.accel.scale.x();
  c.accel.scale.y() = c.nominal.accel.y() * (1.0 + 100e-6);                      // +100 ppm
  const double m100 = 100.0 / 3600.0 * kPi / 180.0;                           // 100″ in rad
  c.accel.axes.row(2) = Eigen::Vector3d(std::sin(m100), 0.0, std::cos(m100)).transpose();  // z leans to x
  c.gyro.bias.y() = 0.1 * kPi / 180.0 / 3600.0;                              // 0.1 °/h
  c.gyro.scale.z() = c.nominal.gyro.z() * (1.0 - 250e-6);                        // −250 ppm
  c.gyro.axes.row(0) = Eigen::Vector3d(std::cos(m100), -std::sin(m100), 0.0).transpose();  // x leans to −y
  c.gyro.g_sensitivity(1, 2) = 0.05 * kPi / 180.0 / 3600.0 / 9.80665;        // 0.05 °/h/g
  const std::vector<EngineeringValue> v = engineering_values(c);
  EXPECT_NEAR(find(v, "accel.x.bias").value, 1000.0, 1e-9);
  EXPECT_NEAR(find(v, "accel.y.scale_error").value, 100.0, 1e-6);
  EXPECT_NEAR(find(v, "accel.z.misalign_x").value, 100.0, 1e-9);
  EXPECT_NEAR(find(v, "accel.z.misalign_y").value, 0.0, 1e-12);
  EXPECT_NEAR(find(v, "gyro.y.bias").value, 0.1, 1e-12);
  EXPECT_NEAR(find(v, "gyro.z.scale_error").value, -250.0, 1e-6);
  EXPECT_NEAR(find(v, "gyro.x.misalign_y").value, -100.0, 1e-9);
  EXPECT_NEAR(find(v, "gyro.y.g_sens_z").value, 0.05, 1e-12);
  // Everything else stays zero.
  int nonzero = 0;
  for (const EngineeringValue& e : v) nonzero += std::abs(e.value) > 1e-9 ? 1 : 0;
  EXPECT_EQ(nonzero, 7);
  // A 1 mg bias really reads as 1 mg after the inverse model at zero specific force.
  const CountRates zero = c.count_rates({});
  EXPECT_NEAR(c.accel.scale_matrix().inverse().row(0) * zero.accel, 1e-3 * units::kStandardGravity, 1e-15);
}

// The layout (coefficient_layout.hpp): its blocks tile the 33 values with no gap or overlap, and
// their element names and units are those engineering_values() reports, all distinct.
TEST(CoefficientLayout, BlocksTileTheVectorAndNameTheValues) {
  int next = 0;
  for (const ParameterBlock& b : coefficient_blocks::kAll) {
    EXPECT_EQ(b.offset, next) << b.prefix << "." << b.quantity;
    EXPECT_GT(b.size(), 0);
    next = b.end();
  }
  EXPECT_EQ(next, kCoefficientCount);
  const std::vector<EngineeringValue> v = engineering_values(CoefficientSet::ideal());
  const std::vector<std::string> names = element_names(coefficient_blocks::kAll);
  ASSERT_EQ(names.size(), v.size());
  for (const ParameterBlock& b : coefficient_blocks::kAll)
    for (int k = 0; k < b.size(); ++k) {
      const auto i = static_cast<std::size_t>(b.offset + k);
      EXPECT_EQ(names[i], v[i].name);
      EXPECT_EQ(std::string(b.unit), v[i].unit) << v[i].name;
    }
  for (std::size_t i = 0; i < names.size(); ++i)
    for (std::size_t j = i + 1; j < names.size(); ++j) EXPECT_NE(names[i], names[j]);
  EXPECT_EQ(coefficient_blocks::kAccelMisalignment.element_name(2), "accel.y.misalign_x");
  EXPECT_EQ(coefficient_blocks::kGyroGSensitivity.element_name(5), "gyro.y.g_sens_z");
}

// CoefficientSet → values → CoefficientSet returns the set to rounding: every element within a few
// ulp (the misalignments pass through asin and sin, the diagonal of a unit row through √(1 − Σ)).
// The set is first put into the chart's image (rows rebuilt from their components), where the
// round trip is defined.
TEST(CoefficientLayout, ValuesRoundTripToRounding) {
  std::mt19937_64 rng(1618);
  constexpr double kUlp = 4.0 * std::numeric_limits<double>::epsilon();
  auto close = [&](const auto& a, const auto& b, double magnitude) {
    return ((a - b).array().abs() <= kUlp * magnitude).all();
  };
  for (int k = 0; k < 500; ++k) {
    const std::array<double, kCoefficientCount> v0 = coefficient_values(random_set(rng));
    const CoefficientSet c = coefficients_from_values(v0.data(), NominalScales{});
    const std::array<double, kCoefficientCount> v = coefficient_values(c);
    const CoefficientSet d = coefficients_from_values(v.data(), NominalScales{});
    EXPECT_TRUE(close(d.accel.bias, c.accel.bias, c.accel.bias.cwiseAbs().maxCoeff())) << k;
    EXPECT_TRUE(close(d.accel.scale, c.accel.scale, c.accel.scale.maxCoeff())) << k;
    EXPECT_TRUE(close(d.accel.axes, c.accel.axes, 1.0)) << k;
    EXPECT_TRUE(close(d.gyro.bias, c.gyro.bias, c.gyro.bias.cwiseAbs().maxCoeff())) << k;
    EXPECT_TRUE(close(d.gyro.g_sensitivity, c.gyro.g_sensitivity, c.gyro.g_sensitivity.cwiseAbs().maxCoeff())) << k;
    EXPECT_TRUE(close(d.gyro.scale, c.gyro.scale, c.gyro.scale.maxCoeff())) << k;
    EXPECT_TRUE(close(d.gyro.axes, c.gyro.axes, 1.0)) << k;
    for (std::size_t i = 0; i < v.size(); ++i) EXPECT_NEAR(v[i], v0[i], 1e-12 * std::max(1.0, std::abs(v0[i]))) << i;
  }
}

// The templated model with double is the forward model as it was written before (n_a = k0 + K f,
// K = diag(Ka) Ua; n_g = Kg ∘ (d0 + Dg f + Ug ω)) on random coefficient sets and random
// orientations, to rounding: within 8 ulp of the sum of the terms' magnitudes, element by element
// (the two forms round differently, and the terms partly cancel). Over a window it is that model
// integrated, and it is generic in the scalar (long double here, ceres::Jet in the full fit).
TEST(SensorModel, TemplatedModelEqualsTheFormerForwardModel) {
  std::mt19937_64 rng(4242);
  std::uniform_real_distribution<double> angle(0.0, kTwoPi), incl(0.0, kPi);
  std::normal_distribution<double> gauss(0.0, 1.0);
  constexpr double kUlps = 8.0 * std::numeric_limits<double>::epsilon();
  auto within = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& magnitude, double ulps) {
    return ((a - b).array().abs() <= ulps * magnitude.array()).all();
  };
  Site site;
  site.latitude = 30.67 * units::kDeg;
  for (int k = 0; k < 1000; ++k) {
    const CoefficientSet c = random_set(rng);
    BodyMotion m = static_motion(body_to_ned({angle(rng), incl(rng), angle(rng)}), site.specific_force_ned(),
                                 site.earth_rate());
    if (k % 2 == 1)
      for (int j = 0; j < 3; ++j) m.rate[j] += 0.35 * gauss(rng);  // turning, up to ~20°/s
    const Eigen::Vector3d f = m.specific_force, w = m.rate;
    const CountRates r = c.count_rates(m);
    const Eigen::Vector3d na = c.accel.bias + c.accel.scale_matrix() * f;
    const Eigen::Vector3d ng = c.gyro.scale.cwiseProduct(c.gyro.bias + c.gyro.g_sensitivity * f + c.gyro.axes * w);
    const Eigen::Vector3d ma = c.accel.bias.cwiseAbs() + c.accel.scale_matrix().cwiseAbs() * f.cwiseAbs();
    const Eigen::Vector3d mg = c.gyro.scale.cwiseProduct(c.gyro.bias.cwiseAbs() + c.gyro.g_sensitivity.cwiseAbs() * f.cwiseAbs() +
                                                         c.gyro.axes.cwiseAbs() * w.cwiseAbs());
    EXPECT_TRUE(within(r.accel, na, ma, kUlps)) << k << ": " << (r.accel - na).transpose();
    EXPECT_TRUE(within(r.gyro, ng, mg, kUlps)) << k << ": " << (r.gyro - ng).transpose();
    const double dt = 0.1;
    const CountRates win = c.window_counts(f * dt, w * dt, dt);
    EXPECT_TRUE(within(win.accel, r.accel * dt, ma * dt, kUlps)) << k;
    EXPECT_TRUE(within(win.gyro, r.gyro * dt, mg * dt, kUlps)) << k;
    const std::array<double, kCoefficientCount> v = coefficient_values(c);
    std::array<long double, kCoefficientCount> vl{};
    for (std::size_t i = 0; i < v.size(); ++i) vl[i] = v[i];
    const CoefficientSetT<long double> cl = coefficients_from_values(vl.data(), c.nominal);
    const CountRatesT<long double> rl = cl.count_rates({f.cast<long double>(), w.cast<long double>()});
    // The long-double set is rebuilt from the values, so it differs from c by the round trip (≤ 1e-12).
    EXPECT_TRUE(within(rl.accel.cast<double>(), r.accel, ma, 1e-12)) << k;
    EXPECT_TRUE(within(rl.gyro.cast<double>(), r.gyro, mg, 1e-12)) << k;
  }
}

TEST(SensorModel, FromEngineeringValuesRejectsBadInput) {
  std::vector<EngineeringValue> v = engineering_values(CoefficientSet::ideal());
  std::swap(v[1], v[2]);  // right units, wrong order
  try {
    from_engineering_values(v);
    FAIL() << "values out of order were taken";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), "from_engineering_values: value 1 is accel.z.bias, expected accel.y.bias");
  }
  std::swap(v[1], v[2]);
  v[0].unit = "mg";
  EXPECT_THROW(from_engineering_values(v), std::invalid_argument);
  v.pop_back();
  EXPECT_THROW(from_engineering_values(v), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// positions

TEST(Positions, ParseToStringRoundTripAndUpVector) {
  const UpAxis all[] = {UpAxis::PlusX, UpAxis::PlusY, UpAxis::PlusZ, UpAxis::MinusX, UpAxis::MinusY, UpAxis::MinusZ};
  const char* names[] = {"+X", "+Y", "+Z", "-X", "-Y", "-Z"};
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(to_string(all[i]), names[i]);
    ASSERT_TRUE(parse_up_axis(names[i]).has_value());
    EXPECT_EQ(*parse_up_axis(to_string(all[i])), all[i]);
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[i % 3] = i < 3 ? 1.0 : -1.0;
    EXPECT_EQ(up_vector(all[i]), e);
    EXPECT_EQ(axis_index(all[i]), i % 3);
    EXPECT_EQ(axis_sign(all[i]), i < 3 ? 1 : -1);
  }
  EXPECT_EQ(parse_up_axis("-y"), UpAxis::MinusY);
  EXPECT_EQ(parse_up_axis("+z"), UpAxis::PlusZ);
  for (const char* bad : {"", "X", "+", "+W", "*X", "++", "+X ", " +X", "+XY"})
    EXPECT_FALSE(parse_up_axis(bad).has_value()) << bad;
}

// ---------------------------------------------------------------------------------------------
// noise model

TEST(NoiseModel, AllanVarianceTerms) {
  const double c_b = 2.0 * std::log(2.0) / kPi;  // 0.441271...
  GyroNoise q;
  q.quantization = 2e-6;
  EXPECT_NEAR(allan_variance(q, 1.0), 3.0 * 4e-12, 1e-24);
  EXPECT_NEAR(allan_variance(q, 10.0), 3.0 * 4e-12 / 100.0, 1e-26);
  GyroNoise n;
  n.angle_random_walk = 3e-5;
  EXPECT_NEAR(allan_variance(n, 1.0), 9e-10, 1e-22);
  EXPECT_NEAR(allan_variance(n, 100.0), 9e-12, 1e-24);
  GyroNoise b;
  b.bias_instability = 1e-7;
  EXPECT_NEAR(allan_variance(b, 1.0), 0.4412712003053032 * 1e-14, 1e-27);
  EXPECT_NEAR(allan_variance(b, 1000.0), c_b * 1e-14, 1e-27);
  GyroNoise k;
  k.rate_random_walk = 1e-8;
  EXPECT_NEAR(allan_variance(k, 300.0), 1e-16 * 100.0, 1e-28);
  GyroNoise r;
  r.rate_ramp = 2e-9;
  EXPECT_NEAR(allan_variance(r, 10.0), 4e-18 * 100.0 / 2.0, 1e-30);
  // All terms add.
  GyroNoise all{2e-6, 3e-5, 1e-7, 1e-8, 2e-9};
  const double tau = 20.0;
  EXPECT_NEAR(allan_variance(all, tau),
              3 * 4e-12 / 400 + 9e-10 / 20 + c_b * 1e-14 + 1e-16 * 20 / 3 + 4e-18 * 400 / 2, 1e-22);
  AccelNoise a{1e-4, 5e-5};
  EXPECT_NEAR(allan_variance(a, 4.0), 1e-8 / 4 + c_b * 2.5e-9, 1e-20);
}

}  // namespace
