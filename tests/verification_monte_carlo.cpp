// Monte-Carlo of the verification U against the simulator's truth (docs/benchmarks.md §Verification):
// N worlds from seed S, each calibrated with the full fit on plans/six-position-24.toml and verified
// at the 48 stations of plans/verify-grid.toml; one CSV row per station and angle. Environment:
// FIX=0 the old covariance (the window alone), 1 calib::station_rate_covariance with the span,
// 2 without the span; NOBI=1 / NORRW=1 switch off the bias instability / rate random walk.
//   build/tests/verification_monte_carlo N S > mc.csv
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/verification.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/in_process_bench.hpp"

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

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 10;
  const int first = argc > 2 ? std::atoi(argv[2]) : 1;
  const double gap = envd("GAP", 0.0);
  const auto dwell = static_cast<std::size_t>(envd("DWELL", 6000));
  const int cal_dwell = static_cast<int>(envd("CALDWELL", 0));
  const bool no_bi = envd("NOBI", 0) != 0, no_rrw = envd("NORRW", 0) != 0, no_pos = envd("NOPOS", 0) != 0;
  calib::Plan cal = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/six-position-24.toml");
  if (cal_dwell > 0)
    for (auto& st : cal.steps)
      if (auto* s = std::get_if<calib::StaticStep>(&st)) s->dwell_frames = static_cast<std::size_t>(cal_dwell);
  calib::Plan ver = bench::load_plan(FOGCAL_SOURCE_DIR "/plans/verify-grid.toml");
  for (auto& st : ver.steps) std::get<calib::StationStep>(st).dwell_frames = dwell;
  std::printf("seed,station,inc,az,tf,t,angle,rep,err,U,Ucal,err_truth,err_coef\n");
  for (int s = first; s < first + seeds; ++s) {
    sim::WorldOptions o;
    o.seed = static_cast<std::uint64_t>(s);
    if (no_pos) o.positioning_error = 0.0;
    sim::WorldConfig wc = sim::random_world(o);
    if (no_bi) { for (auto& g : wc.probe.noise.gyro) g.bias_instability = 0; for (auto& a : wc.probe.noise.accel) a.bias_instability = 0; }
    if (no_rrw) for (auto& g : wc.probe.noise.gyro) g.rate_random_walk = 0;
    sim::World w(wc);
    const calib::Observations obs = sim::run_plan(w, cal);
    calib::FullFitOptions fo;
    const calib::ProbeNoiseModel noise = sim::noise_model_of(wc);
    fo.noise = noise;
    const calib::FullFitResult fit = calib::fit_full(obs, fo);
    calib::CalibrationKnowledge k;
    k.nominal = obs.nominal;
    constexpr int kP = calib::CalibrationKnowledge::kParameters;
    k.values = fit.parameter_values.head(kP);
    k.covariance = fit.parameter_covariance.topLeftCorner(kP, kP);
    const calib::CalibrationKnowledge truth = truth_of(wc);
    calib::CalibrationKnowledge coef = k;  // fitted coefficients, true stand
    for (int i = 33; i < 36; ++i) coef.values[i] = truth.values[i];
    const double t_cal_end = w.time();
    for (std::size_t f = 0; f < static_cast<std::size_t>(gap / w.sample_period()); ++f) w.next_frame();
    // stations
    std::vector<calib::StationInput> in(ver.steps.size());
    std::vector<std::size_t> frames(ver.steps.size(), 0);
    std::vector<double> t0(ver.steps.size(), -1);
    sim::run_plan(w, ver, [&](std::size_t step, const sim::Frame& f, bool summarised) {
      if (!summarised) return;
      if (t0[step] < 0) t0[step] = f.time - w.sample_period();
      in[step].accel_rate += f.accel_counts;
      in[step].gyro_rate += f.gyro_counts;
      in[step].encoder = {w.encoder(sim::kAzimuth), w.encoder(sim::kInclination), w.encoder(sim::kToolface)};
      ++frames[step];
    });
    for (std::size_t i = 0; i < in.size(); ++i) {
      const auto& st = std::get<calib::StationStep>(ver.steps[i]);
      const double d = static_cast<double>(frames[i]) * w.sample_period();
      in[i].accel_rate /= d;
      in[i].gyro_rate /= d;
      in[i].set = {st.azimuth, st.inclination, st.toolface};
      calib::TimeSpan span{1e300, -1e300};
      for (const auto& p : obs.points) { span.begin = std::min(span.begin, p.start_time); span.end = std::max(span.end, p.start_time + p.duration); }
      for (const auto& p : obs.turns) { span.begin = std::min(span.begin, p.start_time); span.end = std::max(span.end, p.start_time + p.duration); }
      const int fix = static_cast<int>(envd("FIX", 1));
      if (fix == 0) in[i].rate_covariance = calib::window_rate_covariance(noise, k.coefficients(), d);
      else if (fix == 1) in[i].rate_covariance = calib::station_rate_covariance(noise, k.coefficients(), t0[i], d, span);
      else in[i].rate_covariance = calib::station_rate_covariance(noise, k.coefficients(), t0[i], d, std::nullopt);
      const calib::StationCheck c = calib::check_station(k, in[i]);
      const calib::StationCheck ct = calib::check_station(truth, in[i]);
      const calib::StationCheck cc = calib::check_station(coef, in[i]);
      for (Angle a : calib::kAngles) {
        std::printf("%d,%zu,%.0f,%.0f,%.0f,%.0f,%s,%d,%.6e,%.6e,%.6e,%.6e,%.6e\n", s, i, st.inclination / units::kDeg,
                    st.azimuth / units::kDeg, st.toolface / units::kDeg, t0[i] - t_cal_end, calib::to_string(a), c[a].reported ? 1 : 0,
                    c[a].error / units::kDeg, c[a].expanded_uncertainty / units::kDeg, c[a].calibration_part / units::kDeg,
                    ct[a].error / units::kDeg, cc[a].error / units::kDeg);
      }
    }
    std::fflush(stdout);
  }
}
