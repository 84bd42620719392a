#pragma once
// A plan as a designer writes it (docs/plan-format.md's [[position]] form), and the search for the
// plan of least stand time whose predicted σ meets a target (docs/plan-design.md). The search is
// pure: what a design costs and what it gives come from an evaluator (the stand-time model and
// the predicted full fit, put together by the caller).

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/calib/plan.hpp"
#include "fogcal/calib/stand_time.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::calib {

/// One [[position]]: static points at `headings` (rad, in order), then, with `turns`, a +360° and
/// a −360° turn.
struct PositionDesign {
  model::UpAxis up = model::UpAxis::PlusZ;
  std::vector<double> headings;
  bool turns = false;
  std::size_t dwell_frames = 600;
  double settle = 2.0;  // s
};

/// [turns]
struct TurnDesign {
  double rate = 10.0 * units::kDeg;   // rad/s
  double accel = 10.0 * units::kDeg;  // rad/s²
  double settle = 2.0;                // s
  std::size_t margin_frames = 10;
};

struct PlanDesign {
  std::string name;
  std::string description;
  double sample_rate = 10.0;  // Hz
  TurnDesign turns;           // used by the positions that turn
  std::vector<PositionDesign> positions;
};

/// The steps the plan file of `design` expands to (as bench::parse_plan does).
Plan to_plan(const PlanDesign& design);
/// The design of a plan made of static points and ±360° turn pairs only (a [[position]] plan
/// without records, stations or chamber temperatures); nullopt for any other plan.
std::optional<PlanDesign> design_of(const Plan& plan);

/// What a design gives: the predicted 1σ of every fitted parameter (the caller's order; the
/// target covers its first target.size()), or the parameters it cannot determine; and its
/// predicted stand time.
struct DesignEvaluation {
  std::vector<double> sigma;
  std::vector<std::string> unobservable;  // empty when every parameter is determined
  double stand_time = 0.0;                // s
  bool meets(const std::vector<double>& target) const;
};
using DesignEvaluator = std::function<DesignEvaluation(const PlanDesign&)>;

struct PlanSearchOptions {
  std::vector<double> target_sigma;  // the σ none of the first target_sigma.size() parameters may exceed
  AxisProfile turn_limit;            // the azimuth's fastest profile: the turns' rate and accel at most
  double min_settle = 1.0;           // s: every settle the search writes (the model knows no ringing: the bench's floor)
  std::size_t min_dwell_frames = 10;
};

struct PlanSearchResult {
  PlanDesign design;
  DesignEvaluation evaluation;
  std::size_t evaluations = 0;
  std::vector<std::string> trail;  // each choice kept, in order, with its stand time (for the docs)
};

/// Least stand time subject to evaluation.meets(target): docs/plan-design.md §Search. Throws
/// std::invalid_argument when `start` itself does not meet the target.
PlanSearchResult optimise_plan(const PlanDesign& start, const DesignEvaluator& evaluate, const PlanSearchOptions& options);

}  // namespace fogcal::calib
