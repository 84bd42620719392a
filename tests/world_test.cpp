// Tests of the simulated world: the forward model at rest, stand poses, turns, determinism,
// quantization, and the statistics of the noise sources against the Allan parameters.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cstdio>
#include <string>
#include <cmath>
#include <random>
#include <vector>

#include "fogcal/model/attitude.hpp"
#include "fogcal/model/earth.hpp"
#include "fogcal/model/noise_model.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/noise_source.hpp"
#include "fogcal/sim/world.hpp"

namespace {

using namespace fogcal;
using model::rot_y;
using model::rot_z;
using model::UpAxis;
using sim::World;
using sim::WorldConfig;
constexpr double kPi = units::kPi;
constexpr double kTwoPi = 2.0 * units::kPi;
constexpr UpAxis kAllUp[] = {UpAxis::PlusX, UpAxis::PlusY, UpAxis::PlusZ,
                             UpAxis::MinusX, UpAxis::MinusY, UpAxis::MinusZ};

/// A noise-free, untilted, exactly positioning 3-axis stand at the bench site with random (but
/// fixed) true coefficients.
WorldConfig clean_config(std::uint64_t seed = 5) {
  WorldConfig w;
  w.seed = seed;
  w.site.latitude = 30.67 * units::kDeg;
  w.site.height = 500.0;
  w.stand.axis_count = 3;
  w.stand.north_offset = 1.2345;
  w.stand.tilt = 0.0;
  w.stand.positioning_error = 0.0;
  std::mt19937_64 rng(seed * 7919 + 1);
  w.probe.coefficients = sim::random_coefficients(rng);
  w.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::None);
  return w;
}

/// Run frames until the stand has stopped; returns how many were taken.
int settle(World& w) {
  int n = 0;
  while (w.moving()) {
    w.next_frame();
    ++n;
  }
  return n;
}

struct Counts {
  Eigen::Vector3d accel, gyro;
};

/// The forward model's counts over one period dt for a tool at rest with matrix c.
Counts expected_static_counts(const WorldConfig& cfg, const Eigen::Matrix3d& c, double dt) {
  const double g = model::normal_gravity(cfg.site.latitude, cfg.site.height);
  model::BodyMotion m;
  m.specific_force = c.transpose() * Eigen::Vector3d(0.0, 0.0, -g);
  m.rate = c.transpose() * model::earth_rate_ned(cfg.site.latitude);
  const model::CountRates r = cfg.probe.coefficients.count_rates(m);
  return {r.accel * dt, r.gyro * dt};
}

// ---------------------------------------------------------------------------------------------

TEST(World, StaticFramesEqualForwardModel) {
  const WorldConfig cfg = clean_config();
  struct Pose {
    double az, inc, tf;
  };
  std::vector<Pose> poses = {{0.0, 0.0, 0.0}, {0.3, kPi / 2, 0.0}, {2.0, 1.1, 4.0}, {5.5, kPi, 1.0}};
  for (UpAxis up : kAllUp) poses.push_back({0.7, sim::stand_pose_for(up).inclination, sim::stand_pose_for(up).toolface});
  for (const Pose& p : poses) {
    World w(cfg);
    w.move_to(sim::kAzimuth, p.az);
    w.move_to(sim::kInclination, p.inc);
    w.move_to(sim::kToolface, p.tf);
    const int moving_frames = settle(w);
    EXPECT_EQ(moving_frames > 0, p.az != 0.0 || p.inc != 0.0 || p.tf != 0.0);
    EXPECT_DOUBLE_EQ(w.encoder(sim::kAzimuth), p.az);
    EXPECT_DOUBLE_EQ(w.encoder(sim::kInclination), p.inc);
    EXPECT_DOUBLE_EQ(w.encoder(sim::kToolface), p.tf);
    // Pose built independently of the world's own chain.
    const Eigen::Matrix3d c = rot_z(cfg.stand.north_offset + p.az) * rot_y(p.inc) * rot_z(p.tf);
    EXPECT_LT((w.body_to_ned() - c).norm(), 1e-14);
    const double dt = w.sample_period();
    EXPECT_EQ(dt, 0.1);
    const Counts e = expected_static_counts(cfg, c, dt);
    for (int k = 0; k < 20; ++k) {
      const sim::Frame f = w.next_frame();
      EXPECT_EQ(f.sequence, static_cast<std::uint64_t>(moving_frames + k));
      EXPECT_NEAR(f.time, (moving_frames + k + 1) * dt, 1e-12);
      EXPECT_EQ(f.temperature, cfg.probe.temperature);
      // "Exactly" up to floating-point rounding of a differently ordered product: accel counts are
      // ~1e4 per frame, so 1e-12 relative is ~1e-8 counts; gyro counts are ~15 with a bias part of
      // ~0.1 count, so 1e-10 counts is far below any modelling term.
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(f.accel_counts[i], e.accel[i], 1e-12 * e.accel.norm()) << i;
        EXPECT_NEAR(f.gyro_counts[i], e.gyro[i], 1e-10) << i;
      }
    }
  }
}

