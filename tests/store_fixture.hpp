#pragma once
// A run store filled as a sequencer fills it, from sim::run_plan on an in-process World: the
// header, every summarised frame of each step (as the probe's integer wire frames) and each
// step's summary. For the store and command tests until the real sequencer exists, and for the
// sequencer's tests afterwards (compare what it stores with what this stores for the same world).

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/bench/run_store.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::test_fixture {

/// The probe's wire frame from the world's: whole counts with the remainder carried to the next
/// frame (a pulse output, as fogcal-sim's probe), time in µs, temperature in 0.01 °C.
class FrameQuantizer {
 public:
  wire::probe::DataFrame operator()(const sim::Frame& f) {
    wire::probe::DataFrame out;
    out.sequence = static_cast<std::uint32_t>(f.sequence);
    out.time_us = static_cast<std::uint64_t>(std::llround(f.time * 1e6));
    for (int i = 0; i < 6; ++i) {
      const double total = remainder_[i] + (i < 3 ? f.gyro_counts[i] : f.accel_counts[i - 3]);
      const double whole = std::floor(total);
      remainder_[i] = total - whole;
      (i < 3 ? out.gyro[i] : out.accel[i - 3]) = static_cast<std::int32_t>(whole);
    }
    out.gyro_temperature_cdeg = out.accel_temperature_cdeg =
        static_cast<std::int16_t>(std::lround(f.temperature * 100.0));
    return out;
  }

 private:
  std::array<double, 6> remainder_{};
};

struct FilledRun {
  std::int64_t run = 0;
  calib::Observations observations;  // what run_plan returned (all steps)
  std::vector<std::vector<wire::probe::DataFrame>> frames;  // the summarised frames per plan step
};

/// Runs `plan` on `world` and records it in `store`. Steps from `complete_steps` on (all when
/// empty) get their frames but no summary, as a run interrupted there would. `bench_text` is the
/// run header's bench file; `edit`, if given, may change each step's record before it is stored.
/// `set_points`: the plan's steps run once at each (sim::run_plan_at_temperatures), the run's
/// steps all of them in order; empty: once at the world's temperature (sim::run_plan).
inline FilledRun fill_store(bench::RunStore& store, sim::World& world, const calib::Plan& once,
                            const std::string& plan_text, std::optional<std::size_t> complete_steps = {},
                            const std::string& bench_text = "[bench]\nsimulated = true\n",
                            const std::function<void(bench::StepRecord&)>& edit = {},
                            const std::vector<sim::TemperatureSetPoint>& set_points = {}) {
  FilledRun filled;
  calib::Plan plan = once;
  for (std::size_t k = 1; k < set_points.size(); ++k) plan.steps.insert(plan.steps.end(), once.steps.begin(), once.steps.end());
  filled.frames.resize(plan.steps.size());
  FrameQuantizer quantize;
  const auto keep = [&](std::size_t step, const sim::Frame& f, bool summarised) {
    const wire::probe::DataFrame frame = quantize(f);
    if (summarised) filled.frames[step].push_back(frame);
  };
  filled.observations =
      set_points.empty() ? sim::run_plan(world, plan, keep) : sim::run_plan_at_temperatures(world, once, set_points, keep);

  bench::RunHeader h;
  h.software_version = "test";
  h.probe_serial = "SIM-" + std::to_string(world.config().seed);
  h.probe_firmware = "sim";
  h.plan_name = plan.name;
  h.plan_text = plan_text;
  h.bench_text = bench_text;
  h.turntable = "in-process world";
  h.probe_link = "in-process world";
  h.site = filled.observations.site;
  for (std::size_t a = 0; a < 3; ++a) {  // the simulated type: channel a is probe axis a
    h.probe_type.accel.counts_per_unit[a] = filled.observations.nominal.accel[static_cast<Eigen::Index>(a)];
    h.probe_type.gyro.counts_per_unit[a] = filled.observations.nominal.gyro[static_cast<Eigen::Index>(a)];
  }
  h.sample_rate = world.config().probe.sample_rate;
  h.step_count = plan.steps.size();
  filled.run = store.begin_run(h);

  std::size_t point = 0, turn = 0;
  const std::size_t complete = complete_steps.value_or(plan.steps.size());
  for (std::size_t i = 0; i < plan.steps.size(); ++i) {
    store.append_frames(filled.run, i, 0, filled.frames[i]);
    bench::StepRecord r;
    r.index = i;
    r.attempt = 0;
    if (std::holds_alternative<calib::StaticStep>(plan.steps[i]))
      r.summary = filled.observations.points.at(point++);
    else
      r.summary = filled.observations.turns.at(turn++);
    if (!filled.frames[i].empty()) {
      r.first_sequence = filled.frames[i].front().sequence;
      r.last_sequence = filled.frames[i].back().sequence;
    }
    if (edit) edit(r);  // a test's deliberate damage to a summary
    if (i < complete) {
      store.complete_step(filled.run, r);
      store.log_event(filled.run, "step " + std::to_string(i) + " complete");
    }
  }
  store.set_status(filled.run, complete >= plan.steps.size() ? bench::RunStatus::Complete : bench::RunStatus::Aborted);
  return filled;
}

}  // namespace fogcal::test_fixture
