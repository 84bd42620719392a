// Monte-Carlo of the verification U against the simulator's truth (docs/benchmarks.md §Verification):
// N worlds from seed S, each calibrated with the full fit on plans/six-position-24.toml and verified
// at the 48 stations of plans/verify-grid.toml; one CSV row per station and angle. Environment:
// FIX=0 the old covariance (the window alone), 1 calib::station_rate_covariance with the span,
// 2 without the span; NOBI=1 / NORRW=1 switch off the bias instability / rate random walk.
//   build/tests/verification_monte_carlo N S > mc.csv
// Issue 14's chain (docs/benchmarks.md §Calibration over temperature, the pass probability):
//   PLAN=FILE      the calibration plan (default plans/six-position-24.toml);
//   TEMPERATURE=1  a temperature-dependent truth calibrated at 25, 45, 65 and 85 °C (the block
//                  drifting ±1 °C/h, tests/temperature_runs.hpp) with the soaks of the bench run as
//                  idle probe time before each set point (SOAKS_MIN, default 10.9,78.6,78.1,77.8)
//                  and before the stations (STATION_SOAK_MIN, default 42.8), jointly fitted
//                  (calib::fit_over_temperature, degrees chosen), stations at 55 °C with the
//                  coefficients and covariance at the station's temperature (as bench::knowledge_at);
//   ORDER=reverse  the stations in the opposite order;
//   SUMMARY=1      one row per world instead: the azimuth tolerance (±0.3° above 3°), the whole
//                  target (calib::verdicts), the largest |error| and U of azimuth, the probe time;
//   the station rows end with the azimuth U's parts (k = 2): the calibration's gyro biases, north
//   offset, tilt, and the rest of its covariance, each alone; the station's window alone
//   (window_rate_covariance) and its noise with the drift since the calibration (no Σ_p).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/temperature_fit.hpp"
#include "fogcal/calib/verification.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/model/temperature_model.hpp"

#include <algorithm>
#include <random>
#include <Eigen/Cholesky>
#include <sstream>
#include <vector>

using namespace fogcal;
using calib::Angle;

static double envd(const char* n, double d) { const char* v = std::getenv(n); return v ? std::atof(v) : d; }

calib::CalibrationKnowledge truth_of(const sim::WorldConfig& w) {
  namespace fb = calib::fit_blocks;
  calib::CalibrationKnowledge k;
  k.nominal = w.probe.coefficients.nominal;
  const auto values = model::engineering_values(w.probe.coefficients);
  for (std::size_t i = 0; i < values.size(); ++i) k.values[static_cast<int>(i)] = values[i].value;
  k.values[fb::kNorthOffset.offset] = w.stand.north_offset / units::kDeg;
  k.values[fb::kTiltNorth.offset] = -w.stand.tilt * std::sin(w.stand.tilt_direction) / units::kArcmin;
  k.values[fb::kTiltEast.offset] = w.stand.tilt * std::cos(w.stand.tilt_direction) / units::kArcmin;
  return k;
}

static std::vector<double> envlist(const char* n, std::vector<double> d) {
  const char* v = std::getenv(n);
  if (!v) return d;
  std::vector<double> out;
  std::stringstream ss(v);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(std::atof(item.c_str()));
  return out;
}

static void idle(sim::World& w, double seconds) {
  for (std::size_t f = 0; f < static_cast<std::size_t>(seconds / w.sample_period()); ++f) w.next_frame();
}

/// The calibration's knowledge at `temperature` (°C) from a joint fit over temperature: as
/// bench::knowledge_at does from the file, v(T) = v(T0) + Σ a_k (T − T0)^k and Σ_p = L Σ Lᵀ.
calib::CalibrationKnowledge knowledge_at(const calib::FullFitResult& fit, double reference, double temperature) {
  constexpr int kP = calib::CalibrationKnowledge::kParameters;
  calib::CalibrationKnowledge k;
  const auto n = static_cast<Eigen::Index>(fit.parameter_names.size());
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(kP, n);
  l.leftCols(kP).setIdentity();
  for (Eigen::Index j = 0; j < n; ++j) {
    const std::string& name = fit.parameter_names[static_cast<std::size_t>(j)];
    const std::optional<model::TemperatureTermName> term = model::parse_temperature_term_name(name);
    if (!term) continue;  // one of the 36 (coefficients, stand)
    l(term->coefficient, j) = std::pow(temperature - reference, term->power);
  }
  k.values = l * fit.parameter_values;
  k.covariance = l * fit.parameter_covariance * l.transpose();
  return k;
}