TEST(World, StandPoseAndFixtureMountPutUpAxisUp) {
  const Eigen::Vector3d up_ned(0.0, 0.0, -1.0);
  for (UpAxis up : kAllUp) {
    SCOPED_TRACE(model::to_string(up));
    const Eigen::Vector3d u = model::up_vector(up);
    // Three-axis stand: drive inclination and toolface to the pose; azimuth does not matter.
    for (double az : {0.0, 2.5}) {
      WorldConfig cfg = clean_config();
      World w(cfg);
      const sim::StandPose p = sim::stand_pose_for(up);
      w.move_to(sim::kAzimuth, az);
      w.move_to(sim::kInclination, p.inclination);
      w.move_to(sim::kToolface, p.toolface);
      settle(w);
      EXPECT_LT((w.body_to_ned() * u - up_ned).norm(), 1e-14);
    }
    // Single-axis table: the hand-mounted fixture.
    const Eigen::Matrix3d m = sim::fixture_mount_for(up);
    EXPECT_EQ(m, m.array().round().matrix());  // a signed permutation
    EXPECT_EQ(m * m.transpose(), Eigen::Matrix3d::Identity());
    EXPECT_EQ(m.determinant(), 1.0);
    WorldConfig cfg = clean_config();
    cfg.stand.axis_count = 1;
    World w(cfg);
    w.mount(up);
    w.move_to(sim::kAzimuth, 1.0);
    settle(w);
    EXPECT_LT((w.body_to_ned() * u - up_ned).norm(), 1e-14);
    // Not trivially: the opposite axis points down.
    EXPECT_LT((w.body_to_ned() * (-u) + up_ned).norm(), 1e-14);
    EXPECT_THROW(w.move_to(sim::kInclination, 0.5), std::invalid_argument);
  }
}

// ---------------------------------------------------------------------------------------------

/// Independent trapezoidal profile of a move by `delta` starting at t0.
struct Trapezoid {
  double t0, delta, rate, accel;
  double t_acc() const { return std::min(rate / accel, std::sqrt(std::abs(delta) / accel)); }
  double peak() const { return accel * t_acc(); }
  double t_flat() const { return (std::abs(delta) - peak() * t_acc()) / peak(); }
  double duration() const { return 2.0 * t_acc() + t_flat(); }
  double angle(double t) const {
    const double s = t - t0, ta = t_acc(), tf = t_flat(), sg = delta < 0 ? -1.0 : 1.0;
    if (s <= 0) return 0.0;
    if (s <= ta) return sg * 0.5 * accel * s * s;
    if (s <= ta + tf) return sg * (0.5 * accel * ta * ta + peak() * (s - ta));
    if (s <= duration()) {
      const double r = duration() - s;
      return sg * (std::abs(delta) - 0.5 * accel * r * r);
    }
    return delta;
  }
};

