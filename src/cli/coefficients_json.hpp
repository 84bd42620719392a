#pragma once
// The coefficient entries every command's --json prints (`fogcal simulate`, `fogcal solve`), so
// that scripts and truth files (docs/truth-file.md) read them all alike; and the full fit's part of
// `fogcal solve` (JSON and table), shared by the commands that show a fit.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::cli {

/// {"name", "unit", "estimate"} and, when the truth is known, "truth" and "error" (estimate − truth).
nlohmann::json coefficient_json(const model::EngineeringValue& estimate, const model::EngineeringValue* truth);
/// The array of them, in engineering_values order; `truth` null or of the same order.
nlohmann::json coefficients_json(const std::vector<model::EngineeringValue>& estimate,
                                 const std::vector<model::EngineeringValue>* truth);

/// The full fit's keys of `fogcal solve --json` (docs/model.md §Full fit): weights,
/// chi2_per_dof, covariance_scale, stand (estimate, sigma, expanded_uncertainty_k2), diagnostics
/// (per point and turn: normalised_residual, and `residuals` per channel in counts and in physical
/// units), reacquire, correlation (33×33, coefficients only), parameter_covariance and
/// parameter_correlation (every fitted parameter, stand included, with names and units).
/// `observations` are those the fit was given (for the turns' window lengths).
nlohmann::json full_fit_json(const calib::FullFitResult& fit, const calib::Observations& observations);

/// The coefficient table of `fogcal solve` and `fogcal export`: the columns of `fogcal simulate`
/// (coefficient, unit, [truth], estimate, [error], pred_sigma, U(k=2)), the stand's rows, χ²/ν,
/// the flagged observations and a line saying what σ and U are.
/// `implausible`: the result is no probe's (calib::implausibilities); the flagged observations
/// are then not offered for re-acquisition.
void print_full_fit_table(const calib::FullFitResult& fit, const std::vector<model::EngineeringValue>* truth,
                          bool implausible = false);

}  // namespace fogcal::cli
