// The full-model fit (docs/model.md §Full fit). Ceres is behind full_fit_ceres.hpp; the
// outlier-shift test is full_fit_diagnostics.hpp.
#include "fogcal/calib/full_fit.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <sstream>

#include "fogcal/calib/closed_form.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/stand.hpp"
#include "fogcal/model/units.hpp"
#include "full_fit_ceres.hpp"
#include "full_fit_diagnostics.hpp"
#include "full_fit_model.hpp"

namespace fogcal::calib {

using namespace detail;
using namespace fogcal::units;

std::vector<std::size_t> FullFitResult::flagged() const {
  std::vector<std::size_t> out;
  for (std::size_t k = 0; k < diagnostics.size(); ++k)
    if (diagnostics[k].reacquire) out.push_back(k);
  return out;
}

std::vector<model::ParameterBlock> fit_parameter_blocks(bool bias_drift) {
  std::vector<model::ParameterBlock> blocks(model::coefficient_blocks::kAll.begin(),
                                            model::coefficient_blocks::kAll.end());
  blocks.insert(blocks.end(), {fit_blocks::kNorthOffset, fit_blocks::kTiltNorth, fit_blocks::kTiltEast});
  if (bias_drift) blocks.push_back(fit_blocks::kBiasDrift);
  return blocks;
}

namespace {

// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n from the Chebyshev guesses).
struct GaussLegendre {
  static constexpr int kNodes = 20;
  std::array<double, kNodes> x{}, w{};
  GaussLegendre() {
    for (int i = 0; i < kNodes; ++i) {
      double z = std::cos(kPi * (i + 0.75) / (kNodes + 0.5)), dp = 0.0;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = z;
        for (int k = 2; k <= kNodes; ++k) {
          const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        dp = kNodes * (z * p1 - p0) / (z * z - 1.0);
        const double dz = p1 / dp;
        z -= dz;
        if (std::abs(dz) < 1e-16) break;
      }
      x[i] = z;
      w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
  }
};

const GaussLegendre& gauss_legendre() {
  static const GaussLegendre rule;
  return rule;
}

std::string describe_point(const StaticPoint& p, std::size_t k) {
  std::ostringstream s;
  s << "static point " << k << " (" << model::to_string(p.up) << " up, heading " << p.heading / kDeg << " deg)";
  return s.str();
}

std::string describe_turn(const RateTurn& t, std::size_t k) {
  std::ostringstream s;
  s << "rate turn " << k << " (" << model::to_string(t.up) << " up, " << t.angle / kDeg << " deg)";
  return s.str();
}

// The parameter layout of a fit with `options`: the model's drift flag, temperature slots,
// parameter count, names and units (points and turns are added by prepare()).
FitModel layout(const FullFitOptions& options) {
  FitModel m;
  m.bias_drift = options.bias_drift;
  for (const model::ParameterBlock& block : fit_parameter_blocks(options.bias_drift))
    for (int k = 0; k < block.size(); ++k) {
      m.names.push_back(block.element_name(k));
      m.units.emplace_back(block.unit);
    }
  m.parameters = static_cast<int>(m.names.size());
  std::vector<double> to_units(m.names.size(), 1.0);
  if (options.temperature)
    for (const model::TemperatureTerm& term : options.temperature->terms) {
      m.temperature.push_back({term.coefficient, term.degree(), m.parameters});
      for (int k = 1; k <= term.degree(); ++k) {
        m.names.push_back(model::temperature_term_name(term.coefficient, k));
        m.units.push_back(model::temperature_term_unit(term.coefficient, k));
        to_units.push_back(std::pow(kTemperatureScale, -k));
      }
      m.parameters += term.degree();
    }
  m.to_units = Eigen::Map<const Eigen::VectorXd>(to_units.data(), static_cast<Eigen::Index>(to_units.size()));
  return m;
}

Eigen::Matrix3d mount_of(const Observations& obs, model::UpAxis up) {
  return obs.stand_axes == 1 ? model::fixture_mount_for(up) : Eigen::Matrix3d::Identity();
}

void validate(const Observations& obs, const FullFitOptions& options) {
  if (obs.points.empty() && obs.turns.empty()) throw std::invalid_argument("full fit: no static points and no rate turns");
  if (options.temperature) {
    model::validate(*options.temperature);
    int terms = 0;
    for (const model::TemperatureTerm& term : options.temperature->terms) terms += term.degree();
    if (terms > kMaxTemperatureTerms)
      throw std::invalid_argument("full fit: " + std::to_string(terms) + " temperature terms, at most " +
                                  std::to_string(kMaxTemperatureTerms));
    for (std::size_t k = 0; k < obs.points.size(); ++k)
      if (!std::isfinite(obs.points[k].temperature))
        throw std::invalid_argument("full fit: " + describe_point(obs.points[k], k) + " has no temperature");
    for (std::size_t k = 0; k < obs.turns.size(); ++k)
      if (!std::isfinite(obs.turns[k].temperature))
        throw std::invalid_argument("full fit: " + describe_turn(obs.turns[k], k) +
                                    " has no temperature (the fit over temperature needs every turn's)");
  }
  if (obs.stand_axes != 1 && obs.stand_axes != 3)
    throw std::invalid_argument("full fit: stand_axes is " + std::to_string(obs.stand_axes) + ", expected 1 or 3");
  for (std::size_t k = 0; k < obs.points.size(); ++k) {
    const StaticPoint& p = obs.points[k];
    if (p.samples == 0 || !(p.duration > 0.0))
      throw std::invalid_argument("full fit: " + describe_point(p, k) + " has no samples");
    if (!p.accel_rate.allFinite() || !p.gyro_rate.allFinite())
      throw std::invalid_argument("full fit: " + describe_point(p, k) + " has a non-finite count rate");
  }
  for (std::size_t k = 0; k < obs.turns.size(); ++k) {
    const RateTurn& t = obs.turns[k];
    if (!(t.peak_rate > 0.0) || !(t.accel > 0.0) || !(t.duration > 0.0) || t.motion_start < 0.0)
      throw std::invalid_argument("full fit: " + describe_turn(t, k) +
                                  " has no motion profile (peak_rate, accel, duration, motion_start)");
    if (!t.gyro_counts.allFinite() || !t.accel_counts.allFinite())
      throw std::invalid_argument("full fit: " + describe_turn(t, k) + " has non-finite counts");
  }
}

// Observation covariance without a noise model: each observation's own sample spread (white),
// a turn's from the mean per-frame spread of the static points scaled to its window.
Eigen::MatrixXd spread_covariance(const Observations& obs) {
  const std::size_t n = 6 * (obs.points.size() + obs.turns.size());
  Eigen::VectorXd var(static_cast<Eigen::Index>(n));
  Eigen::Vector3d frame_var_gyro = Eigen::Vector3d::Zero(), frame_var_accel = Eigen::Vector3d::Zero();
  const char* axis = "xyz";
  for (std::size_t k = 0; k < obs.points.size(); ++k) {
    const StaticPoint& p = obs.points[k];
    const double n_samples = static_cast<double>(p.samples);
    for (int j = 0; j < 3; ++j) {
      const double va = p.accel_spread[j] * p.accel_spread[j], vg = p.gyro_spread[j] * p.gyro_spread[j];
      if (!(va > 0.0) || !(vg > 0.0))
        throw std::invalid_argument("full fit: " + describe_point(p, k) + " has zero sample spread on " +
                                    (va > 0.0 ? "gyro." : "accel.") + axis[j] +
                                    "; give a noise model to weight it");
      var[static_cast<Eigen::Index>(6 * k + j)] = va / n_samples;
      var[static_cast<Eigen::Index>(6 * k + 3 + j)] = vg / n_samples;
      frame_var_accel[j] += va / static_cast<double>(obs.points.size());
      frame_var_gyro[j] += vg / static_cast<double>(obs.points.size());
    }
  }
  if (!obs.turns.empty() && obs.points.empty())
    throw std::invalid_argument("full fit: rate turns without static points carry no spread; give a noise model");
  for (std::size_t k = 0; k < obs.turns.size(); ++k) {
    const RateTurn& t = obs.turns[k];
    if (t.samples == 0) throw std::invalid_argument("full fit: " + describe_turn(t, k) + " has no samples");
    const double dt = t.duration / static_cast<double>(t.samples);
    const Eigen::Index o = static_cast<Eigen::Index>(6 * (obs.points.size() + k));
    for (int j = 0; j < 3; ++j) {
      var[o + j] = frame_var_gyro[j] * dt * dt * static_cast<double>(t.samples);
      var[o + 3 + j] = frame_var_accel[j] * dt * dt * static_cast<double>(t.samples);
    }
  }
  return var.asDiagonal();
}

// Start: the closed form where the plan allows it, else the ideal probe; the north offset by
// gyrocompassing the static points with those coefficients; no tilt, no drift.
Eigen::VectorXd starting_point(const Observations& obs, const FullFitOptions& options, const FitModel& layout,
                               model::CoefficientSet& start) {
  try {
    start = solve_closed_form(obs);
  } catch (const std::invalid_argument&) {
    start = model::CoefficientSet::ideal(obs.nominal);
  }
  start.nominal = obs.nominal;
  Eigen::VectorXd p = Eigen::VectorXd::Zero(layout.parameters);
  const std::array<double, model::kCoefficientCount> values = model::coefficient_values(start);
  for (int k = 0; k < model::kCoefficientCount; ++k) p[k] = values[static_cast<std::size_t>(k)];
  if (options.temperature)
    for (std::size_t t = 0; t < layout.temperature.size(); ++t)
      for (int k = 0; k < layout.temperature[t].degree; ++k)
        p[layout.temperature[t].offset + k] =
            options.temperature->terms[t].slopes[static_cast<std::size_t>(k)] / layout.to_units[layout.temperature[t].offset + k];
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const StaticPoint& pt : obs.points) {
    const Eigen::Vector3d w_b = start.motion({pt.accel_rate, pt.gyro_rate}).rate;
    const Eigen::Matrix3d b =
        model::body_to_table(pt.encoder.inclination, pt.encoder.toolface, mount_of(obs, pt.up));
    sum += model::rot_z(pt.encoder.azimuth) * b * w_b;  // ≈ Rz(−offset) · earth rate
  }
  p[fit_blocks::kNorthOffset.offset] = model::wrap_two_pi(std::atan2(-sum.y(), sum.x())) / kDeg;
  return p;
}

FitModel prepare(const Observations& obs, const FullFitOptions& options) {
  FitModel m = layout(options);
  m.specific_force_ned = obs.site.specific_force_ned();
  m.earth_rate_ned = obs.site.earth_rate();
  m.nominal = obs.nominal;
  const double t0 = options.temperature ? options.temperature->reference_temperature : 0.0;
  for (const StaticPoint& p : obs.points) {
    PreparedPoint q;
    q.table_to_body =
        model::body_to_table(p.encoder.inclination, p.encoder.toolface, mount_of(obs, p.up)).transpose();
    q.azimuth = p.encoder.azimuth;
    q.mid_time = p.start_time + 0.5 * p.duration;
    if (options.temperature) q.temperature_offset = p.temperature - t0;
    m.points.push_back(q);
  }
  for (const RateTurn& t : obs.turns) {
    PreparedTurn q;
    q.table_to_body =
        model::body_to_table(t.encoder.inclination, t.encoder.toolface, mount_of(obs, t.up)).transpose();
    const TurnIntegrals i = turn_integrals(t);
    q.cos_integral = i.cos_integral;
    q.sin_integral = i.sin_integral;
    q.duration = t.duration;
    q.time_integral = 0.5 * ((t.start_time + t.duration) * (t.start_time + t.duration) - t.start_time * t.start_time);
    q.angle = t.angle;
    if (options.temperature) q.temperature_offset = t.temperature - t0;
    m.turns.push_back(q);
  }
  return m;
}

// Null space of the whitened Jacobian (columns scaled to unit norm): the parameters that take part
// in it. Empty when the problem has full rank.
std::vector<std::string> unobservable_parameters(const Eigen::MatrixXd& jacobian, const std::vector<std::string>& names,
                                                double relative_threshold) {
  Eigen::VectorXd norms = jacobian.colwise().norm().transpose();
  std::vector<std::string> out;
  for (Eigen::Index k = 0; k < norms.size(); ++k)
    if (!(norms[k] > 0.0)) out.push_back(names[static_cast<std::size_t>(k)]);
  if (!out.empty()) return out;
  const Eigen::MatrixXd scaled = jacobian * norms.cwiseInverse().asDiagonal();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(scaled, Eigen::ComputeFullV);
  const Eigen::VectorXd& s = svd.singularValues();
  Eigen::VectorXd participation = Eigen::VectorXd::Zero(norms.size());
  for (Eigen::Index j = 0; j < s.size(); ++j)
    if (s[j] <= relative_threshold * s[0]) participation += svd.matrixV().col(j).cwiseAbs2();
  if (s.size() < norms.size())
    for (Eigen::Index j = s.size(); j < norms.size(); ++j) participation += svd.matrixV().col(j).cwiseAbs2();
  for (Eigen::Index k = 0; k < norms.size(); ++k)
    if (std::sqrt(participation[k]) > 0.1) out.push_back(names[static_cast<std::size_t>(k)]);
  return out;
}

[[noreturn]] void throw_unobservable(std::vector<std::string> names, const std::string& why) {
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  throw UnobservableError("full fit: the observations cannot determine " + list + " (" + why +
                              "); the plan needs more positions, headings or turns",
                          std::move(names));
}

}  // namespace

TurnIntegrals turn_integrals(const RateTurn& t) {
  const double d = std::abs(t.angle), v = t.peak_rate, a = t.accel;
  const double sign = t.angle < 0.0 ? -1.0 : 1.0;
  double t_acc, t_flat;
  if (d < v * v / a) {
    t_acc = std::sqrt(d / a);
    t_flat = 0.0;
  } else {
    t_acc = v / a;
    t_flat = (d - v * v / a) / v;
  }
  const double a0 = t.encoder.azimuth, peak = a * t_acc;
  const double s1 = t.motion_start, s2 = s1 + t_acc, s3 = s2 + t_flat, s4 = s3 + t_acc;
  if (s4 > t.duration * (1.0 + 1e-12))
    throw std::invalid_argument("full fit: a rate turn's motion (" + std::to_string(s4) +
                                " s from the window start) outlasts its window (" + std::to_string(t.duration) + " s)");
  auto angle_at = [&](double s) {  // the World's trapezoidal profile (sim/world/world.cpp)
    if (s <= s1) return a0;
    if (s <= s2) return a0 + sign * 0.5 * a * (s - s1) * (s - s1);
    if (s <= s3) return a0 + sign * (0.5 * a * t_acc * t_acc + peak * (s - s2));
    if (s <= s4) return a0 + sign * (d - 0.5 * a * (s4 - s) * (s4 - s));
    return a0 + t.angle;
  };
  TurnIntegrals out;
  // Standstill before and after: constant angle.
  out.cos_integral = s1 * std::cos(a0) + (t.duration - s4) * std::cos(a0 + t.angle);
  out.sin_integral = s1 * std::sin(a0) + (t.duration - s4) * std::sin(a0 + t.angle);
  const GaussLegendre& gl = gauss_legendre();
  const double edges[4] = {s1, s2, s3, s4};
  for (int phase = 0; phase < 3; ++phase) {
    const double lo = edges[phase], hi = edges[phase + 1];
    if (!(hi > lo)) continue;
    // Split long phases so that each piece turns by at most ~1 rad: 20 nodes are then exact to rounding.
    const double turned = std::abs(angle_at(hi) - angle_at(lo));
    const int pieces = std::max(1, static_cast<int>(std::ceil(turned)));
    const double h = (hi - lo) / pieces;
    for (int piece = 0; piece < pieces; ++piece) {
      const double b0 = lo + piece * h, half = 0.5 * h;
      for (int k = 0; k < GaussLegendre::kNodes; ++k) {
        const double s = b0 + half * (1.0 + gl.x[static_cast<std::size_t>(k)]);
        const double wgt = half * gl.w[static_cast<std::size_t>(k)];
        const double ang = angle_at(s);
        out.cos_integral += wgt * std::cos(ang);
        out.sin_integral += wgt * std::sin(ang);
      }
    }
  }
  return out;
}

namespace {

// One whitened problem over a set of observations.
struct Setup {
  FitModel model;
  WhitenedProblem problem;
};

std::unique_ptr<Setup> set_up(const Observations& obs, const FullFitOptions& options,
                              const model::CoefficientSet& scales) {
  auto s = std::make_unique<Setup>();
  s->model = prepare(obs, options);
  const int m = s->model.residuals(), n = s->model.parameters;
  if (m <= n)
    throw_unobservable(s->model.names, std::to_string(m) + " observations for " + std::to_string(n) + " parameters");
  s->problem.model = &s->model;
  const Eigen::VectorXd y = observation_vector(obs);
  Eigen::MatrixXd sigma;
  if (options.noise) {
    const ObservationErrors e = observation_errors(obs, *options.noise, scales);
    s->problem.target = y - e.mean;  // the noise model's mean error (rate ramp) is a known systematic
    sigma = e.covariance;
  } else {
    s->problem.target = y;
    sigma = spread_covariance(obs);
  }
  Eigen::LLT<Eigen::MatrixXd> llt(sigma);
  if (llt.info() != Eigen::Success)
    throw std::invalid_argument(
        "full fit: the observation covariance is not positive definite (a noise model with no noise?); "
        "weight by a noise model that has some");
  s->problem.lower = llt.matrixL();
  return s;
}

// Least squares from `p` (updated in place); the solver's failure is an error.
SolveReport solve(const Setup& s, Eigen::VectorXd& p, const FullFitOptions& options, int& iterations) {
  const SolveReport report = solve_least_squares(s.problem, p, options.max_iterations);
  iterations += report.iterations;
  if (!report.usable) throw std::runtime_error("full fit: the solver failed: " + report.brief);
  return report;
}

Observations without(const Observations& obs, const std::vector<bool>& excluded) {
  Observations out = obs;
  out.points.clear();
  out.turns.clear();
  for (std::size_t k = 0; k < obs.points.size(); ++k)
    if (!excluded[k]) out.points.push_back(obs.points[k]);
  for (std::size_t k = 0; k < obs.turns.size(); ++k)
    if (!excluded[obs.points.size() + k]) out.turns.push_back(obs.turns[k]);
  return out;
}

// The reported diagnostic of each observation (points first, then turns) from its statistic.
std::vector<ObservationDiagnostic> diagnostics_of(const Observations& obs, const std::vector<ShiftStatistic>& stats,
                                                  double scale, const std::vector<bool>& flagged) {
  std::vector<ObservationDiagnostic> out;
  for (std::size_t g = 0; g < stats.size(); ++g) {
    ObservationDiagnostic d;
    if (g < obs.points.size()) {
      d.kind = ObservationDiagnostic::Kind::StaticPoint;
      d.index = g;
      d.up = obs.points[g].up;
      d.heading = obs.points[g].heading;
    } else {
      d.kind = ObservationDiagnostic::Kind::RateTurn;
      d.index = g - obs.points.size();
      d.up = obs.turns[d.index].up;
      d.heading = obs.turns[d.index].angle;
    }
    d.statistic = stats[g].chi2 / scale;
    d.dof = stats[g].dof;
    d.normalised = normal_equivalent(d.statistic, d.dof);
    d.reacquire = flagged[g];
    out.push_back(d);
  }
  return out;
}

// The flag-and-refit loop (docs/model.md §Diagnostics): solves, flags, refits, and puts the
// diagnostics of every observation at the final solution `p` into `result`. Returns the final
// fit's problem (all observations, or the kept ones) and its solver report.
struct Screened {
  std::unique_ptr<Setup> subset;  // the problem without the flagged observations, once there are any
  const Setup* final_setup = nullptr;
  SolveReport report;
};

Screened screen(const Observations& obs, const FullFitOptions& options, const Setup& all,
                const model::CoefficientSet& start, Eigen::VectorXd& p, FullFitResult& result) {
  Screened s;
  s.final_setup = &all;
  s.report = solve(all, p, options, result.iterations);
  // The statistics are always those of the whitened problem of all observations, at the current
  // solution. The worst beyond the threshold is flagged; with exclude_flagged the fit is repeated
  // without the flagged ones (as good as a free shift for each) until no other stands out, else
  // the flagging goes on against the same solution.
  OutlierShiftTest test(all.problem);
  test.linearise(p);
  const std::size_t groups = test.observations();
  std::vector<bool> flagged(groups, false);
  std::vector<ShiftStatistic> stats(groups);
  double scale = 1.0;
  for (;;) {
    test.statistics(flagged, stats);
    // With a noise model the statistics are χ² as they stand; with sample-spread weights they are
    // scaled by a robust χ²/ν of the observations not flagged.
    scale = options.noise ? 1.0 : spread_weight_scale(stats, flagged);
    const std::size_t worst = worst_beyond(stats, flagged, scale, options.reacquire_threshold);
    if (worst == groups) break;
    flagged[worst] = true;
    if (!options.exclude_flagged) continue;
    // The refit starts where a fit of the kept observations alone would (the closed form of the
    // kept ones, else the ideal probe), not from the solution the flagged observation dragged:
    // its result is then that of the kept observations, not of the path through the contaminated
    // fits. Σ keeps the first start's scale factors, so that the refit's Σ is exactly the kept
    // block of the Σ the statistics are whitened with.
    const Observations kept = without(obs, flagged);
    model::CoefficientSet kept_start;
    p = starting_point(kept, options, all.model, kept_start);
    s.subset = set_up(kept, options, start);
    s.final_setup = s.subset.get();
    s.report = solve(*s.subset, p, options, result.iterations);
    test.linearise(p);
  }
  // Each flagged observation's statistic against the others' shifts.
  for (std::size_t g = 0; g < groups; ++g)
    if (flagged[g]) stats[g] = test.statistic_against_others(flagged, g);
  result.diagnostics = diagnostics_of(obs, stats, scale, flagged);
  return s;
}

// χ²/ν of the final problem at its solution, the rank check and the parameter covariance
// (docs/model.md §Uncertainties), scaled by covariance_scale.
Eigen::MatrixXd parameter_uncertainty(const Setup& s, const Eigen::VectorXd& p, const FullFitOptions& options,
                                      FullFitResult& result) {
  const int n = s.model.parameters, m = s.model.residuals();
  Eigen::VectorXd r;
  Eigen::MatrixXd jacobian;
  s.problem.evaluate(p.data(), r, &jacobian);
  result.chi2 = r.squaredNorm();
  result.dof = m - n;
  result.chi2_per_dof = result.chi2 / result.dof;
  result.covariance_scale = options.noise ? 1.0 : std::max(1.0, result.chi2_per_dof);
  // Rank: our own SVD names what is missing; Ceres' DENSE_SVD covariance must agree.
  if (auto missing = unobservable_parameters(jacobian, s.model.names, 1e-10); !missing.empty())
    throw_unobservable(std::move(missing), "the Jacobian is rank-deficient");
  const std::optional<Eigen::MatrixXd> cov = parameter_covariance(s.problem, p);
  if (!cov) {
    auto weakest = unobservable_parameters(jacobian, s.model.names, 1e-7);
    if (weakest.empty()) weakest = s.model.names;
    throw_unobservable(std::move(weakest), "ceres::Covariance found the problem ill-conditioned");
  }
  return *cov * result.covariance_scale;
}

// The coefficients and their engineering values with σ (the parameters are the engineering values).
void put_coefficients(const Eigen::VectorXd& p, const Eigen::MatrixXd& c, const model::NominalScales& nominal,
                      FullFitResult& result) {
  constexpr int kCount = model::kCoefficientCount;
  result.coefficients = model::coefficients_from_values(p.data(), nominal);
  result.covariance = c.topLeftCorner(kCount, kCount);
  const Eigen::VectorXd sd = result.covariance.diagonal().cwiseSqrt();
  result.correlation = sd.cwiseInverse().asDiagonal() * result.covariance * sd.cwiseInverse().asDiagonal();
  for (const model::ParameterBlock& block : model::coefficient_blocks::kAll)
    for (int k = 0; k < block.size(); ++k) {
      const int i = block.offset + k;
      result.values.push_back({block.element_name(k), std::string(block.unit), p[i], sd[i], 2.0 * sd[i]});
    }
}

// The stand as the fit sees it, σ by linear propagation from the parameters' covariance `c`.
StandEstimate stand_estimate(const Eigen::VectorXd& p, const Eigen::MatrixXd& c) {
  const int psi = fit_blocks::kNorthOffset.offset, north = fit_blocks::kTiltNorth.offset,
            east = fit_blocks::kTiltEast.offset;
  static_assert(fit_blocks::kTiltEast.offset == fit_blocks::kTiltNorth.offset + 1);
  StandEstimate s;
  s.north_offset = model::wrap_two_pi(p[psi] * kDeg);
  s.north_offset_sigma = std::sqrt(c(psi, psi)) * kDeg;
  s.tilt_north = p[north] * kArcmin;
  s.tilt_east = p[east] * kArcmin;
  s.tilt = std::hypot(s.tilt_north, s.tilt_east);
  s.tilt_direction = model::wrap_two_pi(std::atan2(-s.tilt_north, s.tilt_east));
  const Eigen::Matrix2d ct = c.block<2, 2>(north, north) * (kArcmin * kArcmin);
  s.tilt_north_sigma = std::sqrt(ct(0, 0));
  s.tilt_east_sigma = std::sqrt(ct(1, 1));
  const double g2 = s.tilt * s.tilt;
  if (g2 > 0.0) {
    const Eigen::Vector2d d_tilt(s.tilt_north / s.tilt, s.tilt_east / s.tilt);
    const Eigen::Vector2d d_dir(-s.tilt_east / g2, s.tilt_north / g2);
    s.tilt_sigma = std::sqrt(d_tilt.dot(ct * d_tilt));
    s.tilt_direction_sigma = std::sqrt(d_dir.dot(ct * d_dir));
  } else {
    s.tilt_sigma = std::sqrt(0.5 * ct.trace());
    s.tilt_direction_sigma = kPi;
  }
  return s;
}

// Every observation's residual per channel (observed − μ − predicted, unwhitened) at the final
// parameters `p`, flagged observations included: `all` is the problem of all of them.
void put_residuals(const Observations& obs, const Setup& all, const Eigen::VectorXd& p, FullFitResult& result) {
  Eigen::VectorXd predicted(all.model.residuals());
  all.model.predict(p.data(), predicted.data());
  const Eigen::VectorXd residual = all.problem.target - predicted;
  for (std::size_t g = 0; g < result.diagnostics.size(); ++g) {
    const Eigen::Matrix<double, 6, 1> r6 = residual.segment<6>(static_cast<Eigen::Index>(6 * g));
    const bool point = g < obs.points.size();  // points: accel, gyro; turns: gyro, accel (observation_vector)
    result.diagnostics[g].accel_residual = point ? r6.head<3>() : r6.tail<3>();
    result.diagnostics[g].gyro_residual = point ? r6.tail<3>() : r6.head<3>();
  }
}

void put_bias_drift(const Eigen::VectorXd& p, const Eigen::MatrixXd& c, FullFitResult& result) {
  Eigen::Vector3d d, ds;
  for (int j = 0; j < 3; ++j) {
    const int i = fit_blocks::kBiasDrift.offset + j;
    d[j] = p[i] * (kDegPerHour / kHour);
    ds[j] = std::sqrt(c(i, i)) * (kDegPerHour / kHour);
  }
  result.bias_drift = d;
  result.bias_drift_sigma = ds;
}

// The estimated polynomials and their terms with σ, from the parameters and covariance in units.
void put_temperature_model(const FitModel& m, const model::TemperatureModel& shape, const Eigen::VectorXd& p,
                           const Eigen::MatrixXd& c, FullFitResult& result) {
  model::TemperatureModel estimated;
  estimated.reference_temperature = shape.reference_temperature;
  for (const TemperatureSlot& slot : m.temperature) {
    model::TemperatureTerm term{slot.coefficient, {}};
    for (int k = 0; k < slot.degree; ++k) {
      const int i = slot.offset + k;
      term.slopes.push_back(p[i]);
      const double sd = std::sqrt(c(i, i));
      result.temperature_values.push_back({m.names[static_cast<std::size_t>(i)], m.units[static_cast<std::size_t>(i)], p[i], sd, 2.0 * sd});
    }
    estimated.terms.push_back(std::move(term));
  }
  result.temperature_model = std::move(estimated);
}

}  // namespace

FullFitResult fit_full(const Observations& obs, const FullFitOptions& options) {
  validate(obs, options);
  model::CoefficientSet start;
  Eigen::VectorXd p = starting_point(obs, options, layout(options), start);
  const std::unique_ptr<Setup> all = set_up(obs, options, start);
  FullFitResult result;
  result.noise_model_weights = options.noise.has_value();
  const Screened screened = screen(obs, options, *all, start, p, result);
  result.solver_report = screened.report.brief;
  put_residuals(obs, *all, p, result);
  const Eigen::MatrixXd c = parameter_uncertainty(*screened.final_setup, p, options, result);
  put_coefficients(p, c, obs.nominal, result);
  result.parameter_names = all->model.names;
  result.parameter_units = all->model.units;
  const Eigen::VectorXd& f = all->model.to_units;
  result.parameter_values = p.cwiseProduct(f);
  result.parameter_covariance = f.asDiagonal() * c * f.asDiagonal();
  result.stand = stand_estimate(p, c);
  if (options.bias_drift) put_bias_drift(p, c, result);
  if (options.temperature)
    put_temperature_model(all->model, *options.temperature, result.parameter_values, result.parameter_covariance, result);
  return result;
}

}  // namespace fogcal::calib