/// `k` with its covariance kept only where both parameters are in [begin, end) (or, `outside`, where neither is).
calib::CalibrationKnowledge only(calib::CalibrationKnowledge k, int begin, int end, bool outside = false) {
  for (int i = 0; i < calib::CalibrationKnowledge::kParameters; ++i)
    for (int j = 0; j < calib::CalibrationKnowledge::kParameters; ++j) {
      const bool in = i >= begin && i < end && j >= begin && j < end;
      const bool out = (i < begin || i >= end) && (j < begin || j >= end);
      if (outside ? !out : !in) k.covariance(i, j) = 0.0;
    }
  return k;
}

/// The azimuth floor of any calibration (FLOOR=1; docs/verification.md §Dwell): each station's
/// mean rate errors predicted at best from the probe's whole record before the first station
/// (`windows` contiguous window means over [0, record_end], the bias an unknown constant:
/// ordinary kriging, per channel), their joint covariance over the stations, through each
/// station's azimuth derivatives; prints each judged station's floor U (k = 2) and the
/// probability, over `draws` Gaussian draws of that joint covariance, that every judged azimuth
/// is within the target's ±0.3°.
void azimuth_floor(int seed, const calib::ProbeNoiseModel& noise, const calib::CalibrationKnowledge& k,
                   const std::vector<calib::StationInput>& in, const std::vector<double>& t0, const std::vector<double>& durations,
                   const std::vector<bool>& judged, double record_end, int windows, int draws) {
  std::vector<std::size_t> stations;
  std::vector<calib::TimeSpan> spans;
  for (std::size_t j = 0; j < in.size(); ++j)
    if (judged[j]) {
      stations.push_back(j);
      spans.push_back({t0[j], t0[j] + durations[j]});
    }
  const model::CoefficientSet c = k.coefficients();
  const Eigen::MatrixXd floor = calib::drift_floor_covariance(noise, c, record_end, windows, spans);
  const auto ns = static_cast<Eigen::Index>(stations.size());
  // Each station's azimuth derivative by its six mean rates (central differences of a window σ).
  Eigen::MatrixXd jac(ns, 6);
  for (Eigen::Index j = 0; j < ns; ++j) {
    const calib::StationInput& x = in[stations[static_cast<std::size_t>(j)]];
    const Eigen::Matrix<double, 6, 6> w = calib::window_rate_covariance(noise, c, durations[stations[static_cast<std::size_t>(j)]]);
    for (int ch = 0; ch < 6; ++ch) {
      const double h = std::sqrt(w(ch, ch));
      Eigen::Vector3d ap = x.accel_rate, am = x.accel_rate, gp = x.gyro_rate, gm = x.gyro_rate;
      if (ch < 3) { ap[ch] += h; am[ch] -= h; } else { gp[ch - 3] += h; gm[ch - 3] -= h; }
      const double d = std::remainder(calib::measured_attitude(c, ap, gp).azimuth - calib::measured_attitude(c, am, gm).azimuth, 2 * M_PI);
      jac(j, ch) = d / (2 * h);
    }
  }
  Eigen::MatrixXd jn = Eigen::MatrixXd::Zero(ns, 6 * ns);
  for (Eigen::Index j = 0; j < ns; ++j) jn.block(j, 6 * j, 1, 6) = jac.row(j);
  const Eigen::MatrixXd azimuth = jn * floor * jn.transpose();
  const Eigen::LLT<Eigen::MatrixXd> llt(azimuth);
  std::mt19937_64 rng(static_cast<std::uint64_t>(seed));
  std::normal_distribution<double> z;
  int pass = 0;
  const double tolerance = calib::Tolerances::defaults().target_azimuth;
  for (int d = 0; d < draws; ++d) {
    Eigen::VectorXd u(ns);
    for (Eigen::Index j = 0; j < ns; ++j) u[j] = z(rng);
    pass += (llt.matrixL() * u).cwiseAbs().maxCoeff() <= tolerance;
  }
  double largest = 0.0;
  for (Eigen::Index j = 0; j < ns; ++j) {
    const std::size_t st = stations[static_cast<std::size_t>(j)];
    largest = std::max(largest, 2 * std::sqrt(azimuth(j, j)));
    std::printf("floor,%d,%zu,%.0f,%.0f,%.0f,%.0f,%.4f\n", seed, st, in[st].set.inclination / units::kDeg,
                in[st].set.azimuth / units::kDeg, in[st].set.toolface / units::kDeg, t0[st] - record_end,
                2 * std::sqrt(azimuth(j, j)) / units::kDeg);
  }
  std::printf("floor-pass,%d,%zu stations,largest floor U %.4f deg,P(every azimuth within %.2f deg) %.4f of %d draws\n", seed,
              stations.size(), largest / units::kDeg, tolerance / units::kDeg, static_cast<double>(pass) / draws, draws);
}

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 10;
  const int first = argc > 2 ? std::atoi(argv[2]) : 1;
  const double gap = envd("GAP", 0.0);
  const auto dwell = static_cast<std::size_t>(envd("DWELL", 6000));
  const int cal_dwell = static_cast<int>(envd("CALDWELL", 0));
  const bool no_bi = envd("NOBI", 0) != 0, no_rrw = envd("NORRW", 0) != 0, no_pos = envd("NOPOS", 0) != 0;
  const bool thermal = envd("TEMPERATURE", 0) != 0, summary = envd("SUMMARY", 0) != 0;
  const char* plan_env = std::getenv("PLAN");
  const char* order_env = std::getenv("ORDER");
  const std::vector<double> soaks = envlist("SOAKS_MIN", {10.9, 78.6, 78.1, 77.8});
  const double station_soak = envd("STATION_SOAK_MIN", 42.8) * 60.0;
  calib::Plan cal = bench::load_plan(plan_env ? plan_env : FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  // A plan over temperature: its first stage's steps (the set points are this program's).
  if (cal.temperatures.size() > 1) cal.steps.resize(cal.temperatures[1].first_step);
  cal.temperatures.clear();
  if (cal_dwell > 0)
    for (auto& st : cal.steps)
      if (auto* s = std::get_if<calib::StaticStep>(&st)) s->dwell_frames = static_cast<std::size_t>(cal_dwell);
  calib::Plan ver = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/verify-grid.toml");
  for (auto& st : ver.steps) std::get<calib::StationStep>(st).dwell_frames = dwell;
  if (order_env && std::string(order_env) == "reverse") std::reverse(ver.steps.begin(), ver.steps.end());
  const std::vector<sim::TemperatureSetPoint> set_points = {{25.0, 1.0}, {45.0, -1.0}, {65.0, 1.0}, {85.0, -1.0}};
  constexpr double kStationTemperature = 55.0, kReference = 25.0;
  const calib::Tolerances tol = calib::Tolerances::defaults();
  if (summary)
    std::printf("seed,azimuth_pass,inclination_pass,consistent,target_pass,beyond_one,allowed,largest_az_err,largest_az_U,"
                "median_az_U,median_az_Ucal,calibration_h,probe_h\n");
  else
    std::printf("seed,station,inc,az,tf,t,angle,rep,err,U,Ucal,err_truth,err_coef,Ucal_gyro_bias,Ucal_north,Ucal_tilt,"
                "Ucal_rest,U_window,U_station\n");
  for (int s = first; s < first + seeds; ++s) {
    sim::WorldOptions o;
    o.seed = static_cast<std::uint64_t>(s);
    if (no_pos) o.positioning_error = 0.0;
    o.temperature_dependent = thermal;
    sim::WorldConfig wc = sim::random_world(o);
    if (no_bi) { for (auto& g : wc.probe.noise.gyro) g.bias_instability = 0; for (auto& a : wc.probe.noise.accel) a.bias_instability = 0; }
    if (no_rrw) for (auto& g : wc.probe.noise.gyro) g.rate_random_walk = 0;
    sim::World w(wc);
    calib::Observations obs;
    if (thermal) {
      for (std::size_t i = 0; i < set_points.size(); ++i) {
        w.set_probe_temperature(set_points[i].temperature);
        idle(w, (i < soaks.size() ? soaks[i] : 0.0) * 60.0);
        calib::Observations part = sim::run_plan_at_temperatures(w, cal, {set_points[i]});
        if (i == 0) obs = part;
        else {
          obs.points.insert(obs.points.end(), part.points.begin(), part.points.end());
          obs.turns.insert(obs.turns.end(), part.turns.begin(), part.turns.end());
        }
      }
    } else {
      obs = sim::run_plan(w, cal);
    }
    const calib::ProbeNoiseModel noise = sim::noise_model_of(wc);
    calib::FullFitResult fit;
    if (thermal) {
      calib::TemperatureFitOptions to;
      to.fit.noise = noise;
      to.reference_temperature = kReference;
      to.per_temperature_fits = false;
      fit = calib::fit_over_temperature(obs, to).joint;
    } else {
      calib::FullFitOptions fo;
      fo.noise = noise;
      fit = calib::fit_full(obs, fo);
    }
    calib::CalibrationKnowledge k;
    k.nominal = obs.nominal;
    constexpr int kP = calib::CalibrationKnowledge::kParameters;
    k.values = fit.parameter_values.head(kP);
    k.covariance = fit.parameter_covariance.topLeftCorner(kP, kP);
    const calib::CalibrationKnowledge truth_reference = truth_of(wc);
    const double t_cal_end = w.time();
    idle(w, gap);
    // stations
    if (thermal) {
      w.set_probe_temperature(kStationTemperature);
      idle(w, station_soak);
    }
    std::vector<calib::StationInput> in(ver.steps.size());
    std::vector<std::size_t> frames(ver.steps.size(), 0);
    std::vector<double> t0(ver.steps.size(), -1), temperature(ver.steps.size(), 0.0);
    const sim::FrameObserver observer = [&](std::size_t step, const sim::Frame& f, bool summarised) {
      if (!summarised) return;
      if (t0[step] < 0) t0[step] = f.time - w.sample_period();
      in[step].accel_rate += f.accel_counts;
      in[step].gyro_rate += f.gyro_counts;
      in[step].encoder = {w.encoder(sim::kAzimuth), w.encoder(sim::kInclination), w.encoder(sim::kToolface)};
      temperature[step] += f.temperature;
      ++frames[step];
    };
    if (thermal) sim::run_plan_at_temperatures(w, ver, {{kStationTemperature, 0.0}}, observer);
    else sim::run_plan(w, ver, observer);
    calib::TimeSpan span{1e300, -1e300};
    for (const auto& p : obs.points) { span.begin = std::min(span.begin, p.start_time); span.end = std::max(span.end, p.start_time + p.duration); }
    for (const auto& p : obs.turns) { span.begin = std::min(span.begin, p.start_time); span.end = std::max(span.end, p.start_time + p.duration); }
    std::vector<calib::StationCheck> checks;
    std::vector<double> az_u, az_ucal;
    bool azimuth_pass = true, inclination_pass = true;
    double largest_az_err = 0.0, largest_az_u = 0.0;
    for (std::size_t i = 0; i < in.size(); ++i) {
      const auto& st = std::get<calib::StationStep>(ver.steps[i]);
      const double d = static_cast<double>(frames[i]) * w.sample_period();
      in[i].accel_rate /= d;
      in[i].gyro_rate /= d;
      in[i].set = {st.azimuth, st.inclination, st.toolface};
      const double station_temperature = temperature[i] / static_cast<double>(frames[i]);
      // The coefficients (and their covariance) at the station's temperature; the truth's likewise.
      const calib::CalibrationKnowledge ks = thermal ? knowledge_at(fit, kReference, station_temperature) : k;
      calib::CalibrationKnowledge truth = truth_reference;
      if (thermal) {
        const auto values = model::engineering_values(model::coefficients_at(wc.probe.coefficients, wc.probe.temperature_model, station_temperature));
        for (std::size_t j = 0; j < values.size(); ++j) truth.values[static_cast<int>(j)] = values[j].value;
      }
      const int fix = static_cast<int>(envd("FIX", 1));
      const Eigen::Matrix<double, 6, 6> window = calib::window_rate_covariance(noise, ks.coefficients(), d);
      if (fix == 0) in[i].rate_covariance = window;
      else if (fix == 1) in[i].rate_covariance = calib::station_rate_covariance(noise, ks.coefficients(), t0[i], d, span);
      else in[i].rate_covariance = calib::station_rate_covariance(noise, ks.coefficients(), t0[i], d, std::nullopt);
      const calib::StationCheck c = calib::check_station(ks, in[i], tol);
      checks.push_back(c);
      if (c[Angle::Azimuth].target) {
        azimuth_pass = azimuth_pass && *c[Angle::Azimuth].target;
        largest_az_err = std::max(largest_az_err, std::abs(c[Angle::Azimuth].error));
        largest_az_u = std::max(largest_az_u, c[Angle::Azimuth].expanded_uncertainty);
        az_u.push_back(c[Angle::Azimuth].expanded_uncertainty);
        az_ucal.push_back(c[Angle::Azimuth].calibration_part);
      }
      if (c[Angle::Inclination].target) inclination_pass = inclination_pass && *c[Angle::Inclination].target;
      if (summary) continue;
      const calib::StationCheck ct = calib::check_station(truth, in[i], tol);
      calib::CalibrationKnowledge coef = ks;  // fitted coefficients, true stand
      for (int j = 33; j < 36; ++j) coef.values[j] = truth.values[j];
      const calib::StationCheck cc = calib::check_station(coef, in[i], tol);
      // The azimuth U's parts (k = 2), each alone.
      namespace cb = model::coefficient_blocks;
      namespace fb = calib::fit_blocks;
      const int gb = cb::kGyroBias.offset, gb_end = gb + 3;
      const calib::StationInput no_noise = [&] { calib::StationInput x = in[i]; x.rate_covariance.setZero(); return x; }();
      const calib::StationCheck c_gb = calib::check_station(only(ks, gb, gb_end), no_noise, tol);
      const calib::StationCheck c_north = calib::check_station(only(ks, fb::kNorthOffset.offset, fb::kNorthOffset.offset + 1), no_noise, tol);
      const calib::StationCheck c_tilt = calib::check_station(only(ks, fb::kTiltNorth.offset, fb::kTiltEast.offset + 1), no_noise, tol);
      calib::CalibrationKnowledge rest = only(ks, gb, gb_end, true);
      rest = only(rest, fb::kNorthOffset.offset, fb::kTiltEast.offset + 1, true);
      const calib::StationCheck c_rest = calib::check_station(rest, no_noise, tol);
      calib::CalibrationKnowledge none = ks;
      none.covariance.setZero();
      calib::StationInput win = in[i];
      win.rate_covariance = window;
      const calib::StationCheck c_win = calib::check_station(none, win, tol);
      const calib::StationCheck c_station = calib::check_station(none, in[i], tol);
      for (Angle a : calib::kAngles) {
        std::printf("%d,%zu,%.0f,%.0f,%.0f,%.0f,%s,%d,%.6e,%.6e,%.6e,%.6e,%.6e,%.4e,%.4e,%.4e,%.4e,%.4e,%.4e\n", s, i,
                    st.inclination / units::kDeg, st.azimuth / units::kDeg, st.toolface / units::kDeg, t0[i] - t_cal_end,
                    calib::to_string(a), c[a].reported ? 1 : 0, c[a].error / units::kDeg,
                    c[a].expanded_uncertainty / units::kDeg, c[a].calibration_part / units::kDeg, ct[a].error / units::kDeg,
                    cc[a].error / units::kDeg, c_gb[a].calibration_part / units::kDeg, c_north[a].calibration_part / units::kDeg,
                    c_tilt[a].calibration_part / units::kDeg, c_rest[a].calibration_part / units::kDeg,
                    c_win[a].expanded_uncertainty / units::kDeg, c_station[a].expanded_uncertainty / units::kDeg);
      }
    }
    if (envd("FLOOR", 0) != 0) {
      std::vector<bool> judged;
      std::vector<double> durations;
      for (std::size_t i = 0; i < checks.size(); ++i) {
        judged.push_back(checks[i][Angle::Azimuth].target.has_value());
        durations.push_back(static_cast<double>(frames[i]) * w.sample_period());
      }
      azimuth_floor(s, noise, k, in, t0, durations, judged, *std::min_element(t0.begin(), t0.end()),
                    static_cast<int>(envd("FLOOR_WINDOWS", 150)), static_cast<int>(envd("FLOOR_DRAWS", 100000)));
      continue;
    }
    if (summary) {
      const calib::Verdicts v = calib::verdicts(checks);
      auto median = [](std::vector<double> x) { std::sort(x.begin(), x.end()); return x.empty() ? 0.0 : x[x.size() / 2]; };
      std::printf("%d,%d,%d,%d,%d,%zu,%zu,%.4f,%.4f,%.4f,%.4f,%.3f,%.3f\n", s, azimuth_pass, inclination_pass,
                  v.consistency.consistent, v.target(), v.consistency.beyond_one, v.consistency.allowed,
                  largest_az_err / units::kDeg, largest_az_u / units::kDeg, median(az_u) / units::kDeg,
                  median(az_ucal) / units::kDeg, t_cal_end / 3600.0, w.time() / 3600.0);
    }
    std::fflush(stdout);
  }
}