/// ∫ f(t) dt over [a, b] by composite 5-point Gauss-Legendre (exact to ~1e-16 for smooth f).
template <class F>
Eigen::Vector3d integrate(F f, double a, double b, int pieces) {
  static const double x[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640, 0.9061798459386640};
  static const double wt[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665, 0.2369268850561891,
                               0.2369268850561891};
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const double h = (b - a) / pieces;
  for (int p = 0; p < pieces; ++p) {
    const double mid = a + (p + 0.5) * h;
    for (int k = 0; k < 5; ++k) sum += 0.5 * h * wt[k] * f(mid + 0.5 * h * x[k]);
  }
  return sum;
}

/// A ±2π relative move of one stand axis, from standstill to standstill, with the probe at the
/// pose that puts `up` up. Gyro bias and g-sensitivity are zeroed so that only the turn and the
/// earth rate remain; scale factors and axis misalignments stay random.
void check_full_turn(int axis, UpAxis up, double delta,
                     const Eigen::Matrix3d& mount = Eigen::Matrix3d::Identity()) {
  SCOPED_TRACE("axis " + std::to_string(axis) + " " + model::to_string(up) + (delta > 0 ? " +360" : " -360"));
  WorldConfig cfg = clean_config(11);
  cfg.probe.coefficients.gyro.bias.setZero();
  cfg.probe.coefficients.gyro.g_sensitivity.setZero();
  const model::CoefficientSet& cs = cfg.probe.coefficients;
  World w(cfg);
  w.mount_matrix(mount);
  const sim::StandPose pose = sim::stand_pose_for(up);
  const double az0 = 0.4;
  w.move_to(sim::kAzimuth, az0);
  w.move_to(sim::kInclination, pose.inclination);
  w.move_to(sim::kToolface, pose.toolface);
  settle(w);
  const double dt = w.sample_period();
  const double t_begin = w.time();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int k = 0; k < 5; ++k) sum += w.next_frame().gyro_counts;  // standstill before
  const double rate = 10.0 * units::kDeg, accel = 5.0 * units::kDeg;
  const double t_start = w.time();
  w.move_by(axis, delta, rate, accel);
  ASSERT_TRUE(w.moving());
  int frames = 0;
  while (w.moving()) {
    sum += w.next_frame().gyro_counts;
    ++frames;
  }
  const double t_stop = w.time();
  for (int k = 0; k < 5; ++k) sum += w.next_frame().gyro_counts;  // standstill after
  const double t_end = w.time();

  // Duration of a trapezoid that reaches its peak rate: |Δ|/rate + rate/accel (here 38 s).
  const Trapezoid tr{t_start, delta, rate, accel};
  const double duration = std::abs(delta) / rate + rate / accel;
  EXPECT_NEAR(tr.duration(), duration, 1e-12);
  EXPECT_GE(t_stop - t_start, duration - 1e-9);
  EXPECT_LT(t_stop - t_start, duration + dt + 1e-9);
  EXPECT_EQ(frames, static_cast<int>(std::ceil(duration / dt - 1e-9)));
  const double start_angle[3] = {az0, pose.inclination, pose.toolface};
  EXPECT_NEAR(w.encoder(axis), start_angle[axis] + delta, 1e-12);

  // Expected: the turn about the moving axis as seen in the body (azimuth: the table's down axis,
  // i.e. −up; inclination: the table y axis seen through the toolface turn; toolface: body z),
  // plus the earth rate integrated along the independently rebuilt attitude history.
  auto attitude = [&](double t) -> Eigen::Matrix3d {
    double a[3] = {az0, pose.inclination, pose.toolface};
    a[axis] += tr.angle(t);
    return rot_z(cfg.stand.north_offset + a[0]) * rot_y(a[1]) * rot_z(a[2]) * mount;
  };
  const Eigen::Vector3d axis_body[3] = {
      (rot_y(pose.inclination) * rot_z(pose.toolface) * mount).transpose() * Eigen::Vector3d::UnitZ(),
      (rot_z(pose.toolface) * mount).transpose() * Eigen::Vector3d::UnitY(),
      mount.transpose() * Eigen::Vector3d::UnitZ()};
  if (mount == Eigen::Matrix3d::Identity()) {
    EXPECT_LT((axis_body[0] + model::up_vector(up)).norm(), 1e-15);
  }
  const Eigen::Vector3d w_n = model::earth_rate_ned(cfg.site.latitude);
  auto earth_b = [&](double t) -> Eigen::Vector3d { return attitude(t).transpose() * w_n; };
  const double knots[] = {t_begin, t_start, t_start + tr.t_acc(), t_start + tr.t_acc() + tr.t_flat(),
                          t_start + tr.duration(), t_end};
  Eigen::Vector3d earth = Eigen::Vector3d::Zero();
  for (int s = 0; s + 1 < 6; ++s) earth += integrate(earth_b, knots[s], knots[s + 1], 400);
  const Eigen::Vector3d angle_b = axis_body[axis] * delta + earth;
  const Eigen::Vector3d expected = cs.gyro.scale.asDiagonal() * (cs.gyro.axes * angle_b);
  const double scale = cs.nominal.gyro.maxCoeff() * kTwoPi;  // ≈1.3e7 counts
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sum[i], expected[i], 1e-9 * scale) << i;
  // The earth-rate part (hundreds to thousands of counts, vs the 1.3e-2 count tolerance) is really
  // in there: without it the check fails.
  const Eigen::Vector3d no_earth = cs.gyro.scale.asDiagonal() * (cs.gyro.axes * (axis_body[axis] * delta));
  EXPECT_GT((sum - no_earth).norm(), 100.0);
  // And the attitude is back where it started.
  EXPECT_LT((w.body_to_ned() - attitude(t_begin)).norm(), 1e-12);
}

