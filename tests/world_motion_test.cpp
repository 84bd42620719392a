// The World's rate mode and stop (added for fogcal-sim's stand controller).
#include <gtest/gtest.h>

#include <cmath>

#include "fogcal/model/earth.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {
namespace {

TEST(WorldMotion, RunAtRampsHoldsAndStops) {
  WorldOptions o;
  o.noise = NoisePreset::None;
  o.positioning_error = 0.0;
  World w(random_world(o));
  const double deg = units::kDeg;
  w.run_at(kAzimuth, 10.0 * deg, 20.0 * deg);  // 0.5 s ramp
  for (int i = 0; i < 10; ++i) w.next_frame();  // 1 s
  EXPECT_TRUE(w.moving(kAzimuth));
  EXPECT_NEAR(w.velocity(kAzimuth), 10.0 * deg, 1e-12);
  EXPECT_NEAR(w.encoder(kAzimuth), (0.5 * 20.0 * 0.25 + 10.0 * 0.5) * deg, 1e-9);  // 2.5° + 5°
  // At constant rate the table turns about body z (inclination and toolface 0, no mount): the gyro
  // z counts are the table rate times the scale, up to the earth rate (|Ω| ≤ 7.3e-5 rad/s; the
  // bias ≤ 0.2 °/h and g-sensitivity · g ≈ 0.05 °/h are far below it). The x and y gyros see the
  // rate only through their misalignment (≈ 100″ ≈ 5e-4 rad, below 2e-3 rad at 4σ) and the earth rate.
  const Frame f = w.next_frame();
  const auto& c = w.config().probe.coefficients.gyro;
  const double dt = w.sample_period(), rate = 10.0 * deg;
  EXPECT_NEAR(f.gyro_counts.z(), c.scale[2] * rate * dt, c.scale[2] * 2.0 * model::kEarthRate * dt);
  for (int i = 0; i < 2; ++i)
    EXPECT_LT(std::abs(f.gyro_counts[i]), c.scale[i] * (2e-3 * rate + 2.0 * model::kEarthRate) * dt) << "gyro " << i;
  w.stop(kAzimuth, 20.0 * deg);
  for (int i = 0; i < 6; ++i) w.next_frame();
  EXPECT_FALSE(w.moving(kAzimuth));
  EXPECT_EQ(w.velocity(kAzimuth), 0.0);
  EXPECT_FALSE(w.moving());
}

}  // namespace
}  // namespace fogcal::sim
