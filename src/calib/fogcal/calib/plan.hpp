#pragma once
// A calibration plan: the ordered steps a bench executes. Read from TOML by bench/plan_file.

#include <cstddef>
#include <limits>
#include <string>
#include <variant>
#include <vector>

#include "fogcal/model/positions.hpp"

namespace fogcal::calib {

/// Hold still with `up` up at `heading` (stand azimuth, rad), settle, then average `dwell_frames`.
struct StaticStep {
  model::UpAxis up = model::UpAxis::PlusZ;
  double heading = 0.0;          // rad, stand azimuth axis
  double settle = 0.0;           // s after the stand reports in position
  std::size_t dwell_frames = 0;  // probe frames averaged
};

/// Turn the azimuth axis by `angle` (±2π) at `rate` with `up` up, integrating the gyro counts
/// from standstill to standstill.
struct TurnStep {
  model::UpAxis up = model::UpAxis::PlusZ;
  double angle = 0.0;            // rad, signed: positive is the azimuth axis's positive sense
  double rate = 0.0;             // rad/s, peak
  double accel = 0.0;            // rad/s²
  double settle = 0.0;           // s before the turn starts
  std::size_t margin_frames = 0; // frames of standstill integrated before and after the motion
};

/// Hold still with `up` up at `heading`, settle, then record `frames` probe frames whole for the
/// noise analysis (docs/allan.md): a static record, not averaged into the observations. The
/// sequencer stores the frames under `label` (run store); the in-process bench hands them to a
/// callback.
struct RecordStep {
  model::UpAxis up = model::UpAxis::PlusZ;
  double heading = 0.0;          // rad, stand azimuth axis
  double settle = 0.0;           // s after the stand reports in position
  std::size_t frames = 0;        // probe frames recorded
  std::string label;             // unique within the plan
};

/// Hold still at the given angles of a 3-axis stand, settle, then average `dwell_frames`: a
/// verification station (docs/verification.md). Its frames and summary are kept; it is not an
/// observation for the solvers.
struct StationStep {
  double inclination = 0.0;      // rad, stand inclination axis (0: the tool points down)
  double azimuth = 0.0;          // rad, stand azimuth axis
  double toolface = 0.0;         // rad, stand toolface axis
  double settle = 0.0;           // s after the stand reports in position
  std::size_t dwell_frames = 0;  // probe frames averaged
  /// The body axis nearest to up at these angles (for messages and the run store's `up`).
  model::UpAxis up = model::UpAxis::MinusZ;
};
/// The body axis nearest to up for stand angles (inclination, toolface) of a 3-axis stand.
model::UpAxis nearest_up(double inclination, double toolface);

using PlanStep = std::variant<StaticStep, TurnStep, RecordStep, StationStep>;

/// A chamber temperature some of the plan's steps run at (docs/plan-format.md §Temperatures):
/// the chamber is commanded to `set_point_degc`, the probe's own block temperature is soaked
/// until its rate stays below `stable_rate` (and, if `within` is finite, the block within `within`
/// of the set point) for `stable_for` of probe time (and the run held if that takes longer than
/// `timeout`), then steps [first_step, the next stage's first_step) run.
struct TemperatureStage {
  double set_point_degc = 25.0;  // °C
  double stable_rate = 0.0;      // °C/s: the block's rate must stay below this …
  double within = std::numeric_limits<double>::infinity();  // °C: … and its distance from the set point at most this (∞: no such criterion) …
  double stable_for = 0.0;       // s of probe time: … for this long
  double timeout = 0.0;          // s of probe time from the command to stable
  std::size_t first_step = 0;
};

struct Plan {
  std::string name;
  std::string source;            // file it came from, for messages
  double sample_rate = 10.0;     // Hz the dwell counts assume (checked against the probe)
  std::vector<PlanStep> steps;
  /// Empty: no chamber. Otherwise in order, the first at step 0, each step in one stage.
  std::vector<TemperatureStage> temperatures;
  /// The coefficients the joint fit over the set points models as polynomials in temperature
  /// (coefficient layout indices, in layout order; `[temperature_model] dependent`). Empty: the
  /// plan names none, and the fit takes model::default_temperature_dependent().
  std::vector<int> temperature_dependent;

  /// The stage step `step` runs at (its index in `temperatures`), or -1 if the plan has none.
  int temperature_of(std::size_t step) const {
    int k = -1;
    for (std::size_t i = 0; i < temperatures.size() && temperatures[i].first_step <= step; ++i) k = static_cast<int>(i);
    return k;
  }

  std::size_t static_count() const;
  std::size_t turn_count() const;
  std::size_t record_count() const;
  std::size_t station_count() const;
};

}  // namespace fogcal::calib