TEST(World, FullTurnIntegratesToTurnPlusEarthRate) {
  for (UpAxis up : {UpAxis::PlusZ, UpAxis::MinusX, UpAxis::PlusY})
    for (double delta : {kTwoPi, -kTwoPi}) check_full_turn(sim::kAzimuth, up, delta);
}

TEST(World, FullTurnOfInclinationAndToolfaceAxes) {
  for (int axis : {sim::kInclination, sim::kToolface})
    for (UpAxis up : {UpAxis::MinusZ, UpAxis::PlusX, UpAxis::MinusY})
      for (double delta : {kTwoPi, -kTwoPi}) check_full_turn(axis, up, delta);
  // A fixture mounted on the toolface axis (body to stand top not the identity).
  for (int axis : {sim::kAzimuth, sim::kInclination, sim::kToolface})
    check_full_turn(axis, UpAxis::PlusX, kTwoPi, sim::fixture_mount_for(UpAxis::MinusY));
}

// ---------------------------------------------------------------------------------------------

WorldConfig default_noise_config(std::uint64_t seed) {
  sim::WorldOptions o;
  o.seed = seed;
  o.noise = sim::NoisePreset::Default;
  return sim::random_world(o);
}

TEST(World, DeterministicForSeed) {
  const WorldConfig cfg = default_noise_config(42);
  World a(cfg), b(cfg);
  WorldConfig other = cfg;
  other.seed = 43;  // same world, other noise
  World c(other);
  for (World* w : {&a, &b, &c}) w->move_by(sim::kAzimuth, kTwoPi, 0.3, 0.2);
  int differ = 0;
  for (int k = 0; k < 500; ++k) {
    const sim::Frame fa = a.next_frame(), fb = b.next_frame(), fc = c.next_frame();
    ASSERT_EQ(fa.gyro_counts, fb.gyro_counts) << k;
    ASSERT_EQ(fa.accel_counts, fb.accel_counts) << k;
    ASSERT_EQ(fa.temperature, fb.temperature) << k;
    ASSERT_EQ(fa.time, fb.time);
    if (fa.gyro_counts != fc.gyro_counts || fa.accel_counts != fc.accel_counts) ++differ;
  }
  // Integer counts can coincide by chance in a frame, not in most of them.
  EXPECT_GT(differ, 400);
}

