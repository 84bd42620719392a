#pragma once
// The fit over temperature (docs/model.md §Temperature model): one joint full fit over the points
// and turns of every temperature, in which each temperature-dependent coefficient is a polynomial
// in the observation's own mean block temperature, its degree (≤ 3) chosen from the data by
// backward elimination with a Wald test of the highest term; and, beside it as a diagnostic, one
// ordinary full fit per temperature set point.

#include <cstddef>
#include <string>
#include <vector>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/model/temperature_model.hpp"

namespace fogcal::calib {

struct TemperatureFitOptions {
  /// The full fit's options (noise model, drift, screening). Its `temperature` is ignored: the
  /// fit sets it.
  FullFitOptions fit;
  double reference_temperature = 25.0;  // T0, °C
  /// The temperature-dependent coefficients (layout indices), each a polynomial of degree ≤ max_degree.
  std::vector<int> dependent = model::default_temperature_dependent();
  int max_degree = model::kMaxTemperatureDegree;
  /// Significance of the test that keeps a polynomial's highest term: kept when (a_d / σ_d)² exceeds
  /// the (1 − significance) quantile of χ²₁ (6.63 at 1 %).
  double significance = 0.01;
  /// Fix every degree at max_degree instead of choosing it (the statistical tests of the estimator).
  bool choose_degrees = true;
  /// Observations whose temperatures differ by more than this (°C) from their neighbours' belong to
  /// different set points (the per-temperature fits).
  double set_point_gap = 3.0;
  bool per_temperature_fits = true;
};

/// The degree chosen for one coefficient and the test behind it.
struct DegreeChoice {
  int coefficient = 0;  // layout index
  std::string name;     // "accel.x.bias"
  int degree = 0;       // 0: no temperature dependence found
  /// (a_d / σ_d)² of the highest term at each degree tried, from max_degree down (index 0: d = max).
  std::vector<double> statistics;
};

/// The ordinary full fit of one set point (diagnostic).
struct SetPointFit {
  double temperature = 0.0;  // °C, mean over the set point's observations
  double min_temperature = 0.0, max_temperature = 0.0;
  std::size_t points = 0, turns = 0;
  std::optional<FullFitResult> fit;  // empty when the set point alone cannot be fitted
  std::string error;                 // why not
};

struct TemperatureFitResult {
  FullFitResult joint;  // coefficients at the reference temperature; joint.temperature_model the polynomials
  std::vector<DegreeChoice> degrees;  // one per dependent coefficient, in `dependent` order
  double min_temperature = 0.0, max_temperature = 0.0;  // the calibrated range, °C (every observation)
  std::vector<SetPointFit> set_points;  // in order of temperature
  int fits = 0;  // joint fits run to choose the degrees
};

/// Throws as fit_full does, and std::invalid_argument for options out of range.
TemperatureFitResult fit_over_temperature(const Observations& observations, const TemperatureFitOptions& options);

/// The observations split into set points: sorted by temperature, a new set point wherever the gap
/// to the previous observation exceeds `gap` °C. Observation order within each is kept.
std::vector<Observations> split_by_temperature(const Observations& observations, double gap);

}  // namespace fogcal::calib
