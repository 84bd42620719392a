#pragma once
// What a plan would give before the stand is booked (docs/plan-design.md §Predicted σ): the plan
// run on a noiseless in-process World of the bench (its site, axes and stand dynamics), and the
// full fit of those observations weighted by the bench's noise model. The fit's covariance,
// (Jᵀ Σ⁻¹ J)⁻¹ with the full observation-error covariance Σ, is then the predicted covariance of
// every coefficient, the tilt and the north offset under that noise; its rank check refuses a
// plan under which one of them is not identifiable (calib::UnobservableError names it).

#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/plan.hpp"
#include "fogcal/model/earth.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::sim {

struct PredictionBench {
  model::Site site;
  int stand_axes = 3;
  calib::ProbeNoiseModel noise;                 // the bench's noise model (weights and prediction)
  std::array<AxisDynamics, 3> dynamics{};       // the stand's move profiles (the points' times)
  double tilt = 6.0 * units::kArcmin;           // rad: the Jacobian at a typical stand
};

/// The full fit of `plan`'s noiseless observations; its values' sigma and its stand estimate's
/// sigmas are the prediction. Throws calib::UnobservableError (naming the parameters) for a plan
/// that does not determine them all.
calib::FullFitResult predict_plan(const calib::Plan& plan, const PredictionBench& bench);

}  // namespace fogcal::sim