TEST(World, QuantizedCountsAreIntegersNearRealSum) {
  const WorldConfig noisy = default_noise_config(3);
  WorldConfig clean = noisy;
  clean.probe.noise = sim::ProbeNoise::preset(sim::NoisePreset::None);
  World a(noisy), b(clean);
  const int n = 1000;
  Eigen::Vector3d ga = Eigen::Vector3d::Zero(), gb = ga, aa = ga, ab = ga;
  for (int k = 0; k < n; ++k) {
    const sim::Frame fa = a.next_frame(), fb = b.next_frame();
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(fa.gyro_counts[i], std::floor(fa.gyro_counts[i]));
      EXPECT_EQ(fa.accel_counts[i], std::floor(fa.accel_counts[i]));
    }
    ga += fa.gyro_counts, gb += fb.gyro_counts, aa += fa.accel_counts, ab += fb.accel_counts;
  }
  // Noise of the sum over T = n Δt = 100 s, in counts. Gyro: ARW N√T, rate random walk K T^1.5/√3,
  // flicker bounded by T·σ_flicker with σ² = 11 stages × B² ln3/π (noise_source.cpp). Accel:
  // white w√T and the same flicker bound. Allowed: 1 count of carry + 6σ.
  const double t = n * 0.1;
  const double stages = 11.0;
  for (int i = 0; i < 3; ++i) {
    const model::GyroNoise& g = noisy.probe.noise.gyro[i];
    const model::AccelNoise& ac = noisy.probe.noise.accel[i];
    const double flick_g = t * g.bias_instability * std::sqrt(stages * std::log(3.0) / kPi);
    const double sg = std::sqrt(g.angle_random_walk * g.angle_random_walk * t +
                                g.rate_random_walk * g.rate_random_walk * t * t * t / 3.0 + flick_g * flick_g) *
                      noisy.probe.coefficients.gyro.scale[i];
    const double flick_a = t * ac.bias_instability * std::sqrt(stages * std::log(3.0) / kPi);
    const double sa =
        std::sqrt(ac.white * ac.white * t + flick_a * flick_a) * noisy.probe.coefficients.accel.scale[i];
    EXPECT_LT(std::abs(ga[i] - gb[i]), 1.0 + 6.0 * sg) << i;
    EXPECT_LT(std::abs(aa[i] - ab[i]), 1.0 + 6.0 * sa) << i;
    EXPECT_GT(std::abs(ga[i] - gb[i]) + std::abs(aa[i] - ab[i]), 0.0);  // noise is present
  }
}

TEST(World, QuantizationCarriesRemainder) {
  // Noise-free but quantized: Σ integer counts = Σ real counts + r0 − r_n with r ∈ [0, 1), so the
  // cumulative sums stay within one count of each other at every frame, forever.
  WorldConfig real_cfg = clean_config(8);
  WorldConfig quant_cfg = real_cfg;
  quant_cfg.probe.noise.quantize = true;
  World q(quant_cfg), r(real_cfg);
  for (World* w : {&q, &r}) {
    w->move_to(sim::kInclination, 2.0);  // some gyro channels negative
    w->move_to(sim::kToolface, 1.0);
  }
  Eigen::Vector3d cq_g = Eigen::Vector3d::Zero(), cr_g = cq_g, cq_a = cq_g, cr_a = cq_g;
  double worst = 0.0;
  int fractional = 0;
  bool negative = false;
  for (int k = 0; k < 20000; ++k) {
    const sim::Frame fq = q.next_frame(), fr = r.next_frame();
    cq_g += fq.gyro_counts, cr_g += fr.gyro_counts, cq_a += fq.accel_counts, cr_a += fr.accel_counts;
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(fq.gyro_counts[i], std::floor(fq.gyro_counts[i]));
      ASSERT_EQ(fq.accel_counts[i], std::floor(fq.accel_counts[i]));
      if (fr.gyro_counts[i] != std::floor(fr.gyro_counts[i])) ++fractional;
      negative = negative || fr.gyro_counts[i] < 0.0;
      // 1e-6 count of slack for the rounding of ~1e8-count running sums.
      ASSERT_LT(std::abs(cq_g[i] - cr_g[i]), 1.0 + 1e-6) << "frame " << k << " gyro " << i;
      ASSERT_LT(std::abs(cq_a[i] - cr_a[i]), 1.0 + 1e-6) << "frame " << k << " accel " << i;
      worst = std::max({worst, std::abs(cq_g[i] - cr_g[i]), std::abs(cq_a[i] - cr_a[i])});
    }
  }
  EXPECT_GT(fractional, 1000);  // the real counts are really fractional
  EXPECT_TRUE(negative);
  EXPECT_GT(worst, 0.1);        // and the quantized ones really differ from them
}

