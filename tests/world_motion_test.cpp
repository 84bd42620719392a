// The World's rate mode and stop (added for fogcal-sim's stand controller).
#include <gtest/gtest.h>

#include <cmath>

#include "fogcal/sim/world.hpp"

namespace fogcal::sim {
namespace {

TEST(WorldMotion, RunAtRampsHoldsAndStops) {
  WorldOptions o;
  o.noise = NoisePreset::None;
  o.positioning_error = 0.0;
  World w(random_world(o));
  const double deg = 3.14159265358979323846 / 180.0;
  w.run_at(kAzimuth, 10.0 * deg, 20.0 * deg);  // 0.5 s ramp
  for (int i = 0; i < 10; ++i) w.next_frame();  // 1 s
  EXPECT_TRUE(w.moving(kAzimuth));
  EXPECT_NEAR(w.velocity(kAzimuth), 10.0 * deg, 1e-12);
  EXPECT_NEAR(w.encoder(kAzimuth), (0.5 * 20.0 * 0.25 + 10.0 * 0.5) * deg, 1e-9);  // 2.5° + 5°
  // At constant rate the gyro z counts are the table rate (plus earth rate) times the scale.
  const Frame f = w.next_frame();
  const auto& c = w.config().probe.coefficients.gyro;
  EXPECT_NEAR(std::abs(f.gyro_counts.norm()), c.scale[2] * 10.0 * deg * 0.1, 0.01 * c.scale[2] * deg);
  w.stop(kAzimuth, 20.0 * deg);
  for (int i = 0; i < 6; ++i) w.next_frame();
  EXPECT_FALSE(w.moving(kAzimuth));
  EXPECT_EQ(w.velocity(kAzimuth), 0.0);
  EXPECT_FALSE(w.moving());
}

}  // namespace
}  // namespace fogcal::sim
