#pragma once
// The paper's closed-form solution (eqs 45-51, 53-58), typos corrected (docs/model.md §Closed form).
//
// Static points are averaged per position (over the headings, eq 31); the accelerometer
// coefficients follow from the six averages (eqs 45-48); the gyro scale vectors from the ±360°
// turns (eqs 49-51); the gyro bias and g-sensitivity from the six averages once the vertical
// earth rate Ω sin L is removed (eqs 53-58, with the division by K_i and by g the paper drops).

#include "fogcal/calib/observations.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::calib {

/// Throws std::invalid_argument naming what is missing (a position with no point, an axis
/// without a pair of opposite turns, unequal numbers of opposite turns).
model::CoefficientSet solve_closed_form(const Observations& observations);

}  // namespace fogcal::calib