// ---------------------------------------------------------------------------------------------
// Noise statistics. Per-frame angle errors are taken from a static world with ideal coefficients,
// as counts / K minus the noise-free counts / K.

struct ErrorRecord {
  std::array<std::vector<double>, 3> gyro;  // rad per frame
};

ErrorRecord record_gyro_errors(const sim::ProbeNoise& noise, std::uint64_t seed, int frames) {
  WorldConfig cfg = clean_config(seed);
  cfg.seed = seed;
  cfg.probe.coefficients = model::CoefficientSet::ideal();
  cfg.probe.noise = noise;
  World w(cfg);
  const Counts e = expected_static_counts(cfg, w.body_to_ned(), w.sample_period());
  ErrorRecord r;
  for (auto& v : r.gyro) v.reserve(frames);
  for (int k = 0; k < frames; ++k) {
    const sim::Frame f = w.next_frame();
    for (int i = 0; i < 3; ++i)
      r.gyro[i].push_back((f.gyro_counts[i] - e.gyro[i]) / cfg.probe.coefficients.gyro.scale[i]);
  }
  return r;
}

TEST(WorldNoise, AngleRandomWalkPerFrameStd) {
  sim::ProbeNoise noise;
  const double n_deg_rth[3] = {0.009, 0.006, 0.005};  // Table 1
  for (int i = 0; i < 3; ++i) noise.gyro[i].angle_random_walk = n_deg_rth[i] * units::kDegPerRootHour;
  const int n = 100000;
  const ErrorRecord r = record_gyro_errors(noise, 17, n);
  const double dt = 0.1;
  for (int i = 0; i < 3; ++i) {
    const double sigma = noise.gyro[i].angle_random_walk * std::sqrt(dt);
    double mean = 0.0;
    for (double x : r.gyro[i]) mean += x;
    mean /= n;
    double var = 0.0, lag1 = 0.0;
    for (int k = 0; k < n; ++k) var += (r.gyro[i][k] - mean) * (r.gyro[i][k] - mean);
    for (int k = 1; k < n; ++k) lag1 += (r.gyro[i][k] - mean) * (r.gyro[i][k - 1] - mean);
    var /= (n - 1);
    const double sd = std::sqrt(var);
    // Gaussian white samples: (n−1)s²/σ² ~ χ²(n−1), so s/σ has relative standard error 1/√(2n)
    // = 0.22 %; allow 5 of those (1.1 %). The mean has standard error σ/√n, lag-1 correlation 1/√n.
    const double rel_se = 1.0 / std::sqrt(2.0 * n);
    std::printf("ARW axis %d: std/(N sqrt(dt)) = %.5f (bound ±%.4f)\n", i, sd / sigma, 5 * rel_se);
    EXPECT_NEAR(sd / sigma, 1.0, 5.0 * rel_se) << i;
    EXPECT_LT(std::abs(mean), 5.0 * sigma / std::sqrt(double(n))) << i;
    EXPECT_LT(std::abs(lag1 / (var * (n - 1))), 5.0 / std::sqrt(double(n))) << i;
  }
}

