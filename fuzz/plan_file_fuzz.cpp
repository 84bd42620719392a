// Fuzz target: the plan file reader, bench::parse_plan (docs/plan-format.md). Input: the file.
//
// Properties:
//  1. It returns a plan or throws bench::InputError with one line naming the file; never another
//     exception (a TOML library error, std::bad_alloc, std::out_of_range...) and no crash.
//  2. A returned plan is what the format page promises: at least one step, every value
//     in its documented range (sample rate 0.1–100000 Hz, settle 0–3600 s, frame counts 1–1e8,
//     records 8–1e8 frames, headings −720…720°, turns of exactly ±360° in +, − pairs at
//     0.01–1000 °/s and 0.01–10000 °/s²), record labels of 1–64 of [A-Za-z0-9._-], unique.
//     Temperature set points: at most 16, the first at step 0, each −100…300 °C with a rate of
//     0.0001…10 °C/min, a stable time of 0.1…1440 min and a longer timeout (at most a week), and
//     the same steps at each (the position plan repeated); no records with them.
//  3. Reading the same text twice gives the same plan.
#include <cmath>
#include <numbers>
#include <set>
#include <string>
#include <variant>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/model/units.hpp"
#include "fuzz_reader.hpp"

namespace calib = fogcal::calib;

namespace {

using fogcal::fuzz::in;
using fogcal::units::kDeg;

void check_plan(const calib::Plan& plan) {
  FUZZ_CHECK(!plan.steps.empty());
  FUZZ_CHECK(in(plan.sample_rate, 0.1, 100000.0));
  std::set<std::string> labels;
  for (std::size_t k = 0; k < plan.steps.size(); ++k) {
    const std::string at = "step " + std::to_string(k);
    if (const auto* s = std::get_if<calib::StaticStep>(&plan.steps[k])) {
      FUZZ_CHECK(in(s->heading, -720.0 * kDeg, 720.0 * kDeg), at);
      FUZZ_CHECK(in(s->settle, 0.0, 3600.0), at);
      FUZZ_CHECK(s->dwell_frames >= 1 && s->dwell_frames <= 100'000'000, at);
    } else if (const auto* t = std::get_if<calib::TurnStep>(&plan.steps[k])) {
      FUZZ_CHECK(std::abs(t->angle) == 2.0 * std::numbers::pi, at);
      // A +360° turn is followed by its −360° partner with the same up axis and profile.
      if (t->angle > 0.0) {
        FUZZ_CHECK(k + 1 < plan.steps.size(), at);
        const auto* back = std::get_if<calib::TurnStep>(&plan.steps[k + 1]);
        FUZZ_CHECK(back && back->angle == -t->angle && back->up == t->up && back->rate == t->rate &&
                       back->accel == t->accel, at);
      } else {
        const auto* fwd = k > 0 ? std::get_if<calib::TurnStep>(&plan.steps[k - 1]) : nullptr;
        FUZZ_CHECK(fwd && fwd->angle == -t->angle, at);
      }
      FUZZ_CHECK(in(t->rate, 0.01 * kDeg, 1000.0 * kDeg), at);
      FUZZ_CHECK(in(t->accel, 0.01 * kDeg, 10000.0 * kDeg), at);
      FUZZ_CHECK(in(t->settle, 0.0, 3600.0), at);
      FUZZ_CHECK(t->margin_frames <= 100'000'000, at);
    } else if (const auto* st = std::get_if<calib::StationStep>(&plan.steps[k])) {
      // docs/plan-format.md §Verification stations: inclination 0 … 180°, azimuth and toolface ±720°.
      FUZZ_CHECK(in(st->inclination, 0.0, 180.0 * kDeg), at);
      FUZZ_CHECK(in(st->azimuth, -720.0 * kDeg, 720.0 * kDeg), at);
      FUZZ_CHECK(in(st->toolface, -720.0 * kDeg, 720.0 * kDeg), at);
      FUZZ_CHECK(in(st->settle, 0.0, 3600.0), at);
      FUZZ_CHECK(st->dwell_frames >= 1 && st->dwell_frames <= 100'000'000, at);
    } else {
      const auto& r = std::get<calib::RecordStep>(plan.steps[k]);
      FUZZ_CHECK(in(r.heading, -720.0 * kDeg, 720.0 * kDeg), at);
      FUZZ_CHECK(in(r.settle, 0.0, 3600.0), at);
      FUZZ_CHECK(r.frames >= 8 && r.frames <= 100'000'000, at);
      FUZZ_CHECK(!r.label.empty() && r.label.size() <= 64, at);
      FUZZ_CHECK(r.label.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") ==
                     std::string::npos, at);
      FUZZ_CHECK(labels.insert(r.label).second, at + ": label '" + r.label + "' used twice");
    }
  }
}

bool same_step(const calib::PlanStep& a, const calib::PlanStep& b);

void check_temperatures(const calib::Plan& plan) {
  const auto& t = plan.temperatures;
  if (t.empty()) return;
  FUZZ_CHECK(t.size() <= 16 && t.front().first_step == 0);
  const std::size_t per = plan.steps.size() / t.size();
  FUZZ_CHECK(per * t.size() == plan.steps.size(), "the same steps at each set point");
  for (std::size_t k = 0; k < t.size(); ++k) {
    const std::string at = "temperature " + std::to_string(k);
    FUZZ_CHECK(t[k].first_step == k * per, at);
    FUZZ_CHECK(in(t[k].set_point_degc, -100.0, 300.0), at);
    FUZZ_CHECK(in(t[k].stable_rate * 60.0, 0.0001 * (1 - 1e-12), 10.0 * (1 + 1e-12)), at);
    FUZZ_CHECK(in(t[k].stable_for, 6.0 * (1 - 1e-12), 86400.0 * (1 + 1e-12)), at);
    FUZZ_CHECK(t[k].timeout > t[k].stable_for && t[k].timeout <= 604800.0 * (1 + 1e-12), at);
    for (std::size_t i = 0; i < per; ++i) FUZZ_CHECK(same_step(plan.steps[i], plan.steps[k * per + i]), at);
  }
  for (const calib::PlanStep& step : plan.steps) FUZZ_CHECK(!std::holds_alternative<calib::RecordStep>(step), "a record with set points");
}

bool same_step(const calib::PlanStep& a, const calib::PlanStep& b) {
  if (a.index() != b.index()) return false;
  if (const auto* s = std::get_if<calib::StaticStep>(&a)) {
    const auto& o = std::get<calib::StaticStep>(b);
    return s->up == o.up && s->heading == o.heading && s->settle == o.settle && s->dwell_frames == o.dwell_frames;
  }
  if (const auto* t = std::get_if<calib::TurnStep>(&a)) {
    const auto& o = std::get<calib::TurnStep>(b);
    return t->up == o.up && t->angle == o.angle && t->rate == o.rate && t->accel == o.accel &&
           t->settle == o.settle && t->margin_frames == o.margin_frames;
  }
  if (const auto* st = std::get_if<calib::StationStep>(&a)) {
    const auto& o = std::get<calib::StationStep>(b);
    return st->inclination == o.inclination && st->azimuth == o.azimuth && st->toolface == o.toolface &&
           st->settle == o.settle && st->dwell_frames == o.dwell_frames && st->up == o.up;
  }
  const auto& r = std::get<calib::RecordStep>(a);
  const auto& o = std::get<calib::RecordStep>(b);
  return r.up == o.up && r.heading == o.heading && r.settle == o.settle && r.frames == o.frames && r.label == o.label;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::string source = "fuzz.toml";
  calib::Plan plan;
  if (!fogcal::fuzz::reads_or_refuses(source, [&] { plan = fogcal::bench::parse_plan(text, source); })) return 0;
  check_plan(plan);
  check_temperatures(plan);
  const calib::Plan again = fogcal::bench::parse_plan(text, source);
  FUZZ_CHECK(again.name == plan.name && again.sample_rate == plan.sample_rate && again.steps.size() == plan.steps.size() &&
             again.temperatures.size() == plan.temperatures.size());
  for (std::size_t k = 0; k < plan.steps.size(); ++k) FUZZ_CHECK(same_step(plan.steps[k], again.steps[k]));
  return 0;
}
