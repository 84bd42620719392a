#include "fogcal/sim/in_process_bench.hpp"

#include <cmath>
#include <stdexcept>

namespace fogcal::sim {

namespace {

class Runner {
 public:
  Runner(World& world, calib::Observations& obs, const FrameObserver& observer)
      : w_(world), obs_(obs), observer_(observer) {}
  std::size_t step = 0;

  /// From now on the block temperature is `start` + `rate` · (t − now), rate in °C/s.
  void temperature_ramp(double start, double rate) {
    ramp_start_ = start;
    ramp_rate_ = rate;
    ramp_time_ = w_.time();
    w_.set_probe_temperature(start);
  }

  void operator()(const calib::RecordStep& s) {
    pose(s.up, s.heading);
    wait(s.settle);
    for (std::size_t k = 0; k < s.frames; ++k) frame(true);
  }

  /// A verification station: its frames reach the observer only (no observation).
  void operator()(const calib::StationStep& s) {
    if (w_.config().stand.axis_count != 3) throw std::invalid_argument("a verification station needs a 3-axis stand");
    w_.move_to(kInclination, s.inclination);
    w_.move_to(kToolface, s.toolface);
    w_.move_to(kAzimuth, s.azimuth);
    while (w_.moving()) frame(false);
    wait(s.settle);
    for (std::size_t k = 0; k < s.dwell_frames; ++k) frame(true);
  }

  void operator()(const calib::StaticStep& s) {
    pose(s.up, s.heading);
    wait(s.settle);
    calib::StaticAccumulator acc;
    calib::StaticPoint p;
    p.up = s.up;
    p.heading = s.heading;
    p.start_time = w_.time();
    p.encoder = encoders();
    for (std::size_t k = 0; k < s.dwell_frames; ++k) {
      const Frame f = frame(true);
      acc.add(w_.sample_period(), f.gyro_counts, f.accel_counts, f.temperature);
    }
    acc.finish(p);
    obs_.points.push_back(p);
  }

  void operator()(const calib::TurnStep& t) {
    pose(t.up, std::nullopt);
    wait(t.settle);
    const auto& dyn = w_.config().stand.dynamics[kAzimuth];
    const double rate = std::min(t.rate, dyn.max_rate), accel = std::min(t.accel, dyn.max_accel);
    // The window is the same number of frames for every turn of this size and profile, so that
    // bias and the vertical earth rate cancel between opposite turns (docs/model.md §Rate turns).
    const double d = std::abs(t.angle);
    const double t_acc = d < rate * rate / accel ? std::sqrt(d / accel) : rate / accel;
    const double motion = 2.0 * t_acc + std::max(0.0, (d - rate * rate / accel) / rate);
    const auto motion_frames = static_cast<std::size_t>(std::ceil(motion / w_.sample_period()));
    const std::size_t window = motion_frames + 2 * t.margin_frames + 1;

    calib::RateTurn r;
    r.up = t.up;
    r.start_time = w_.time();
    r.encoder = encoders();
    r.motion_start = static_cast<double>(t.margin_frames) * w_.sample_period();
    r.peak_rate = rate;
    r.accel = accel;
    const double start = w_.encoder(kAzimuth);
    double temperature_sum = 0.0;
    for (std::size_t k = 0; k < window; ++k) {
      if (k == t.margin_frames) w_.move_by(kAzimuth, t.angle, rate, accel);
      const Frame f = frame(true);
      r.gyro_counts += f.gyro_counts;
      r.accel_counts += f.accel_counts;
      temperature_sum += f.temperature;
    }
    r.temperature = temperature_sum / static_cast<double>(window);
    if (w_.moving()) throw std::logic_error("rate turn window ended before the stand stopped");
    r.samples = window;
    r.duration = static_cast<double>(window) * w_.sample_period();
    r.angle = w_.encoder(kAzimuth) - start;
    obs_.turns.push_back(r);
  }

 private:
  Frame frame(bool summarised) {
    if (ramp_rate_ != 0.0) w_.set_probe_temperature(ramp_start_ + ramp_rate_ * (w_.time() + 0.5 * w_.sample_period() - ramp_time_));
    const Frame f = w_.next_frame();
    if (observer_) observer_(step, f, summarised);
    return f;
  }

  void pose(model::UpAxis up, std::optional<double> heading) {
    if (w_.config().stand.axis_count == 3) {
      const StandPose p = stand_pose_for(up);
      if (std::abs(w_.encoder(kInclination) - p.inclination) > 1e-3) w_.move_to(kInclination, p.inclination);
      if (std::abs(w_.encoder(kToolface) - p.toolface) > 1e-3) w_.move_to(kToolface, p.toolface);
    } else if (!mounted_ || current_up_ != up) {
      w_.mount(up);  // the operator's hand flip
    }
    current_up_ = up;
    mounted_ = true;
    if (heading && std::abs(w_.encoder(kAzimuth) - *heading) > 1e-3) w_.move_to(kAzimuth, *heading);
    while (w_.moving()) frame(false);
  }

  void wait(double seconds) {
    const auto frames = static_cast<std::size_t>(std::ceil(seconds / w_.sample_period()));
    for (std::size_t k = 0; k < frames; ++k) frame(false);
  }

  calib::StandAngles encoders() const {
    calib::StandAngles a;
    a.azimuth = w_.encoder(kAzimuth);
    if (w_.config().stand.axis_count == 3) {
      a.inclination = w_.encoder(kInclination);
      a.toolface = w_.encoder(kToolface);
    }
    return a;
  }

  World& w_;
  calib::Observations& obs_;
  const FrameObserver& observer_;
  // (a flag and a value rather than a std::optional: GCC 12 warns falsely that one is used uninitialised)
  bool mounted_ = false;
  model::UpAxis current_up_ = model::UpAxis::MinusZ;
  double ramp_start_ = 0.0, ramp_rate_ = 0.0, ramp_time_ = 0.0;
};

calib::Observations empty_observations(const World& world) {
  calib::Observations obs;
  obs.site = world.config().site;
  obs.stand_axes = world.config().stand.axis_count;
  obs.nominal = world.config().probe.coefficients.nominal;
  return obs;
}

}  // namespace

calib::Observations run_plan(World& world, const calib::Plan& plan, const FrameObserver& observer) {
  calib::Observations obs = empty_observations(world);
  Runner runner(world, obs, observer);
  for (const calib::PlanStep& step : plan.steps) {
    std::visit(runner, step);
    ++runner.step;
  }
  return obs;
}

calib::Observations run_plan_at_temperatures(World& world, const calib::Plan& plan,
                                             const std::vector<TemperatureSetPoint>& set_points,
                                             const FrameObserver& observer) {
  calib::Observations obs = empty_observations(world);
  Runner runner(world, obs, observer);
  for (const TemperatureSetPoint& sp : set_points) {
    runner.temperature_ramp(sp.temperature, sp.drift_per_hour / units::kHour);
    for (const calib::PlanStep& step : plan.steps) {
      std::visit(runner, step);
      ++runner.step;
    }
  }
  return obs;
}

calib::ProbeNoiseModel noise_model_of(const WorldConfig& config) {
  calib::ProbeNoiseModel n;
  n.gyro = config.probe.noise.gyro;
  n.accel = config.probe.noise.accel;
  n.sample_period = 1.0 / config.probe.sample_rate;
  n.quantized = config.probe.noise.quantize;
  return n;
}

}  // namespace fogcal::sim
