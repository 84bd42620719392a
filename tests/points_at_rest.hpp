#pragma once
// A check independent of the sequencer's own: the frames of every kept static point, as
// summarised, show the probe at rest. The default rest limit (0.5 °/s) is 2400 times the earth
// rate and a twentieth of the slowest move; a frame of a move in a point would be caught.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <variant>

#include "fogcal/bench/run_store.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::test {

inline void expect_points_at_rest(const bench::RunStore& store, std::int64_t id, double frame_period_s) {
  const double limit = 0.5 * units::kDeg * model::NominalScales::kSimulatedGyro * frame_period_s;  // counts per frame
  for (const bench::StepRecord& r : store.steps(id)) {
    if (!std::holds_alternative<calib::StaticPoint>(r.summary)) continue;
    std::size_t in_point = 0, turning = 0;
    store.for_each_frame(id, r.index, r.attempt, [&](const wire::probe::DataFrame& f) {
      if (f.sequence < r.first_sequence || f.sequence > r.last_sequence) return;
      ++in_point;
      for (std::size_t i = 0; i < 3; ++i)
        if (std::abs(f.gyro[i]) > limit) ++turning;
    });
    EXPECT_EQ(turning, 0u) << "step " << r.index + 1 << ": frames of a moving probe in a kept point";
    EXPECT_EQ(in_point, std::get<calib::StaticPoint>(r.summary).samples) << "step " << r.index + 1;
  }
}

}  // namespace fogcal::test
