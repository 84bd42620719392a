// fogcal report: the calibration certificate, one self-contained HTML file (docs/verification.md
// §Certificate): identity, traceability, the coefficients with U (k = 2), the stand, the fit's
// normalised residuals, the verification with its plots, the noise record's Allan deviation,
// the coefficient file's hashes and its uploads. Inline SVG, no script, no network; A4 print CSS.
#include "report_command.hpp"
#include "command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/build_info.hpp"
#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/record_stream.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/calib/allan.hpp"
#include "fogcal/calib/verification.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "report_svg.hpp"

namespace fogcal::cli {

namespace {

using nlohmann::json;
using svg::escape;

struct ReportOptions {
  std::string store_path, out_path;
  std::optional<std::int64_t> run;
};

std::string fmt(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}
std::string sci(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return b;
}

std::string now_utc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

/// The verification the certificate reports: the latest of `--run` (a verification run or the
/// calibration run it verified), or the store's latest.
bench::VerificationRecord choose(const bench::RunStore& store, std::optional<std::int64_t> run) {
  const std::vector<bench::VerificationRecord> all = store.verifications();
  for (auto it = all.rbegin(); it != all.rend(); ++it)
    if (!run || it->run == *run || it->calibration_run == *run) return *it;
  if (run) {
    store.run(*run);  // "no run N"
    throw bench::InputError(store.path() + ": run " + std::to_string(*run) + " has no verification; run `fogcal verify` first");
  }
  throw bench::InputError(store.path() + ": no verification in this store; run `fogcal verify` first");
}

const char* kCss = R"css(
@page { size: A4; margin: 14mm 13mm 16mm 13mm; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Serif", Georgia, "Times New Roman", serif; font-size: 9.5pt; color: #111; margin: 0; line-height: 1.35; }
main { max-width: 184mm; margin: 0 auto; }
header.cert { border: 2px solid #1f3a5f; padding: 5mm 6mm; margin-bottom: 4mm; }
header.cert .org { font-family: Helvetica, Arial, sans-serif; font-size: 9pt; letter-spacing: .08em; text-transform: uppercase; color: #1f3a5f; }
header.cert h1 { font-size: 19pt; margin: 1mm 0 1mm 0; color: #1f3a5f; font-weight: normal; }
header.cert .number { font-family: "DejaVu Sans Mono", monospace; font-size: 10pt; }
table { border-collapse: collapse; width: 100%; margin: 1.5mm 0 3mm 0; }
th, td { border-bottom: 0.4pt solid #bbb; padding: 0.7mm 1.4mm; text-align: left; vertical-align: top; }
th { background: #eef2f7; font-family: Helvetica, Arial, sans-serif; font-size: 8pt; font-weight: bold; color: #1f3a5f; }
td.n, th.n { text-align: right; font-variant-numeric: tabular-nums; font-family: "DejaVu Sans Mono", monospace; font-size: 8.3pt; white-space: nowrap; }
table.kv td:first-child { width: 42mm; color: #333; font-family: Helvetica, Arial, sans-serif; font-size: 8.5pt; }
table.small td, table.small th { font-size: 7.4pt; padding: 0.4mm 0.8mm; }
table.small td.n, table.small th.n { font-size: 6.9pt; }
table.stations td, table.stations th { padding: 0.3mm 0.55mm; }
table.stations td.n, table.stations th.n { font-size: 6.3pt; }
table.coefficients td { font-size: 7pt; }
h2 { font-family: Helvetica, Arial, sans-serif; font-size: 11.5pt; color: #1f3a5f; border-bottom: 1pt solid #1f3a5f; padding-bottom: 0.6mm; margin: 5mm 0 2mm 0; break-after: avoid; }
h3 { font-family: Helvetica, Arial, sans-serif; font-size: 9.5pt; margin: 3mm 0 1mm 0; break-after: avoid; }
p { margin: 1mm 0 2mm 0; }
.verdicts { display: flex; gap: 3mm; margin: 2mm 0 3mm 0; }
.verdict { flex: 1; border: 1.2pt solid #888; padding: 2mm 3mm; font-family: Helvetica, Arial, sans-serif; }
.verdict .what { font-size: 8pt; color: #333; }
.verdict .result { font-size: 15pt; font-weight: bold; margin-top: 1mm; }
.pass { color: #1b6e20; }
.fail { color: #a31515; }
.verdict.pass { border-color: #1b6e20; }
.verdict.fail { border-color: #a31515; }
td.pass, td.fail { font-family: Helvetica, Arial, sans-serif; font-weight: bold; font-size: 7.6pt; }
.mono { font-family: "DejaVu Sans Mono", monospace; font-size: 8pt; word-break: break-all; }
figure { margin: 2mm 0 3mm 0; break-inside: avoid; }
figure svg { width: 100%; height: auto; display: block; }
figcaption { font-size: 8pt; color: #333; margin-top: 0.8mm; }
.note { font-size: 8pt; color: #333; }
section, table, figure, .verdicts { break-inside: avoid; }
table.long { break-inside: auto; }
table.long tr { break-inside: avoid; }
.signatures { display: flex; gap: 10mm; margin-top: 8mm; break-inside: avoid; }
.signatures div { flex: 1; border-top: 0.6pt solid #333; padding-top: 1mm; font-size: 8.5pt; font-family: Helvetica, Arial, sans-serif; }
footer { margin-top: 6mm; font-size: 7.5pt; color: #555; border-top: 0.4pt solid #bbb; padding-top: 1mm; }
@media screen { body { background: #f3f3f3; } main { background: white; padding: 10mm 12mm; margin: 6mm auto; box-shadow: 0 0 4px #aaa; } }
)css";

std::string row(std::initializer_list<std::string> cells, std::initializer_list<bool> numeric = {}) {
  std::string s = "<tr>";
  std::size_t i = 0;
  auto num = numeric.begin();
  for (const std::string& c : cells) {
    const bool n = i < numeric.size() && num[i];
    s += n ? "<td class=\"n\">" + c + "</td>" : "<td>" + c + "</td>";
    ++i;
  }
  return s + "</tr>\n";
}

std::string kv(const std::string& key, const std::string& value) { return "<tr><td>" + escape(key) + "</td><td>" + value + "</td></tr>\n"; }

std::string pass_cell(const json& v) {
  if (v.is_null()) return "<td class=\"n\">&ndash;</td>";
  return v.get<bool>() ? "<td class=\"pass\">pass</td>" : "<td class=\"fail\">FAIL</td>";
}

std::string verdict_box(const std::string& what, bool pass, const std::string& detail) {
  return "<div class=\"verdict " + std::string(pass ? "pass" : "fail") + "\"><div class=\"what\">" + what + "</div><div class=\"result\">" +
         (pass ? "PASS" : "FAIL") + "</div><div class=\"what\">" + detail + "</div></div>\n";
}

/// "error ± U (En)" cells of one angle of a station, or dashes where it is not reported.
std::string angle_cells(const json& a, int digits) {
  if (!a.at("reported").get<bool>()) return "<td class=\"n\">&ndash;</td><td class=\"n\">&ndash;</td><td class=\"n\">&ndash;</td>";
  return "<td class=\"n\">" + fmt(a.at("error_deg").get<double>(), digits) + "</td><td class=\"n\">" +
         fmt(a.at("expanded_uncertainty_k2_deg").get<double>(), digits) + "</td><td class=\"n\">" + fmt(a.at("normalised_error").get<double>(), 2) +
         "</td>";
}

/// The verification's error plot of one angle against set inclination, with its bands.
std::string error_plot(const json& stations, const char* angle, const std::string& title, double spec, double target, double judged_above) {
  svg::Chart c;
  c.title = title;
  c.x_label = "set inclination (deg)";
  c.y_label = std::string(angle) + " error (deg)";
  c.height = 260;
  c.fit_data = true;
  c.x_ticks = {0, 10, 20, 30, 40, 50, 60, 70, 80, 90};
  c.bands.push_back({-spec, spec, "#eaf3ea", "paper's specification +-" + fmt(spec, 2) + " deg"});
  c.bands.push_back({-target, target, "#c9e4c9", "our target +-" + fmt(target, 2) + " deg"});
  svg::Series fogcal{"fogcal (whole dwell), error +- U(k=2)", "#1f4e79", {}, {}, {}, false, true, "circle"};
  svg::Series probe{"probe's own attitude frame", "#c0562b", {}, {}, {}, false, true, "diamond"};
  // Stations at the same inclination are spread a little so that their bars do not overlap.
  std::map<double, int> seen;
  for (const json& s : stations) {
    const double incl = s.at("set").at("inclination_deg").get<double>();
    const json& a = s.at("fogcal").at(angle);
    if (!a.at("reported").get<bool>() || incl <= judged_above) continue;
    const double x = incl + 0.45 * (seen[incl]++ - 3.5);
    fogcal.x.push_back(x);
    fogcal.y.push_back(a.at("error_deg").get<double>());
    fogcal.error.push_back(a.at("expanded_uncertainty_k2_deg").get<double>());
    if (!s.at("probe").is_null()) {
      probe.x.push_back(x + 0.2);
      probe.y.push_back(s.at("probe").at(angle).at("error_deg").get<double>());
    }
  }
  c.series.push_back(fogcal);
  if (!probe.x.empty()) c.series.push_back(probe);
  return c.render();
}

std::string residual_plot(const calib::FullFitResult& fit) {
  svg::Chart c;
  c.title = "Normalised residual of every static point and rate turn of the calibration";
  c.x_label = "observation (static points 1-" + std::to_string(std::count_if(fit.diagnostics.begin(), fit.diagnostics.end(), [](const auto& d) {
                return d.kind == calib::ObservationDiagnostic::Kind::StaticPoint;
              })) + ", then the turns)";
  c.y_label = "normalised residual (sigma)";
  c.height = 230;
  c.y_guides = {4.0};
  svg::Series points{"static point", "#1f4e79", {}, {}, {}, false, true, "circle"};
  svg::Series turns{"rate turn", "#c0562b", {}, {}, {}, false, true, "square"};
  for (std::size_t i = 0; i < fit.diagnostics.size(); ++i) {
    const calib::ObservationDiagnostic& d = fit.diagnostics[i];
    svg::Series& s = d.kind == calib::ObservationDiagnostic::Kind::StaticPoint ? points : turns;
    s.x.push_back(static_cast<double>(i + 1));
    s.y.push_back(d.normalised);
  }
  c.series = {points, turns};
  c.fit_data = true;
  c.bands.push_back({-1e9, 4.0, "#f1f5fa", "below the re-acquisition threshold, 4 sigma (dashed)"});
  return c.render();
}

/// The Allan deviation of each gyro of the calibration run's first record step, if it has one.
std::optional<std::string> allan_plot(const bench::RunStore& store, std::int64_t run, std::string& caption) {
  const bench::RunHeader h = store.run(run);
  const calib::Plan plan = bench::parse_plan(h.plan_text, store.path() + " (plan of run " + std::to_string(run) + ")");
  for (const bench::StepRecord& r : store.steps(run)) {
    if (!r.noise_record || r.index >= plan.steps.size()) continue;
    const auto* re = std::get_if<calib::RecordStep>(&plan.steps[r.index]);
    if (!re) continue;
    svg::Chart c;
    c.title = "Allan deviation of the gyros, noise record '" + re->label + "' of the calibration";
    c.x_label = "averaging time tau (s)";
    c.y_label = "Allan deviation (deg/h)";
    c.log_x = c.log_y = true;
    c.height = 280;
    const char* names[3] = {"gyro x", "gyro y", "gyro z"};
    const char* colours[3] = {"#1f4e79", "#c0562b", "#2e7d32"};
    std::string terms;
    for (std::size_t axis = 0; axis < 3; ++axis) {
      bench::StoreRecordStream counts(store.read_frames(run, r.index, r.attempt), axis, static_cast<std::uint32_t>(r.first_sequence),
                                      std::get<calib::StaticPoint>(r.summary).samples,
                                      store.path() + " run " + std::to_string(run) + " record '" + re->label + "'");
      bench::AllanInputOptions io;
      io.kind = bench::AllanInputKind::counts;
      io.sample_period = 1.0 / h.sample_rate;
      io.scale = 1.0 / h.probe_type.nominal().gyro[static_cast<Eigen::Index>(axis)];  // the stored frames are in the probe frame
      const bench::AllanInput in = bench::allan_input_from_counts(counts, io);
      const auto m = calib::averaging_factors(in.samples, calib::TauSpacing::octave);
      if (m.empty()) return std::nullopt;
      calib::DeviationOptions d;
      d.sample_period = io.sample_period;
      d.phase_scale = in.phase_scale;
      d.modified = false;
      calib::AllanResult a = calib::allan_deviation(*in.phase, m, d);
      const calib::NoiseFit fit = calib::fit_noise_terms(a);
      svg::Series s{names[axis], colours[axis], {}, {}, {}, true, true, "circle"};
      for (const calib::AllanPoint& p : a.points) {
        s.x.push_back(p.tau);
        s.y.push_back(p.adev / units::kDegPerHour);
      }
      c.series.push_back(s);
      terms += std::string(terms.empty() ? "" : "; ") + names[axis] + ": N = " +
               sci(fit.noise.angle_random_walk / units::kDegPerRootHour, 3) + " deg/sqrt(h), B = " +
               sci(fit.noise.bias_instability / units::kDegPerHour, 3) + " deg/h";
    }
    caption = "Overlapping Allan deviation (octave-spaced tau) of the record's " + std::to_string(std::get<calib::StaticPoint>(r.summary).samples) +
              " frames at the probe type's nominal gyro scale; fitted terms (docs/allan.md): " + terms + ".";
    return c.render();
  }
  return std::nullopt;
}

/// A fit over temperature: one chart per temperature-dependent coefficient against the probe's
/// block temperature: the joint polynomial over the calibrated range with its U (k = 2) band
/// (from the joint covariance of the coefficient and its terms), and each set point's own full
/// fit with its U (docs/verification.md §Certificate).
std::string temperature_chart(const calib::FullFitResult& joint, const bench::SavedTemperatureFit& t, const calib::DegreeChoice& d) {
  const model::TemperatureModel& m = *joint.temperature_model;
  const int c = d.coefficient;
  std::vector<double> slopes;
  for (const model::TemperatureTerm& term : m.terms)
    if (term.coefficient == c) slopes = term.slopes;
  // The coefficient and its terms among the joint fit's parameters.
  std::vector<Eigen::Index> index = {c};
  for (int k = 1; k <= static_cast<int>(slopes.size()); ++k) {
    const auto at = std::find(joint.parameter_names.begin(), joint.parameter_names.end(), model::temperature_term_name(c, k));
    if (at == joint.parameter_names.end()) return {};
    index.push_back(at - joint.parameter_names.begin());
  }
  const calib::EstimatedValue& v = joint.values.at(static_cast<std::size_t>(c));
  svg::Series poly, upper, lower, points;
  poly.label = "joint fit";
  poly.line = true;
  poly.markers = false;
  upper.label = "its U (k=2)";
  upper.colour = lower.colour = "#8fb3d9";
  upper.line = lower.line = true;
  upper.markers = lower.markers = false;
  points.label = "each set point's own fit, U (k=2)";
  points.colour = "#b35900";
  points.marker = "square";
  const int n = 41;
  for (int i = 0; i < n; ++i) {
    const double temperature = t.min_temperature + (t.max_temperature - t.min_temperature) * i / (n - 1);
    const double dt = temperature - m.reference_temperature;
    Eigen::VectorXd g(static_cast<Eigen::Index>(index.size()));
    double value = v.value, power = 1.0;
    g[0] = 1.0;
    for (std::size_t k = 0; k < slopes.size(); ++k) {
      power *= dt;
      value += slopes[k] * power;
      g[static_cast<Eigen::Index>(k + 1)] = power;
    }
    double variance = 0.0;
    for (std::size_t a = 0; a < index.size(); ++a)
      for (std::size_t b = 0; b < index.size(); ++b)
        variance += g[static_cast<Eigen::Index>(a)] * joint.parameter_covariance(index[a], index[b]) * g[static_cast<Eigen::Index>(b)];
    const double u = 2.0 * std::sqrt(std::max(variance, 0.0));
    for (svg::Series* se : {&poly, &upper, &lower}) se->x.push_back(temperature);
    poly.y.push_back(value);
    upper.y.push_back(value + u);
    lower.y.push_back(value - u);
  }
  for (const calib::SetPointFit& sp : t.set_points) {
    if (!sp.fit) continue;
    points.x.push_back(sp.temperature);
    points.y.push_back(sp.fit->values.at(static_cast<std::size_t>(c)).value);
    points.error.push_back(sp.fit->values.at(static_cast<std::size_t>(c)).expanded);
  }
  lower.label.clear();
  svg::Chart chart;
  chart.title = d.name + " against temperature (" + (d.degree == 0 ? std::string("no dependence found") : "degree " + std::to_string(d.degree)) + ")";
  chart.x_label = "probe block temperature (degC)";
  chart.y_label = d.name + " (" + v.unit + ")";
  chart.height = 220;
  chart.series = {upper, lower, poly, points};
  return chart.render();
}

std::string uncertain(const bench::UncertainValue& v, int digits) {
  return fmt(v.estimate, digits) + " &plusmn; " + fmt(v.expanded, digits);
}

int run(const ReportOptions& o) {
  bench::check_output_file(o.out_path);
  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open_existing(o.store_path);
  const bench::VerificationRecord v = choose(*store, o.run);
  const bench::CoefficientFile file = bench::parse_coefficient_file(v.coefficients_json, o.store_path + " (verification " + std::to_string(v.id) + ")");
  const json result = json::parse(v.result);
  // What the certificate stands on must all be in this store: both runs complete and the
  // calibration's saved solution (fogcal solve) that the coefficient file was written from.
  const std::string where = o.store_path + ": verification " + std::to_string(v.id);
  const bench::RunHeader vrun = store->run(v.run);
  if (vrun.status != bench::RunStatus::Complete)
    throw bench::InputError(where + ": its run " + std::to_string(v.run) + " is " + bench::to_string(vrun.status) + ", not complete");
  if (!v.calibration_run)
    throw bench::InputError(where + ": the calibration run of " + v.coefficient_file + " (run " + std::to_string(file.run_id) + " of probe " +
                            file.probe_serial + ") is not in this store; verify into the calibration's run store");
  const bench::RunHeader crun = store->run(*v.calibration_run);
  if (crun.status != bench::RunStatus::Complete)
    throw bench::InputError(where + ": its calibration run " + std::to_string(crun.id) + " is " + bench::to_string(crun.status) + ", not complete");
  const std::optional<bench::SavedSolution> solution = store->solution(file.solution_id);
  if (!solution || solution->run != crun.id)
    throw bench::InputError(where + ": solution " + std::to_string(file.solution_id) + " of run " + std::to_string(crun.id) +
                            ", which the coefficient file was written from, is not in this store (fogcal solve keeps it)");
  const std::vector<std::uint8_t> image = bench::encode_image(file);
  std::vector<bench::UploadRecord> uploads;
  for (const bench::UploadRecord& u : store->uploads())
    if (u.source_sha256 == file.content_sha256) uploads.push_back(u);

  const std::string number = "FOGCAL-" + file.probe_serial + "-R" + std::to_string(file.run_id) + "-V" + std::to_string(v.id);
  const json& verdicts = result.at("verdicts");
  const bool spec = verdicts.at("specification").at("pass").get<bool>(), target = verdicts.at("target").at("pass").get<bool>();
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>Calibration certificate " << escape(number)
    << "</title>\n<style>" << kCss << "</style>\n</head>\n<body>\n<main>\n";
  h << "<header class=\"cert\"><div class=\"org\">" << escape(file.bench_name) << " &middot; fibre-optic-gyro inclinometer calibration bench</div>\n"
    << "<h1>Calibration certificate</h1>\n<div>Certificate number <span class=\"number\">" << escape(number) << "</span> &middot; issued "
    << escape(now_utc()) << "</div>\n<div>Item: downhole survey probe (three FOGs, three quartz flexure accelerometers), serial <b>"
    << escape(file.probe_serial) << "</b>, firmware " << escape(file.probe_firmware) << "</div></header>\n";

  // The verdicts first: what a reader looks for.
  const json& vt = verdicts.at("target");
  const json& ne = vt.at("normalised_errors");
  h << "<div class=\"verdicts\">\n"
    << verdict_box("Paper's specification: inclination &plusmn;0.15&deg;; azimuth &plusmn;1.5&deg; above 3&deg; inclination", spec,
                   std::to_string(result.at("stations").size()) + " verification stations")
    << verdict_box("Our target: inclination &plusmn;0.02&deg;, azimuth &plusmn;0.3&deg;; normalised errors consistent with U", target,
                   std::string("tolerances ") + (vt.at("tolerances_met").get<bool>() ? "met" : "not met") + "; " +
                       std::to_string(ne.at("beyond_one").get<int>()) + " of " + std::to_string(ne.at("count").get<int>()) +
                       " |E<sub>n</sub>| &gt; 1 (at most " + std::to_string(ne.at("allowed_beyond_one").get<int>()) + "), largest " +
                       fmt(ne.at("largest").get<double>(), 2))
    << "</div>\n";

  // 1. Identity and traceability.
  h << "<h2>1 Item, bench and traceability</h2>\n<table class=\"kv\">\n";
  h << kv("Probe", "serial <b>" + escape(file.probe_serial) + "</b>, firmware " + escape(file.probe_firmware));
  h << kv("Bench", escape(file.bench_name) + "; stand " + escape(vrun.turntable) + " (" + std::to_string(vrun.stand_axes) + " axes)");
  h << kv("Stand encoder resolution",
          result.at("encoder_resolution_arcsec").get<double>() > 0
              ? fmt(result.at("encoder_resolution_arcsec").get<double>(), 4) + "&Prime; per count (" +
                    fmt(360.0 * 3600.0 / result.at("encoder_resolution_arcsec").get<double>(), 0) + " counts per revolution)"
              : std::string("not reported by the stand"));
  h << kv("Site", "latitude " + fmt(file.latitude_deg, 6) + "&deg; (geodetic), height " + fmt(file.height_m, 1) + " m");
  h << kv("Gravity g", fmt(file.gravity_m_per_s2, 6) + " m/s&sup2; (" + std::string(file.gravity_surveyed ? "surveyed" : "WGS-84 normal gravity") + ")");
  h << kv("Conventions", "<span class=\"mono\">" + std::string(bench::kConventionId) + "</span> (docs/conventions.md): NED, body z along the tool downhole");
  h << kv("Calibration", "run " + std::to_string(file.run_id) + " started " + escape(file.run_started_at) + ", plan '" + escape(file.plan_name) +
                             "' (SHA-256 <span class=\"mono\">" + escape(file.plan_sha256) + "</span>)");
  h << kv("Fit", "solution " + std::to_string(file.solution_id) + " of " + escape(file.solved_at) + ": full model, " + escape(file.weighting) +
                     (file.noise_source.empty() ? "" : " (" + escape(file.noise_source) + ")") + ", &chi;&sup2;/&nu; = " + fmt(file.chi2_per_dof, 3) +
                     " (&nu; = " + std::to_string(file.dof) + ")");
  h << kv("Probe temperature", "gyro block " + fmt(file.gyro_temperature.mean, 2) + " &deg;C (" + fmt(file.gyro_temperature.min, 2) + " to " +
                                   fmt(file.gyro_temperature.max, 2) + "), accelerometer block " + fmt(file.accel_temperature.mean, 2) + " &deg;C");
  h << kv("Verification", "run " + std::to_string(v.run) + " started " + escape(vrun.started_at) + ", plan '" + escape(vrun.plan_name) +
                              "' (SHA-256 <span class=\"mono\">" + escape(vrun.plan_hash) + "</span>), verified " + escape(v.verified_at));
  h << kv("Software", "fogcal " + escape(file.solution_software_version) + " (commit <span class=\"mono\">" + escape(file.solution_git_commit) +
                          "</span>) solved; fogcal " + escape(file.software_version) + " (<span class=\"mono\">" + escape(file.git_commit) +
                          "</span>) wrote the file; fogcal " + escape(v.software_version) + " (<span class=\"mono\">" + escape(v.git_commit) +
                          "</span>) verified; this certificate by fogcal " + escape(bench::software_version()) + " (<span class=\"mono\">" +
                          escape(bench::git_commit()) + "</span>)");
  h << "</table>\n";

  // 2. The coefficients.
  h << "<h2>2 Coefficients loaded into the probe</h2>\n<p class=\"note\">Estimates of the full-model fit with their expanded uncertainty U "
       "(coverage factor k = 2, about 95 %), in the units of the coefficient file; the correction the probe applies follows from them "
       "(docs/coefficient-file.md).</p>\n<table class=\"small long coefficients\"><tr><th>coefficient</th><th>unit</th><th class=\"n\">estimate</th><th class=\"n\">U (k=2)</th>"
       "<th>coefficient</th><th>unit</th><th class=\"n\">estimate</th><th class=\"n\">U (k=2)</th></tr>\n";
  const std::size_t half = (file.coefficients.size() + 1) / 2;
  for (std::size_t i = 0; i < half; ++i) {
    auto cells = [&](std::size_t k) {
      if (k >= file.coefficients.size()) return std::string("<td></td><td></td><td></td><td></td>");
      const bench::FileCoefficient& c = file.coefficients[k];
      return "<td>" + escape(c.name) + "</td><td>" + escape(c.unit) + "</td><td class=\"n\">" + sci(c.engineering.estimate, 6) + "</td><td class=\"n\">" +
             sci(c.engineering.expanded, 3) + "</td>";
    };
    h << "<tr>" << cells(i) << cells(i + half) << "</tr>\n";
  }
  h << "</table>\n<h3>The stand, as the calibration found it</h3>\n<table class=\"kv\">\n";
  h << kv("Tilt of the azimuth axis", uncertain(file.tilt_arcmin, 4) + "&prime; towards azimuth " + uncertain(file.tilt_direction_deg, 2) + "&deg;");
  h << kv("North offset (heading of azimuth zero)", uncertain(file.north_offset_deg, 4) + "&deg;");
  h << "</table>\n";
  if (file.temperature) {  // a calibration over temperature: the model, and each coefficient against temperature
    const bench::FileTemperatureModel& m = *file.temperature;
    h << "<h3>Temperature model</h3>\n<p class=\"note\">The coefficients above are those at the reference temperature "
      << fmt(m.reference_degc, 1) << " &deg;C; each temperature-dependent one is a polynomial in the probe's block temperature, "
      << "v(T) = v(T<sub>0</sub>) + &Sigma; a<sub>k</sub> (T &minus; T<sub>0</sub>)<sup>k</sup>, which the probe applies from its own "
      << "temperature channel. Calibrated range " << fmt(m.min_degc, 2) << " to " << fmt(m.max_degc, 2)
      << " &deg;C; outside it the probe flags its attitude (docs/model.md &sect;Temperature model).</p>\n"
      << "<table class=\"small\"><tr><th>term</th><th>unit</th><th class=\"n\">estimate</th><th class=\"n\">U (k=2)</th></tr>\n";
    for (const bench::FileTemperatureTerm& t : m.terms)
      h << row({escape(t.name), escape(t.unit), sci(t.value.estimate, 6), sci(t.value.expanded, 3)}, {false, false, true, true});
    h << "</table>\n";
    if (solution->over_temperature && solution->fit.temperature_model) {
      const bench::SavedTemperatureFit& t = *solution->over_temperature;
      for (const calib::DegreeChoice& d : t.degrees)
        if (const std::string chart = temperature_chart(solution->fit, t, d); !chart.empty())
          h << "<figure class=\"temperature\">" << chart << "<figcaption>" << escape(d.name) << ": the joint fit over every temperature "
            << "(degree chosen by the Wald test of its highest term at 1 %) with its U (k = 2), against the full fit of each set point "
            << "alone (" << t.set_points.size() << " set points) with its U.</figcaption></figure>\n";
    }
  }

  // 3. The fit's residuals.
  h << "<h2>3 Calibration residuals</h2>\n";
  h << "<figure>" << residual_plot(solution->fit) << "<figcaption>Each observation's residual, whitened by the noise model, as an equivalent "
      << "normal deviate (docs/model.md &sect;Diagnostics); an observation beyond 4&sigma; is to be re-acquired. Flagged and accepted: "
    << file.flagged.size() << ".</figcaption></figure>\n";

  // 4. Verification.
  const json& stations = result.at("stations");
  h << "<h2>4 Verification at " << stations.size() << " stations of the 3-axis stand</h2>\n<p class=\"note\">The probe, running the coefficient "
    << "file of section 6, was set to each station; its attitude was computed from its raw counts with the coefficients (fogcal) and read "
    << "from its own attitude frames (probe), and compared with the true attitude from the stand's encoders with the tilt and north offset "
    << "above. Error = measured &minus; true; U (k = 2) from the calibration's covariance and the station's own noise ("
    << escape(result.at("noise_source").get<std::string>()) << "); E<sub>n</sub> = error / U. Near vertical (set inclination below 1&deg;) the "
    << "azimuth and high-side toolface are not defined and the gyro toolface (azimuth + toolface) is reported in the azimuth column (G); the "
    << "azimuth is judged against the tolerances above 3&deg; inclination (docs/verification.md).</p>\n";
  h << "<table class=\"small long stations\"><tr><th class=\"n\">#</th><th class=\"n\">incl</th><th class=\"n\">azim</th><th class=\"n\">tface</th>"
       "<th class=\"n\">incl err</th><th class=\"n\">U</th><th class=\"n\">E<sub>n</sub></th><th class=\"n\">azim err</th><th class=\"n\">U</th>"
       "<th class=\"n\">E<sub>n</sub></th><th class=\"n\">tface err</th><th class=\"n\">U</th><th class=\"n\">E<sub>n</sub></th><th>spec</th><th>target</th>"
       "<th class=\"n\">probe incl / azim err</th><th class=\"n\">&Delta; (&micro;&deg;)</th></tr>\n";
  for (const json& s : stations) {
    const json& f = s.at("fogcal");
    const bool vertical = !f.at("azimuth").at("reported").get<bool>();
    std::string probe = "<td class=\"n\">&ndash;</td><td class=\"n\">&ndash;</td>";
    if (!s.at("probe").is_null()) {
      const json& p = s.at("probe");
      probe = "<td class=\"n\">" + fmt(p.at("inclination").at("error_deg").get<double>(), 4) + " / " +
              fmt(p.at(vertical ? "gyro_toolface" : "azimuth").at("error_deg").get<double>(), 3) + (vertical ? "G" : "") + "</td><td class=\"n\">" +
              fmt(p.at("largest_difference_udeg").get<double>(), 2) + "</td>";
    }
    h << "<tr><td class=\"n\">" << s.at("station").get<int>() << "</td><td class=\"n\">" << fmt(s.at("set").at("inclination_deg").get<double>(), 1)
      << "</td><td class=\"n\">" << fmt(s.at("set").at("azimuth_deg").get<double>(), 1) << "</td><td class=\"n\">"
      << fmt(s.at("set").at("toolface_deg").get<double>(), 1) << "</td>" << angle_cells(f.at("inclination"), 4)
      << angle_cells(f.at(vertical ? "gyro_toolface" : "azimuth"), 3) << angle_cells(f.at("toolface"), 4)
      << pass_cell(f.at("specification_pass")) << pass_cell(f.at("target_pass")) << probe << "</tr>\n";
  }
  h << "</table>\n";
  const calib::Tolerances tol = calib::Tolerances::defaults();
  h << "<figure>" << error_plot(stations, "inclination", "Inclination error against set inclination", tol.spec_inclination / units::kDeg,
                                tol.target_inclination / units::kDeg, -1.0)
    << "<figcaption>Inclination error of every station with its U (k = 2), the paper's specification and our target as bands.</figcaption></figure>\n";
  h << "<figure>" << error_plot(stations, "azimuth", "Azimuth error against set inclination (above 3 deg)", tol.spec_azimuth / units::kDeg,
                                tol.target_azimuth / units::kDeg, tol.azimuth_judged_above / units::kDeg)
    << "<figcaption>Azimuth error by gyrocompassing at every station above 3&deg; inclination, with its U (k = 2) and the bands.</figcaption></figure>\n";
  const json& pr = result.at("probe");
  h << "<h3>The probe's own attitude</h3>\n<p>";
  if (pr.at("stations_compared").get<int>() > 0) {
    h << "At " << pr.at("stations_compared").get<int>() << " stations the probe's attitude frame (its coefficients applied to its counts by its "
      << "firmware, over its own averaging window) " << (pr.at("agree_to_rounding").get<bool>() ? "agrees" : "<b>does not agree</b>")
      << " with fogcal's computation from the same frames to the wire's rounding: largest difference "
      << fmt(pr.at("largest_difference_udeg").get<double>(), 3) << " &micro;&deg; (half the 1 &micro;&deg; resolution, "
      << fmt(pr.at("rounding_udeg").get<double>(), 3) << "). Its own verdicts: specification "
      << (pr.at("verdicts").at("specification").at("pass").get<bool>() ? "pass" : "FAIL") << ", target "
      << (pr.at("verdicts").at("target").at("pass").get<bool>() ? "pass" : "FAIL") << ".";
  } else {
    h << "No attitude frame of the probe was compared: " << escape(stations.empty() || stations[0].at("probe_note").is_null() ? std::string("none")
                                                                                                                               : stations[0].at("probe_note").get<std::string>());
  }
  h << "</p>\n";

  // 5. Noise.
  h << "<h2>5 Gyro noise</h2>\n";
  std::string caption;
  if (const std::optional<std::string> plot = allan_plot(*store, crun.id, caption))
    h << "<figure>" << *plot << "<figcaption>" << escape(caption) << "</figcaption></figure>\n";
  else
    h << "<p class=\"note\">The calibration had no noise record (a plan position's <span class=\"mono\">record = {&hellip;}</span>, "
         "docs/plan-format.md): no Allan deviation to show.</p>\n";

  // 6. The file and its uploads.
  h << "<h2>6 Coefficient file and its uploads</h2>\n<table class=\"kv\">\n";
  h << kv("Coefficient file", "<span class=\"mono\">" + escape(v.coefficient_file) + "</span>, schema " + std::to_string(file.schema_version) +
                                  ", written " + escape(file.created_utc));
  h << kv("content_sha256", "<span class=\"mono\">" + escape(file.content_sha256) + "</span>");
  h << kv("Firmware image", std::to_string(image.size()) + " bytes, CRC-32 <span class=\"mono\">" + [&] {
         char b[16];
         std::snprintf(b, sizeof b, "0x%08x", wire::coeff::file_crc32(image));
         return std::string(b);
       }() + "</span>, SHA-256 <span class=\"mono\">" + bench::sha256_hex(image) + "</span>");
  h << "</table>\n";
  if (uploads.empty()) {
    h << "<p class=\"note\">No upload of this file is recorded in the store.</p>\n";
  } else {
    h << "<table class=\"small\"><tr><th>upload</th><th>time (UTC)</th><th>probe</th><th>link</th><th>result</th><th>detail</th></tr>\n";
    for (const bench::UploadRecord& u : uploads)
      h << row({std::to_string(u.id), escape(u.at), escape(u.probe_serial), escape(u.probe_uri), escape(u.result), escape(u.detail)});
    h << "</table>\n";
  }

  h << "<h2>7 Statement</h2>\n<p>The expanded uncertainties are the standard uncertainties multiplied by the coverage factor k = 2, which for a "
       "normal distribution corresponds to a coverage probability of about 95 %, evaluated from the calibration's full covariance and the "
       "noise model of the probe (GUM, JCGM 100). The results refer only to the item calibrated, at the temperatures stated, on the bench "
       "stated. The coefficient file whose hash is given above is the one verified; a probe running another file is not covered by this "
       "certificate.</p>\n";
  h << "<div class=\"signatures\"><div>Calibrated by (name, signature)</div><div>Approved by (name, signature)</div><div>Date</div></div>\n";
  h << "<footer>Certificate " << escape(number) << " &middot; from run store " << escape(o.store_path) << ", verification " << v.id
    << " &middot; fogcal " << escape(bench::software_version()) << " &middot; this certificate may be reproduced in full only.</footer>\n";
  h << "</main>\n</body>\n</html>\n";
  bench::write_file_atomically(o.out_path, h.str());
  std::fprintf(stderr, "fogcal report: certificate %s of probe %s (verification %lld: specification %s, target %s) -> %s\n", number.c_str(),
               file.probe_serial.c_str(), static_cast<long long>(v.id), spec ? "PASS" : "FAIL", target ? "PASS" : "FAIL", o.out_path.c_str());
  return 0;
}

}  // namespace

void add_report_command(CLI::App& app) {
  auto [cmd, o] = add_command<ReportOptions>(
      app, "report", "Write the calibration certificate: one self-contained HTML file (docs/verification.md)", run);
  add_store_option(cmd, o->store_path, "Run store (SQLite) holding the verification")->required();
  add_run_option(cmd, o->run, "A verification run, or the calibration run it verified (default: the latest verification)");
  cmd->add_option("--out", o->out_path, "The HTML file to write (atomically)")->required();
}

}  // namespace fogcal::cli