TEST(WorldNoise, RateRandomWalkVarianceGrowsAsK2T) {
  model::GyroNoise g;
  g.rate_random_walk = 0.01 * units::kDegPerHourPow1_5;
  const double dt = 0.1, k2 = g.rate_random_walk * g.rate_random_walk;
  const int sources = 10000, frames = 1000;  // T = 100 s
  sim::Rng rng(123);
  std::vector<sim::GyroNoiseSource> src;
  src.reserve(sources);
  for (int s = 0; s < sources; ++s) src.emplace_back(g, dt, rng);
  const int checkpoints[] = {249, 499, frames - 1};
  double sum[3] = {0, 0, 0}, sum2[3] = {0, 0, 0};
  for (int s = 0; s < sources; ++s) {
    int c = 0;
    for (int k = 0; k < frames; ++k) {
      const double rate = src[s].next(rng) / dt;  // mean rate over frame k
      if (c < 3 && k == checkpoints[c]) {
        sum[c] += rate;
        sum2[c] += rate * rate;
        ++c;
      }
    }
  }
  for (int c = 0; c < 3; ++c) {
    // Frame k averages the walk over [k Δt, (k+1) Δt]: its variance is K² (T − Δt/2 + O(Δt)) with
    // T = (k+1) Δt, i.e. K²T to within 0.2 % at T ≥ 25 s. Across independent sources the sample
    // variance has relative standard error √(2/M) = 1.4 % for M = 10⁴; allow 5 of those + 0.2 %.
    const double t = (checkpoints[c] + 1) * dt;
    const double mean = sum[c] / sources;
    const double var = sum2[c] / sources - mean * mean;
    const double ratio = var / (k2 * t);
    std::printf("RRW T=%.0f s: var/(K^2 T) = %.4f (bound ±%.3f)\n", t, ratio, 5 * std::sqrt(2.0 / sources) + 0.002);
    EXPECT_NEAR(ratio, 1.0, 5.0 * std::sqrt(2.0 / sources) + 0.002) << t;
    EXPECT_LT(std::abs(mean), 5.0 * std::sqrt(k2 * t / sources)) << t;
  }
}

/// Overlapping Allan variance of per-sample angle errors x (rad per period dt) at τ = m dt.
double overlapping_avar(const std::vector<double>& increments, int m, double dt) {
  std::vector<double> x(increments.size() + 1, 0.0);  // angle
  double mean = 0.0;
  for (double v : increments) mean += v;
  mean /= static_cast<double>(increments.size());  // a constant rate does not change the AVAR
  for (std::size_t k = 0; k < increments.size(); ++k) x[k + 1] = x[k] + (increments[k] - mean);
  const std::size_t n = x.size();
  double s = 0.0;
  for (std::size_t k = 0; k + 2 * m < n; ++k) {
    const double d = x[k + 2 * m] - 2.0 * x[k + m] + x[k];
    s += d * d;
  }
  const double tau = m * dt;
  return s / (2.0 * tau * tau * static_cast<double>(n - 2 * m));
}

TEST(WorldNoise, BiasInstabilityAllanFloor) {
  sim::ProbeNoise noise;
  const double b_deg_h[3] = {0.02, 0.05, 0.01};
  for (int i = 0; i < 3; ++i) noise.gyro[i].bias_instability = b_deg_h[i] * units::kDegPerHour;
  const int frames = 200000, m = 1000, worlds = 4;  // 2e4 s records at 10 Hz, τ = 100 s
  const double dt = 0.1;
  // EDF of one overlapping-AVAR estimate for flicker FM (rate) noise, NIST SP 1065 Table 5 /
  // Howe-Allan-Barnes: edf = 5N²/(4m(N + 3m)) with N = frames + 1 angle points → ≈ 246 here. A
  // χ² variable with ν dof has relative std √(2/ν); averaging R independent records (4 worlds × 3
  // axes, each normalised by its own B²) gives √(2/(R·edf)) ≈ 2.6 %. Allow 4 of those (≈ 10 %).
  const double np = frames + 1.0;
  const double edf = 5.0 * np * np / (4.0 * m * (np + 3.0 * m));
  double ratio_sum = 0.0;
  int records = 0;
  for (int wld = 0; wld < worlds; ++wld) {
    const ErrorRecord r = record_gyro_errors(noise, 1000 + wld, frames);
    for (int i = 0; i < 3; ++i) {
      const double expected = model::allan_variance(noise.gyro[i], m * dt);
      EXPECT_NEAR(expected, 2.0 * std::log(2.0) / kPi * noise.gyro[i].bias_instability * noise.gyro[i].bias_instability,
                  1e-30);
      const double ratio = overlapping_avar(r.gyro[i], m, dt) / expected;
      std::printf("BI world %d axis %d: AVAR(100 s)/((2ln2/pi)B^2) = %.4f\n", wld, i, ratio);
      ratio_sum += ratio;
      ++records;
    }
  }
  const double mean_ratio = ratio_sum / records;
  const double bound = 4.0 * std::sqrt(2.0 / (records * edf));
  std::printf("BI mean ratio %.4f over %d records, edf/record %.0f, bound ±%.4f\n", mean_ratio, records, edf, bound);
  EXPECT_NEAR(mean_ratio, 1.0, bound);
}

