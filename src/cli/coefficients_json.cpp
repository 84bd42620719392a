#include "coefficients_json.hpp"

#include <cstdio>
#include <stdexcept>

#include "fogcal/model/units.hpp"
#include "fogcal/bench/json_text.hpp"

namespace fogcal::cli {

namespace {

// One channel's residual, in counts and in physical units: a static point's mean-rate residual
// (counts/s) → µg or °/h; a turn's integrated counts → arcsec (gyro) or the mean over the window
// in µg (accelerometer). Through the estimated scale factors.
nlohmann::json residual_json(const std::string& channel, double counts, bool point, bool accel, double scale,
                             double window) {
  using namespace units;
  double physical = 0.0;
  const char* unit = "";
  if (accel) {
    physical = counts / scale / (point ? 1.0 : window) / kMicroG;
    unit = "ug";
  } else if (point) {
    physical = counts / scale / kDegPerHour;
    unit = "deg_per_h";
  } else {
    physical = counts / scale / kArcsec;
    unit = "arcsec";
  }
  return {{"channel", channel},
          {"counts", counts},
          {"counts_unit", point ? "counts_per_s" : "counts"},
          {"physical", physical},
          {"physical_unit", unit}};
}

}  // namespace

nlohmann::json coefficient_json(const model::EngineeringValue& estimate, const model::EngineeringValue* truth) {
  nlohmann::json c{{"name", estimate.name}, {"unit", estimate.unit}, {"estimate", estimate.value}};
  if (truth) {
    if (truth->name != estimate.name || truth->unit != estimate.unit)
      throw std::logic_error("coefficient_json: truth " + truth->name + " against estimate " + estimate.name);
    c["truth"] = truth->value;
    c["error"] = estimate.value - truth->value;
  }
  return c;
}

nlohmann::json coefficients_json(const std::vector<model::EngineeringValue>& estimate,
                                 const std::vector<model::EngineeringValue>* truth) {
  if (truth && truth->size() != estimate.size()) throw std::logic_error("coefficients_json: sizes differ");
  nlohmann::json a = nlohmann::json::array();
  for (std::size_t i = 0; i < estimate.size(); ++i) a.push_back(coefficient_json(estimate[i], truth ? &(*truth)[i] : nullptr));
  return a;
}

nlohmann::json full_fit_json(const calib::FullFitResult& fit, const calib::Observations& obs) {
  using namespace units;
  nlohmann::json j;
  j["weights"] = fit.noise_model_weights ? "noise model" : "sample spread";
  j["chi2_per_dof"] = fit.chi2_per_dof;
  j["covariance_scale"] = fit.covariance_scale;
  const calib::StandEstimate& st = fit.stand;
  auto stand_value = [](double estimate, double sigma, double unit) {
    return nlohmann::json{{"estimate", estimate / unit}, {"sigma", sigma / unit}, {"expanded_uncertainty_k2", 2.0 * sigma / unit}};
  };
  j["stand"] = {{"tilt_arcmin", stand_value(st.tilt, st.tilt_sigma, kArcmin)},
                {"tilt_direction_deg", stand_value(st.tilt_direction, st.tilt_direction_sigma, kDeg)},
                {"north_offset_deg", stand_value(st.north_offset, st.north_offset_sigma, kDeg)}};
  nlohmann::json diagnostics = nlohmann::json::array(), reacquire = nlohmann::json::array();
  const char* axis[3] = {"x", "y", "z"};
  for (const calib::ObservationDiagnostic& d : fit.diagnostics) {
    const bool point = d.kind == calib::ObservationDiagnostic::Kind::StaticPoint;
    nlohmann::json e{{"kind", point ? "static" : "turn"},
                     {"index", d.index},
                     {"up", model::to_string(d.up)},
                     {point ? "heading_deg" : "angle_deg", d.heading / kDeg},
                     {"normalised_residual", d.normalised},
                     {"reacquire", d.reacquire}};
    const double window = point ? 0.0 : obs.turns.at(d.index).duration;
    nlohmann::json residuals = nlohmann::json::array();
    for (int i = 0; i < 3; ++i)
      residuals.push_back(residual_json(std::string("accel.") + axis[i], d.accel_residual[i], point, true,
                                        fit.coefficients.accel.scale[i], window));
    for (int i = 0; i < 3; ++i)
      residuals.push_back(residual_json(std::string("gyro.") + axis[i], d.gyro_residual[i], point, false,
                                        fit.coefficients.gyro.scale[i], window));
    e["residuals"] = residuals;
    if (d.reacquire) reacquire.push_back(e);
    diagnostics.push_back(std::move(e));
  }
  j["diagnostics"] = diagnostics;
  j["reacquire"] = reacquire;
  j["correlation"] = bench::json_text::rows(fit.correlation);
  const Eigen::VectorXd sd = fit.parameter_covariance.diagonal().cwiseSqrt();
  Eigen::MatrixXd correlation = sd.cwiseInverse().asDiagonal() * fit.parameter_covariance * sd.cwiseInverse().asDiagonal();
  correlation.diagonal().setOnes();
  j["parameter_covariance"] = {{"parameters", fit.parameter_names}, {"units", fit.parameter_units},
                               {"matrix", bench::json_text::rows(fit.parameter_covariance)}};
  j["parameter_correlation"] = {{"parameters", fit.parameter_names}, {"units", fit.parameter_units},
                                {"matrix", bench::json_text::rows(correlation)}};
  return j;
}

void print_full_fit_table(const calib::FullFitResult& fit, const std::vector<model::EngineeringValue>* truth, bool implausible) {
  using namespace units;
  std::printf("%-24s %-16s", "coefficient", "unit");
  if (truth) std::printf(" %14s", "truth");
  std::printf(" %14s", "estimate");
  if (truth) std::printf(" %12s", "error");
  std::printf(" %12s %12s\n", "pred_sigma", "U(k=2)");
  for (std::size_t i = 0; i < fit.values.size(); ++i) {
    const calib::EstimatedValue& v = fit.values[i];
    std::printf("%-24s %-16s", v.name.c_str(), v.unit.c_str());
    if (truth) std::printf(" %14.4f", (*truth)[i].value);
    std::printf(" %14.4f", v.value);
    if (truth) std::printf(" %12.4f", v.value - (*truth)[i].value);
    std::printf(" %12.4f %12.4f\n", v.sigma, v.expanded);
  }
  const calib::StandEstimate& st = fit.stand;
  auto stand_row = [&](const char* name, double estimate, double sigma) {
    std::printf("%-24s %-16s", name, "");
    if (truth) std::printf(" %14s", "");
    std::printf(" %14.4f", estimate);
    if (truth) std::printf(" %12s", "");
    std::printf(" %12.4f %12.4f\n", sigma, 2.0 * sigma);
  };
  stand_row("stand.tilt_arcmin", st.tilt / kArcmin, st.tilt_sigma / kArcmin);
  stand_row("stand.tilt_direction_deg", st.tilt_direction / kDeg, st.tilt_direction_sigma / kDeg);
  stand_row("stand.north_offset_deg", st.north_offset / kDeg, st.north_offset_sigma / kDeg);
  std::printf("chi2/dof %.3f (%d degrees of freedom)%s\n", fit.chi2_per_dof, fit.dof,
              fit.covariance_scale > 1.0 ? "; covariance scaled by chi2/dof" : "");
  for (const calib::ObservationDiagnostic& d : fit.diagnostics)
    if (d.reacquire)
      std::printf("%s: %s %zu (%s up, %.1f deg): normalised residual %.1f sigma\n",
                  implausible ? "flagged (re-acquiring will not help: see below)" : "re-acquire",
                  d.kind == calib::ObservationDiagnostic::Kind::StaticPoint ? "static point" : "turn", d.index,
                  model::to_string(d.up).c_str(), d.heading / kDeg, d.normalised);
  std::printf("(pred_sigma: 1-sigma standard uncertainty of the full fit, weighted by %s; U(k=2) = 2 pred_sigma, the "
              "expanded uncertainty with coverage factor k = 2, about 95 %%)\n",
              fit.noise_model_weights ? "the noise model" : "the sample spreads");
}

}  // namespace fogcal::cli
