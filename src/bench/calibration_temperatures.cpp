#include "fogcal/bench/calibration_temperatures.hpp"

#include <algorithm>
#include <limits>
#include <string>

namespace fogcal::bench {

CalibrationTemperatures calibration_temperatures(const RunStore& store, std::int64_t run) {
  CalibrationTemperatures t;
  double gyro_sum = 0.0, accel_sum = 0.0;
  t.gyro.min = t.accel.min = std::numeric_limits<double>::infinity();
  t.gyro.max = t.accel.max = -std::numeric_limits<double>::infinity();
  for (const StepRecord& s : store.steps(run))
    store.for_each_frame(run, s.index, -1, [&](const wire::probe::DataFrame& f) {
      const double g = f.gyro_temperature_degc(), a = f.accel_temperature_degc();
      gyro_sum += g;
      accel_sum += a;
      t.gyro.min = std::min(t.gyro.min, g);
      t.gyro.max = std::max(t.gyro.max, g);
      t.accel.min = std::min(t.accel.min, a);
      t.accel.max = std::max(t.accel.max, a);
      ++t.frames;
    });
  if (t.frames == 0) throw StoreError(store.path() + ": run " + std::to_string(run) + " has no frames to take the probe's temperature from");
  t.gyro.mean = gyro_sum / static_cast<double>(t.frames);
  t.accel.mean = accel_sum / static_cast<double>(t.frames);
  return t;
}

}  // namespace fogcal::bench
