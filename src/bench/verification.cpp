// Verification at a run's stations (docs/verification.md): the glue between the run store, the
// coefficient file and the estimation in calib::check_station.
#include "fogcal/bench/verification.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/model/rotation.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/bench/json_text.hpp"

namespace fogcal::bench {

namespace {

using calib::Angle;
using units::kArcmin;
using units::kDeg;
namespace attitude_status = wire::probe::attitude_status;

double deg(double rad) { return rad / kDeg; }

/// The covariance of a window's mean count rates: from the noise model, with the bias's drift since
/// the calibration (calib::station_rate_covariance); without one, each channel's sample spread as
/// white noise over the window's frames.
Eigen::Matrix<double, 6, 6> rate_covariance(const VerificationInputs& in, const calib::CalibrationKnowledge& k,
                                            const calib::StaticPoint& p, double start, double duration, std::size_t frames,
                                            const std::optional<calib::TimeSpan>& calibration) {
  if (in.noise) {
    // A window dated before the calibration ended is on another probe clock (a restart since).
    const bool same_clock = calibration && start >= calibration->end;
    return calib::station_rate_covariance(*in.noise, k.coefficients(), start, duration,
                                          same_clock ? calibration : std::nullopt);
  }
  Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
  const double n = static_cast<double>(std::max<std::size_t>(frames, 1));
  for (int i = 0; i < 3; ++i) {
    c(i, i) = p.accel_spread[i] * p.accel_spread[i] / n;
    c(3 + i, 3 + i) = p.gyro_spread[i] * p.gyro_spread[i] / n;
  }
  return c;
}

/// The span of the probe clock the calibration run's points and turns cover, when the store holds
/// that run of that probe.
std::optional<calib::TimeSpan> calibration_span(const RunStore& store, std::int64_t run, const std::string& probe_serial) {
  try {
    if (store.run(run).probe_serial != probe_serial) return std::nullopt;
  } catch (const StoreError&) {
    return std::nullopt;
  }
  std::optional<calib::TimeSpan> span;
  for (const StepRecord& r : store.steps(run)) {
    if (r.station || r.noise_record) continue;
    const auto [begin, duration] = std::visit([](const auto& o) { return std::pair{o.start_time, o.duration}; }, r.summary);
    if (!span) span = calib::TimeSpan{begin, begin + duration};
    span->begin = std::min(span->begin, begin);
    span->end = std::max(span->end, begin + duration);
  }
  return span;
}

/// The probe's attitude frame to compare: not without an estimate, its window wholly within the
/// dwell's frames; the longest window, the latest among equals.
std::optional<wire::probe::AttitudeFrame> probe_frame(const std::vector<wire::probe::AttitudeFrame>& frames,
                                                      const StepRecord& r, std::string& note) {
  const auto span = static_cast<std::uint32_t>(r.last_sequence - r.first_sequence);
  const auto first = static_cast<std::uint32_t>(r.first_sequence);
  std::optional<wire::probe::AttitudeFrame> best;
  std::size_t without_estimate = 0;
  for (const wire::probe::AttitudeFrame& a : frames) {
    if (a.status & attitude_status::kNoEstimate) {
      ++without_estimate;
      continue;
    }
    const std::uint32_t from = a.first_sequence() - first, to = a.sequence - first;  // modulo 2³²
    if (from > to || to > span) continue;
    if (!best || a.frames >= best->frames) best = a;
  }
  if (!best) {
    if (frames.empty()) note = "the probe sent no attitude frames";
    else if (without_estimate == frames.size()) note = "the probe's attitude frames carry no estimate (no valid coefficient file, or moving)";
    else note = "no attitude frame of the probe has its window within the dwell";
  }
  return best;
}

}  // namespace

calib::CalibrationKnowledge knowledge_of(const CoefficientFile& f, const std::string& source) {
  namespace fb = calib::fit_blocks;
  constexpr int kP = calib::CalibrationKnowledge::kParameters;
  const std::vector<model::ParameterBlock> blocks = calib::fit_parameter_blocks(false);
  const std::vector<std::string> names = model::element_names(blocks);
  if (f.parameter_names.size() < static_cast<std::size_t>(kP) || f.coefficients.size() != static_cast<std::size_t>(model::kCoefficientCount))
    throw InputError(source + ": correlation.parameters: fewer than the full fit's 36 (33 coefficients, north offset, tilt)");
  for (int i = 0; i < kP; ++i)
    if (f.parameter_names[static_cast<std::size_t>(i)] != names[static_cast<std::size_t>(i)])
      throw InputError(source + ": correlation.parameters[" + std::to_string(i) + "]: '" + f.parameter_names[static_cast<std::size_t>(i)] +
                       "', the full fit's is '" + names[static_cast<std::size_t>(i)] + "'");
  if (f.parameter_units[fb::kNorthOffset.offset] != "deg" || f.parameter_units[fb::kTiltNorth.offset] != "arcmin" ||
      f.parameter_units[fb::kTiltEast.offset] != "arcmin")
    throw InputError(source + ": correlation.units: the stand's must be deg, arcmin, arcmin");
  calib::CalibrationKnowledge k;
  k.nominal = f.nominal;
  for (int i = 0; i < model::kCoefficientCount; ++i) k.values[i] = f.coefficients[static_cast<std::size_t>(i)].engineering.estimate;
  // The tilt's components from its size and direction (the fit's: direction = atan2(−north, east)).
  const double tilt = f.tilt_arcmin.estimate, direction = f.tilt_direction_deg.estimate * kDeg;
  k.values[fb::kNorthOffset.offset] = f.north_offset_deg.estimate;
  k.values[fb::kTiltNorth.offset] = -tilt * std::sin(direction);
  k.values[fb::kTiltEast.offset] = tilt * std::cos(direction);
  k.covariance = f.covariance().topLeftCorner(kP, kP);
  return k;
}

calib::CalibrationKnowledge knowledge_at(const CoefficientFile& f, const std::string& source, double temperature_degc) {
  calib::CalibrationKnowledge k = knowledge_of(f, source);
  if (!f.temperature || f.temperature->terms.empty()) return k;
  constexpr int kP = calib::CalibrationKnowledge::kParameters;
  const FileTemperatureModel& m = *f.temperature;
  const double dt = temperature_degc - m.reference_degc;
  // v(T) = L · p: the identity on the 36, and (T − T0)^K on each term a_K of its coefficient.
  const auto n = static_cast<Eigen::Index>(f.parameter_names.size());
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(kP, n);
  l.leftCols(kP).setIdentity();
  for (const FileTemperatureTerm& t : m.terms) {
    const std::optional<model::TemperatureTermName> named = model::parse_temperature_term_name(t.name);
    if (!named)
      throw InputError(source + ": temperature_model: '" + t.name + "' is not COEFFICIENT.tc1, .tc2 or .tc3 of a coefficient");
    const auto it = std::find(f.parameter_names.begin(), f.parameter_names.end(), t.name);
    if (it == f.parameter_names.end())
      throw InputError(source + ": temperature_model: the term '" + t.name + "' is not among correlation.parameters");
    const double power = std::pow(dt, named->power);
    l(named->coefficient, it - f.parameter_names.begin()) = power;
    k.values[named->coefficient] += t.value.estimate * power;
  }
  k.covariance = l * f.covariance() * l.transpose();
  return k;
}

VerificationResult verify_stations(const VerificationInputs& in) {
  const RunStore& store = *in.store;
  const CoefficientFile& file = *in.file;
  const RunHeader run = store.run(in.run);
  if (run.probe_serial != file.probe_serial)
    throw InputError(in.file_path + " is made for probe '" + file.probe_serial + "', run " + std::to_string(in.run) + " of " +
                     store.path() + " is of probe '" + run.probe_serial + "'");
  (void)knowledge_of(file, in.file_path);  // refuses a file without the fit's parameters
  // With a temperature model, the probe's firmware corrects each frame at its own temperature:
  // fogcal does the same over the probe's window (below) to compare like with like.
  const bool per_frame = file.temperature && !file.temperature->terms.empty();
  const model::CoefficientSet at_reference = file.coefficient_set();
  const model::TemperatureModel temperature_model = per_frame ? file.temperature->model() : model::TemperatureModel{};
  const double period = 1.0 / run.sample_rate;

  VerificationResult out;
  out.run = in.run;
  out.probe_serial = run.probe_serial;
  out.bench_name = file.bench_name;
  out.coefficient_file = in.file_path;
  out.coefficients_sha256 = file.content_sha256;
  out.calibration_run = file.run_id;
  const std::optional<calib::TimeSpan> span = calibration_span(store, file.run_id, file.probe_serial);
  out.noise_source = !in.noise ? "the stations' sample spreads (white noise only)"
                     : span    ? in.noise_source + "; the bias's drift since calibration run " + std::to_string(file.run_id)
                               : in.noise_source + "; the bias's drift uncorrelated with the calibration (its run is not in this store)";
  out.encoder_resolution = in.encoder_resolution;
  std::vector<calib::StationCheck> fogcal_checks, probe_checks;
  for (const StepRecord& r : store.steps(in.run)) {
    if (!r.station) continue;
    StationResult st;
    st.step = r.index;
    st.set = *r.station;
    st.point = std::get<calib::StaticPoint>(r.summary);
    st.encoder_resolution = in.encoder_resolution;
    // The coefficients at the dwell's own mean block temperature (the file's temperature model).
    const calib::CalibrationKnowledge k = knowledge_at(file, in.file_path, st.point.temperature);
    st.temperature_model = file.temperature && !file.temperature->terms.empty();
    st.extrapolated = st.temperature_model && !(st.point.temperature >= file.temperature->min_degc &&
                                                st.point.temperature <= file.temperature->max_degc);
    calib::StationInput input;
    input.set = st.set;
    input.encoder = st.point.encoder;
    input.accel_rate = st.point.accel_rate;
    input.gyro_rate = st.point.gyro_rate;
    input.rate_covariance = rate_covariance(in, k, st.point, st.point.start_time, st.point.duration, st.point.samples, span);
    input.encoder_resolution = in.encoder_resolution;
    st.check = calib::check_station(k, input);
    fogcal_checks.push_back(st.check);

    // The probe's own attitude, and fogcal's over the same frames.
    const std::optional<wire::probe::AttitudeFrame> a = probe_frame(store.attitude_frames(in.run, r.index, -1), r, st.probe_note);
    if (a) {
      Eigen::Vector3d accel = Eigen::Vector3d::Zero(), gyro = Eigen::Vector3d::Zero();
      model::BodyMotion motion_sum;  // per_frame: each frame's motion at its own temperature, summed
      std::size_t n = 0;
      double temperature_sum = 0.0;  // °C, the gyro block's channel, as the probe's correction takes it
      const std::uint32_t first = a->first_sequence();
      double window_start = 0.0;
      store.for_each_frame(in.run, r.index, -1, [&](const wire::probe::DataFrame& f) {
        if (f.sequence - first > a->sequence - first) return;  // outside the window (modulo 2³²)
        if (n == 0) window_start = static_cast<double>(f.time_us) * 1e-6 - period;
        for (std::size_t i = 0; i < 3; ++i) {
          accel[static_cast<Eigen::Index>(i)] += f.accel[i];
          gyro[static_cast<Eigen::Index>(i)] += f.gyro[i];
        }
        temperature_sum += f.gyro_temperature_degc();
        if (per_frame) {
          model::CountRates rates;
          for (std::size_t i = 0; i < 3; ++i) {
            rates.accel[static_cast<Eigen::Index>(i)] = f.accel[i] / period;
            rates.gyro[static_cast<Eigen::Index>(i)] = f.gyro[i] / period;
          }
          const model::BodyMotion m =
              model::coefficients_at(at_reference, temperature_model, f.gyro_temperature_degc()).motion(rates);
          motion_sum.specific_force += m.specific_force;
          motion_sum.rate += m.rate;
        }
        ++n;
      });
      if (n != a->frames) {
        st.probe_note = "the store holds " + std::to_string(n) + " of the " + std::to_string(a->frames) + " frames of the probe's window";
      } else {
        const double duration = static_cast<double>(n) * period;
        const calib::CalibrationKnowledge kw =
            knowledge_at(file, in.file_path, temperature_sum / static_cast<double>(n));  // at the window's temperature
        ProbeAttitudeCheck p;
        p.frame = *a;
        calib::StationInput pin = input;
        pin.accel_rate = accel / duration;
        pin.gyro_rate = gyro / duration;
        if (per_frame) {
          // The window's mean motion as the count rates the coefficients at its mean temperature
          // give (exact: the sensor model and its inverse), for measured_attitude and U alike.
          model::BodyMotion mean;
          mean.specific_force = motion_sum.specific_force / static_cast<double>(n);
          mean.rate = motion_sum.rate / static_cast<double>(n);
          const model::CountRates equivalent = kw.coefficients().count_rates(mean);
          pin.accel_rate = equivalent.accel;
          pin.gyro_rate = equivalent.gyro;
        }
        pin.rate_covariance = rate_covariance(in, kw, st.point, window_start, duration, n, span);
        p.fogcal = calib::measured_attitude(kw.coefficients(), pin.accel_rate, pin.gyro_rate);
        pin.measured = calib::ToolAngles{wire::probe::udeg_to_rad(a->inclination_udeg), wire::probe::udeg_to_rad(a->azimuth_udeg),
                                         wire::probe::udeg_to_rad(a->toolface_udeg), wire::probe::udeg_to_rad(a->gyro_toolface_udeg)};
        p.check = calib::check_station(kw, pin);
        for (Angle which : calib::kAngles) {
          const double d = calib::angle_of(*pin.measured, which) - calib::angle_of(p.fogcal, which);
          p.largest_difference = std::max(p.largest_difference, std::abs(which == Angle::Inclination ? d : model::wrap_pi(d)));
        }
        p.agrees = p.largest_difference <= kAgreementMicroDegrees * 1e-6 * kDeg;
        out.probe_agrees = out.probe_agrees && p.agrees;
        out.probe_largest_difference = std::max(out.probe_largest_difference, p.largest_difference);
        ++out.probe_compared;
        probe_checks.push_back(p.check);
        st.probe = p;
      }
    }
    out.stations.push_back(std::move(st));
  }
  if (out.stations.empty())
    throw InputError(store.path() + ": run " + std::to_string(in.run) + " has no completed verification stations");
  out.verdicts = calib::verdicts(fogcal_checks);
  if (!probe_checks.empty()) out.probe_verdicts = calib::verdicts(probe_checks);
  return out;
}

namespace {

nlohmann::json angle_json(const calib::AngleCheck& a) {
  auto judged = [](const std::optional<bool>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  return {{"reported", a.reported},
          {"set_deg", deg(a.set)},
          {"reference_deg", deg(a.reference)},
          {"measured_deg", deg(a.measured)},
          {"error_deg", deg(a.error)},
          {"expanded_uncertainty_k2_deg", deg(a.expanded_uncertainty)},
          {"calibration_part_k2_deg", deg(a.calibration_part)},
          {"normalised_error", a.normalised},
          {"specification", judged(a.spec)},
          {"target", judged(a.target)}};
}

nlohmann::json check_json(const calib::StationCheck& c) {
  nlohmann::json j;
  for (Angle a : calib::kAngles) j[calib::to_string(a)] = angle_json(c[a]);
  j["specification_pass"] = c.spec_pass;
  j["target_pass"] = c.target_pass;
  return j;
}

nlohmann::json verdicts_json(const calib::Verdicts& v) {
  const calib::Tolerances t = calib::Tolerances::defaults();
  return {{"specification",
           {{"pass", v.specification},
            {"inclination_deg", deg(t.spec_inclination)},
            {"azimuth_deg", deg(t.spec_azimuth)},
            {"azimuth_judged_above_inclination_deg", deg(t.azimuth_judged_above)}}},
          {"target",
           {{"pass", v.target()},
            {"tolerances_met", v.target_tolerances},
            {"inclination_deg", deg(t.target_inclination)},
            {"azimuth_deg", deg(t.target_azimuth)},
            {"normalised_errors",
             {{"count", v.consistency.count},
              {"beyond_one", v.consistency.beyond_one},
              {"allowed_beyond_one", v.consistency.allowed},
              {"largest", v.consistency.largest},
              {"consistent", v.consistency.consistent}}}}}};
}

/// Per angle: the largest |error| and |normalised error| and the share within U, over the
/// stations where the angle is reported (for azimuth: judged).
nlohmann::json figures_json(const std::vector<const calib::StationCheck*>& checks) {
  nlohmann::json j;
  for (Angle a : calib::kAngles) {
    double largest = 0.0, largest_n = 0.0;
    std::size_t n = 0, within = 0;
    for (const calib::StationCheck* c : checks) {
      const calib::AngleCheck& x = (*c)[a];
      if (!x.reported || (a == Angle::Azimuth && !x.spec)) continue;
      ++n;
      largest = std::max(largest, std::abs(x.error));
      largest_n = std::max(largest_n, std::abs(x.normalised));
      within += std::abs(x.normalised) <= 1.0;
    }
    j[calib::to_string(a)] = {{"stations", n},
                              {"largest_abs_error_deg", deg(largest)},
                              {"largest_abs_normalised_error", largest_n},
                              {"within_u", n ? static_cast<double>(within) / static_cast<double>(n) : 0.0}};
  }
  return j;
}

}  // namespace

std::string verification_json(const VerificationResult& r) {
  nlohmann::json j;
  j["run"] = r.run;
  j["probe_serial"] = r.probe_serial;
  j["bench"] = r.bench_name;
  j["coefficient_file"] = r.coefficient_file;
  j["coefficients_sha256"] = r.coefficients_sha256;
  j["calibration_run"] = r.calibration_run;
  j["noise_source"] = r.noise_source;
  j["encoder_resolution_arcsec"] = r.encoder_resolution / units::kArcsec;
  j["verdicts"] = verdicts_json(r.verdicts);
  std::vector<const calib::StationCheck*> fogcal, probe;
  for (const StationResult& s : r.stations) {
    fogcal.push_back(&s.check);
    if (s.probe) probe.push_back(&s.probe->check);
  }
  j["figures"] = figures_json(fogcal);
  j["probe"] = {{"stations_compared", r.probe_compared},
                {"agree_to_rounding", r.probe_agrees && r.probe_compared > 0},
                {"largest_difference_udeg", deg(r.probe_largest_difference) * 1e6},
                {"rounding_udeg", kAgreementMicroDegrees},
                {"verdicts", r.probe_verdicts ? verdicts_json(*r.probe_verdicts) : nlohmann::json(nullptr)},
                {"figures", figures_json(probe)}};
  j["stations"] = nlohmann::json::array();
  for (std::size_t i = 0; i < r.stations.size(); ++i) {
    const StationResult& s = r.stations[i];
    nlohmann::json st;
    st["station"] = i + 1;
    st["step"] = s.step;
    st["set"] = {{"inclination_deg", deg(s.set.inclination)}, {"azimuth_deg", deg(s.set.azimuth)}, {"toolface_deg", deg(s.set.toolface)}};
    st["encoder"] = {{"inclination_deg", deg(s.point.encoder.inclination)},
                     {"azimuth_deg", deg(s.point.encoder.azimuth)},
                     {"toolface_deg", deg(s.point.encoder.toolface)}};
    st["frames"] = s.point.samples;
    st["duration_s"] = s.point.duration;
    st["start_time_s"] = s.point.start_time;
    st["temperature_degc"] = s.point.temperature;
    // With the file's temperature model the coefficients were taken at it (docs/verification.md).
    st["coefficients_at_temperature"] = s.temperature_model;
    st["outside_calibrated_range"] = s.extrapolated;
    st["fogcal"] = check_json(s.check);
    if (s.probe) {
      nlohmann::json p = check_json(s.probe->check);
      p["frame"] = {{"sequence", s.probe->frame.sequence},
                    {"frames", s.probe->frame.frames},
                    {"status", s.probe->frame.status},
                    {"time_s", static_cast<double>(s.probe->frame.time_us) * 1e-6}};
      p["fogcal_same_window"] = {{"inclination_deg", deg(s.probe->fogcal.inclination)},
                                 {"azimuth_deg", deg(s.probe->fogcal.azimuth)},
                                 {"toolface_deg", deg(s.probe->fogcal.toolface)},
                                 {"gyro_toolface_deg", deg(s.probe->fogcal.gyro_toolface)}};
      p["largest_difference_udeg"] = deg(s.probe->largest_difference) * 1e6;
      p["agrees_to_rounding"] = s.probe->agrees;
      st["probe"] = p;
    } else {
      st["probe"] = nullptr;
      st["probe_note"] = s.probe_note;
    }
    j["stations"].push_back(st);
  }
  return json_text::pretty(j);
}

}  // namespace fogcal::bench