// ---------------------------------------------------------------------------------------------

TEST(World, RandomCoefficientMagnitudes) {
  std::mt19937_64 rng(77);
  const int sets = 2000;
  double min_gb = 1e9, max_gb = 0.0, max_ab = 0.0;
  double ss_scale = 0.0, ss_mis = 0.0, ss_gs = 0.0;
  int n_scale = 0, n_mis = 0, n_gs = 0, neg_gb = 0;
  for (int s = 0; s < sets; ++s) {
    const model::CoefficientSet c = sim::random_coefficients(rng);
    for (const model::EngineeringValue& e : model::engineering_values(c)) {
      const double v = e.value;
      if (e.name.starts_with("gyro.") && e.name.ends_with(".bias")) {
        ASSERT_GE(std::abs(v), 0.1 - 1e-12) << e.name;
        ASSERT_LE(std::abs(v), 0.2 + 1e-12) << e.name;
        min_gb = std::min(min_gb, std::abs(v));
        max_gb = std::max(max_gb, std::abs(v));
        neg_gb += v < 0 ? 1 : 0;
      } else if (e.name.starts_with("accel.") && e.name.ends_with(".bias")) {
        ASSERT_LE(std::abs(v), 1000.0 + 1e-9) << e.name;
        max_ab = std::max(max_ab, std::abs(v));
      } else if (e.name.ends_with("scale_error")) {
        ss_scale += v * v, ++n_scale;
      } else if (e.name.find("misalign") != std::string::npos) {
        ss_mis += v * v, ++n_mis;
      } else if (e.name.find("g_sens") != std::string::npos) {
        ss_gs += v * v, ++n_gs;
      }
    }
  }
  // Uniform draws over the ranges: with 6000 of each, the extremes come within 1 % of the ends.
  EXPECT_LT(min_gb, 0.101);
  EXPECT_GT(max_gb, 0.199);
  EXPECT_GT(max_ab, 990.0);
  EXPECT_NEAR(neg_gb, 3 * sets / 2, 5 * std::sqrt(3.0 * sets / 4));  // signs are fair coins
  // Gaussian spreads ~100 ppm, ~100″, ~0.05 °/h/g: RMS of n draws has relative error 1/√(2n)
  // (≤ 0.9 % here); allow 5 of those.
  const double rms_scale = std::sqrt(ss_scale / n_scale), rms_mis = std::sqrt(ss_mis / n_mis),
               rms_gs = std::sqrt(ss_gs / n_gs);
  EXPECT_NEAR(rms_scale / 100.0, 1.0, 5.0 / std::sqrt(2.0 * n_scale));
  EXPECT_NEAR(rms_mis / 100.0, 1.0, 5.0 / std::sqrt(2.0 * n_mis));
  EXPECT_NEAR(rms_gs / 0.05, 1.0, 5.0 / std::sqrt(2.0 * n_gs));
}

}  // namespace
