#include "fogcal/bench/stand_time_model.hpp"

#include <string>

namespace fogcal::bench {

calib::StandTimeModel stand_time_model(const BenchFile& bench, const calib::Plan& plan, const SequencerOptions& sequencer) {
  const TurntableConfig& t = bench.turntable;
  static const char* axis_names[3] = {"azimuth", "inclination", "toolface"};
  calib::StandTimeModel m;
  m.axes = t.axes;
  for (int a = 0; a < t.axes; ++a) {
    const auto& motion = t.motion[static_cast<std::size_t>(a)];
    if (!motion)
      throw InputError(bench.source + ": turntable." + axis_names[a] +
                       ": the stand-time model needs rate_deg_per_s and accel_deg_per_s2 (the axis's move profile)");
    m.axis[static_cast<std::size_t>(a)] = *motion;
  }
  if (!t.in_position_settle)
    throw InputError(bench.source + ": turntable.settle_s: the stand-time model needs the stand's settle before \"in position\"");
  m.in_position_settle = *t.in_position_settle;
  if (t.axes == 1) {
    if (!t.flip_time)
      throw InputError(bench.source + ": turntable.flip_s: the stand-time model of a single-axis table needs the operator's time per flip");
    m.flip = *t.flip_time;
  }
  m.reply_latency = 0.5 * std::chrono::duration<double>(t.poll).count() * bench.simulator.time_scale.value_or(1.0);
  m.check_frames = sequencer.check_frames;
  m.turn_slack = sequencer.turn_slack_s;
  m.sample_period = 1.0 / plan.sample_rate;
  return m;
}

double measured_stand_time(const RunStore& store, std::int64_t run) {
  const std::vector<StepRecord> steps = store.steps(run);
  if (steps.empty()) throw StoreError(store.path() + ": run " + std::to_string(run) + " has no completed step");
  std::array<wire::probe::DataFrame, 1> first{};
  if (store.read_frames(run, 0, 0)->read(first) != 1)
    throw StoreError(store.path() + ": run " + std::to_string(run) + ": step 1 has no frames");
  const double period = 1.0 / store.run(run).sample_rate;
  return static_cast<double>(steps.back().last_sequence - first[0].sequence + 1) * period;
}

}  // namespace fogcal::bench
