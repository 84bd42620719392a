// fogcal allan: Allan and modified Allan deviation, confidence intervals, the noise type per τ and
// Q, N, B, K, R of a static record (docs/allan.md, docs/allan-input.md).
#include "allan_command.hpp"
#include "command.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <future>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <limits>
#include <thread>

#if defined(__linux__)
#include <pthread.h>
#include <sched.h>
#endif

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/bench/allan_store_record.hpp"
#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/allan.hpp"
#include "fogcal/calib/allan_psd.hpp"
#include "fogcal/model/units.hpp"

namespace fogcal::cli {

namespace {

// The command line as given: every value is checked here, so that a bad one is a one-line error
// naming the option with exit status 2 (bench::InputError), not a CLI11 validator's message.
struct AllanArguments {
  std::string input;
  std::string rate, scale, max_taus = "10000", confidence = "0.683", threads, run;
  std::string channel, kind = "rate", units = "rad/s", output_units, taus = "octave", record;
  bool json = false, no_mdev = false;
  std::string csv, svg;
};

// ---- Units ----

/// A rate unit of the input and output, with the units of the five terms that go with it.
struct RateUnit {
  const char* name;   // as on the command line and in headings
  const char* token;  // in CSV column names (docs/conventions.md)
  double si;          // rad/s per unit
  double angle_si;    // rad per unit of its angle (the --scale of counts)
  const char* term_unit[5];
  double term_si[5];  // SI per term unit
};

const RateUnit kUnits[] = {
    {"rad/s", "rad_per_s", 1.0, 1.0, {"rad", "rad/√s", "rad/s", "rad/s^1.5", "rad/s²"}, {1.0, 1.0, 1.0, 1.0, 1.0}},
    {"deg/s", "deg_per_s", units::kDeg, units::kDeg, {"°", "°/√s", "°/s", "°/s^1.5", "°/s²"},
     {units::kDeg, units::kDeg, units::kDeg, units::kDeg, units::kDeg}},
    // FOG practice and the paper's Table 1 (Stable32 users read °/h).
    {"deg/h", "deg_per_h", units::kDegPerHour, units::kDeg, {"µrad", "°/√h", "°/h", "°/h^1.5", "°/h²"},
     {units::kMicroRad, units::kDegPerRootHour, units::kDegPerHour, units::kDegPerHourPow1_5, units::kDegPerHour2}},
};

const RateUnit& rate_unit(const std::string& option, const std::string& text) {
  for (const RateUnit& u : kUnits) {
    const std::string name = u.name;
    if (text == name || (name.starts_with("deg") && text == "°" + name.substr(3))) return u;
  }
  throw bench::InputError(option + ": '" + text + "' is not a unit (rad/s, deg/s or deg/h; °/s and °/h also do)");
}

// ---- Checked values ----

double number(const std::string& option, const std::string& text, double lo, double hi, const std::string& what) {
  double v = 0.0;
  const char* end = text.data() + text.size();
  const auto [p, ec] = std::from_chars(text.data(), end, v);
  if (text.empty() || ec != std::errc() || p != end || !std::isfinite(v))
    throw bench::InputError(option + ": '" + text + "' is not a number");
  if (!(v >= lo && v <= hi)) throw bench::InputError(option + ": " + text + " is out of range: " + what);
  return v;
}

std::int64_t integer(const std::string& option, const std::string& text, std::int64_t lo, std::int64_t hi) {
  std::int64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [p, ec] = std::from_chars(text.data(), end, v);
  if (text.empty() || ec != std::errc() || p != end) throw bench::InputError(option + ": '" + text + "' is not a whole number");
  if (v < lo || v > hi)
    throw bench::InputError(option + ": " + text + " is out of range: " + std::to_string(lo) + " … " + std::to_string(hi));
  return v;
}

constexpr double kMaxRate = 1e7;  // Hz: far above any gyro's output rate, far below nonsense
constexpr std::int64_t kPsdSegments = 32;  // the PSD's segments at most (docs/allan.md §PSD)

// τ (s) as its factor m of τ0 = 1/rate, which must be whole.
std::int64_t whole_periods(const std::string& item, double tau, double rate) {
  const auto k = static_cast<std::int64_t>(std::llround(std::min(tau * rate, 9e18)));
  if (k < 1 || std::abs(static_cast<double>(k) / rate - tau) > 1e-9 * tau)
    throw bench::InputError("--taus: " + item + " s is not a whole number of sample periods (" + std::to_string(1.0 / rate) + " s)");
  return k;
}

struct AllanSettings {
  double rate = 0.0;  // Hz; 0 until known (a run store knows it)
  double scale = 1.0;
  bool counts = false;
  const RateUnit* in = &kUnits[0];
  const RateUnit* out = &kUnits[0];
  std::int64_t max_taus = 10000;
  double confidence = 0.683;
  int threads = 1;
  std::optional<std::int64_t> run;
  std::vector<std::int64_t> tau_list;  // --taus as a list: τ/τ0
};

AllanSettings check(const AllanArguments& a, bool from_store) {
  AllanSettings s;
  if (!a.rate.empty()) s.rate = number("--rate", a.rate, 1e-6, kMaxRate, "a sample rate from 1e-6 to 1e7 Hz");
  if (a.kind != "rate" && a.kind != "counts")
    throw bench::InputError("--input: '" + a.kind + "' is neither rate nor counts");
  s.counts = a.kind == "counts";
  s.in = &rate_unit("--units", a.units);
  s.out = a.output_units.empty() ? s.in : &rate_unit("--output-units", a.output_units);
  if (!a.scale.empty()) s.scale = number("--scale", a.scale, 1e-300, 1e300, "a positive factor");
  s.max_taus = integer("--max-taus", a.max_taus, 1, std::int64_t{1} << 40);
  s.confidence = number("--confidence", a.confidence, 0.01, 0.999, "a probability from 0.01 to 0.999");
  const auto cores = static_cast<std::int64_t>(std::max(1u, std::thread::hardware_concurrency()));
  s.threads = static_cast<int>(a.threads.empty() ? std::min<std::int64_t>(cores, 8) : integer("--threads", a.threads, 1, 256));
  if (!a.run.empty()) s.run = integer("--run", a.run, 1, std::numeric_limits<std::int64_t>::max());
  if (a.taus != "octave" && a.taus != "decade" && a.taus != "all") {  // a comma-separated list of τ in seconds
    std::stringstream ss(a.taus);
    std::string item;
    while (std::getline(ss, item, ',')) {
      double tau = 0.0;
      const auto [p, ec] = std::from_chars(item.data(), item.data() + item.size(), tau);
      if (item.empty() || ec != std::errc() || p != item.data() + item.size() || !std::isfinite(tau))
        throw bench::InputError("--taus: '" + item + "' is not octave, decade, all or a number of seconds");
      if (!(tau > 0.0)) throw bench::InputError("--taus: " + item + " s is not a positive τ");
      s.tau_list.push_back(0);
      if (s.rate == 0.0) continue;  // a run store's rate: checked once it is known
      s.tau_list.back() = whole_periods(item, tau, s.rate);
    }
    if (s.tau_list.empty()) throw bench::InputError("--taus: no τ given");
  }
  if (from_store) {
    if (a.kind != "rate" || !a.scale.empty())
      throw bench::InputError(a.input + ": --input and --scale are for text records; a run store's counts are turned into "
                                        "angle with the probe type's nominal gyro scale");
  } else {
    if (s.rate == 0.0) throw bench::InputError(a.input + ": --rate HZ is needed for a text or CSV record");
    if (s.run || !a.record.empty())
      throw bench::InputError(a.input + ": --run and --record are for a run store, this is a text or CSV record");
  }
  return s;
}

// τ as factors m of τ0.
std::vector<std::int64_t> factors(const AllanArguments& a, const AllanSettings& s, std::int64_t samples) {
  if (a.taus == "octave" || a.taus == "decade" || a.taus == "all") {
    auto m = calib::averaging_factors(samples, calib::parse_tau_spacing(a.taus));
    // Each τ is one O(N) pass (docs/allan.md §Cost): `all` on a long record is O(N²).
    if (static_cast<std::int64_t>(m.size()) > s.max_taus)
      throw bench::InputError("--taus: " + a.taus + " gives " + std::to_string(m.size()) + " τ for " +
                              std::to_string(samples) + " samples (limit --max-taus " + std::to_string(s.max_taus) +
                              "); each τ costs a pass over the record: use octave, decade or a list");
    return m;
  }
  std::vector<std::int64_t> m = s.tau_list;
  std::stringstream ss(a.taus);
  std::string item;
  for (std::int64_t& k : m) {
    std::getline(ss, item, ',');
    if (k == 0) k = whole_periods(item, std::stod(item), s.rate);  // a run store's rate is known now
    if (2 * k >= samples + 1) throw bench::InputError("--taus: " + item + " s is longer than half the record");
  }
  return m;
}

// ---- Outputs ----

double term_in(const calib::Term& t, const RateUnit& u, int k) { return t.value / u.term_si[k]; }

// The calling thread, and the threads it starts, to the lowest scheduling priority (Linux's
// SCHED_IDLE): they run when a core has nothing else to run. Elsewhere, or refused: unchanged.
void idle_priority() {
#if defined(__linux__)
  sched_param none{};
  pthread_setschedparam(pthread_self(), SCHED_IDLE, &none);
#endif
}

std::string fit_warning(const calib::NoiseFit& fit) {
  if (!fit.rejected) return {};
  char text[320];
  std::snprintf(text, sizeof text,
                "the five-term model does not describe the record: chi2/dof = %.3g (dof %d), p = %.2g below %.2g "
                "(docs/allan.md §Fit); the terms' uncertainties are scaled by sqrt(chi2/dof)",
                fit.chi2 / fit.dof, fit.dof, fit.p_value, calib::kFitRejection);
  return text;
}

std::string csv_text(const calib::AllanResult& r, const calib::NoiseFit& fit, const RateUnit& u) {
  std::ostringstream s;
  s.precision(10);
  const std::string t = std::string("_") + u.token;
  s << "tau_s,m,adev" << t << ",adev_lo" << t << ",adev_hi" << t << ",edf,mdev" << t << ",mdev_lo" << t << ",mdev_hi" << t
    << ",mdev_edf,model_adev" << t << ",alpha,noise_type\n";
  const double k = 1.0 / u.si;
  for (const auto& p : r.points) {
    s << p.tau << "," << p.m << "," << k * p.adev << "," << k * p.adev_lo << "," << k * p.adev_hi << "," << p.edf << ","
      << k * p.mdev << "," << k * p.mdev_lo << "," << k * p.mdev_hi << "," << p.mdev_edf << ","
      << k * std::sqrt(model::allan_variance(fit.noise, p.tau)) << ",";
    if (p.noise.identified) s << p.noise.alpha << "," << calib::noise_type_name(p.noise.alpha);
    else s << ",";
    s << "\n";
  }
  return s.str();
}

// A log-log plot: ADEV and MDEV with their intervals, the fitted total and every term, a legend,
// the noise type per τ and decade ticks labelled 10ⁿ.
std::string svg_text(const calib::AllanResult& r, const calib::NoiseFit& fit, const std::string& title, const RateUnit& u,
                     bool with_mdev) {
  const double W = 860, H = 600, left = 90, right = 280, top = 56, bottom = 64;
  const double k = 1.0 / u.si;
  double tmin = r.points.front().tau, tmax = r.points.back().tau, dmin = 1e300, dmax = 0;
  for (const auto& p : r.points) {
    for (double v : {p.adev_lo, p.adev, with_mdev ? p.mdev_lo : 0.0, with_mdev ? p.mdev : 0.0})
      if (v > 0) dmin = std::min(dmin, k * v);
    dmax = std::max({dmax, k * p.adev_hi, with_mdev ? k * p.mdev_hi : 0.0});
  }
  if (!(dmax > 0)) dmax = 1, dmin = 0.1;
  const double lx0 = std::floor(std::log10(tmin)), lx1 = std::max(lx0 + 1, std::ceil(std::log10(tmax)));
  const double ly0 = std::floor(std::log10(dmin)), ly1 = std::max(ly0 + 1, std::ceil(std::log10(dmax)));
  auto X = [&](double t) { return left + (std::log10(t) - lx0) / (lx1 - lx0) * (W - left - right); };
  auto Y = [&](double d) { return top + (ly1 - std::log10(std::max(d, 1e-300))) / (ly1 - ly0) * (H - top - bottom); };
  std::ostringstream s;
  s.precision(6);
  auto power = [](double e) {  // 10 with a superscript exponent
    std::ostringstream t;
    t << "10<tspan dy=\"-6\" font-size=\"10\">" << (e < 0 ? "−" : "") << std::abs(static_cast<int>(e)) << "</tspan>";
    return t.str();
  };
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W << " "
    << H << "\" font-family=\"sans-serif\" font-size=\"13\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << (left + W - right) / 2 << "\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">Allan deviation: "
    << title << "</text>\n";
  // Grid: decades and their 2…9 subdivisions.
  s << "<g stroke=\"#eee\">\n";
  for (double e = lx0; e < lx1; ++e)
    for (int f = 2; f <= 9; ++f)
      s << "<line x1=\"" << X(f * std::pow(10, e)) << "\" y1=\"" << top << "\" x2=\"" << X(f * std::pow(10, e)) << "\" y2=\""
        << H - bottom << "\"/>\n";
  for (double e = ly0; e < ly1; ++e)
    for (int f = 2; f <= 9; ++f)
      s << "<line x1=\"" << left << "\" y1=\"" << Y(f * std::pow(10, e)) << "\" x2=\"" << W - right << "\" y2=\""
        << Y(f * std::pow(10, e)) << "\"/>\n";
  s << "</g>\n<g stroke=\"#bbb\">\n";
  for (double e = lx0; e <= lx1; ++e)
    s << "<line x1=\"" << X(std::pow(10, e)) << "\" y1=\"" << top << "\" x2=\"" << X(std::pow(10, e)) << "\" y2=\""
      << H - bottom << "\"/>\n";
  for (double e = ly0; e <= ly1; ++e)
    s << "<line x1=\"" << left << "\" y1=\"" << Y(std::pow(10, e)) << "\" x2=\"" << W - right << "\" y2=\""
      << Y(std::pow(10, e)) << "\"/>\n";
  s << "</g>\n<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << W - left - right << "\" height=\""
    << H - top - bottom << "\" fill=\"none\" stroke=\"black\"/>\n";
  for (double e = lx0; e <= lx1; ++e)
    s << "<text x=\"" << X(std::pow(10, e)) << "\" y=\"" << H - bottom + 20 << "\" text-anchor=\"middle\">" << power(e)
      << "</text>\n";
  for (double e = ly0; e <= ly1; ++e)
    s << "<text x=\"" << left - 8 << "\" y=\"" << Y(std::pow(10, e)) + 5 << "\" text-anchor=\"end\">" << power(e)
      << "</text>\n";
  s << "<text x=\"" << (left + W - right) / 2 << "\" y=\"" << H - 18 << "\" text-anchor=\"middle\">τ (s)</text>\n"
    << "<text x=\"22\" y=\"" << (top + H - bottom) / 2 << "\" transform=\"rotate(-90 22 " << (top + H - bottom) / 2
    << ")\" text-anchor=\"middle\">σ(τ) (" << u.name << ")</text>\n";
  // The noise type per τ along the top of the plot (α: 2 white PM … −2 RW FM).
  s << "<text x=\"" << left - 16 << "\" y=\"" << top + 14 << "\" text-anchor=\"end\" font-size=\"11\" fill=\"#555\">α</text>\n";
  for (const auto& p : r.points)
    if (p.noise.identified)
      s << "<text x=\"" << X(p.tau) << "\" y=\"" << top + 14 << "\" text-anchor=\"middle\" font-size=\"11\" fill=\"#555\">"
        << (p.noise.alpha < 0 ? "−" : "") << std::abs(p.noise.alpha) << "</text>\n";
  // Fitted terms, each alone (dashed) and the sum (solid).
  const char* colours[5] = {"#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"};
  auto curve = [&](const model::GyroNoise& n, const char* colour, bool total) {
    s << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"" << (total ? 2 : 1.3) << "\""
      << (total ? "" : " stroke-dasharray=\"6,4\"") << " points=\"";
    for (int i = 0; i <= 240; ++i) {
      const double t = std::pow(10.0, std::log10(tmin) + (std::log10(tmax) - std::log10(tmin)) * i / 240.0);
      const double d = k * std::sqrt(model::allan_variance(n, t));
      if (d >= std::pow(10, ly0) && d <= std::pow(10, ly1)) s << X(t) << "," << Y(d) << " ";
    }
    s << "\"/>\n";
  };
  for (int t = 0; t < 5; ++t) {
    if (!(fit.terms[static_cast<std::size_t>(t)].value > 0.0)) continue;
    model::GyroNoise n{};
    const double v = fit.terms[static_cast<std::size_t>(t)].value;
    (t == 0 ? n.quantization : t == 1 ? n.angle_random_walk : t == 2 ? n.bias_instability : t == 3 ? n.rate_random_walk : n.rate_ramp) = v;
    curve(n, colours[t], false);
  }
  curve(fit.noise, "#d62728", true);
  for (const auto& p : r.points) {
    s << "<line stroke=\"black\" x1=\"" << X(p.tau) << "\" y1=\"" << Y(k * p.adev_lo) << "\" x2=\"" << X(p.tau) << "\" y2=\""
      << Y(k * p.adev_hi) << "\"/>\n<circle fill=\"black\" r=\"3\" cx=\"" << X(p.tau) << "\" cy=\"" << Y(k * p.adev) << "\"/>\n";
    if (with_mdev && p.mdev > 0)
      s << "<line stroke=\"#1f4e9a\" x1=\"" << X(p.tau) + 3 << "\" y1=\"" << Y(k * p.mdev_lo) << "\" x2=\"" << X(p.tau) + 3
        << "\" y2=\"" << Y(k * p.mdev_hi) << "\"/>\n<rect fill=\"white\" stroke=\"#1f4e9a\" x=\"" << X(p.tau) + 0.5
        << "\" y=\"" << Y(k * p.mdev) - 2.5 << "\" width=\"5\" height=\"5\"/>\n";
  }
  // Legend.
  const double lx = W - right + 16;
  double ly = top + 8;
  auto entry = [&](const std::string& mark, const std::string& text, const char* colour = "black") {
    s << mark << "<text x=\"" << lx + 30 << "\" y=\"" << ly + 4 << "\" fill=\"" << colour << "\">" << text << "</text>\n";
    ly += 20;
  };
  const std::string conf = std::to_string(static_cast<int>(std::lround(100 * r.confidence))) + " %";
  entry("<circle fill=\"black\" r=\"3\" cx=\"" + std::to_string(lx + 12) + "\" cy=\"" + std::to_string(ly) + "\"/>",
        "ADEV (overlapping), " + conf);
  if (with_mdev)
    entry("<rect fill=\"white\" stroke=\"#1f4e9a\" x=\"" + std::to_string(lx + 9.5) + "\" y=\"" + std::to_string(ly - 2.5) +
              "\" width=\"5\" height=\"5\"/>",
          "MDEV, " + conf, "#1f4e9a");
  entry("<line stroke=\"#d62728\" stroke-width=\"2\" x1=\"" + std::to_string(lx) + "\" y1=\"" + std::to_string(ly) + "\" x2=\"" +
            std::to_string(lx + 24) + "\" y2=\"" + std::to_string(ly) + "\"/>",
        "fit: sum of the terms", "#d62728");
  for (int t = 0; t < 5; ++t) {
    const calib::Term& term = fit.terms[static_cast<std::size_t>(t)];
    char text[160];
    if (term.at_bound)
      std::snprintf(text, sizeof text, "%s = 0 (1σ limit %.3g %s)", term.name.c_str(), term.sigma / u.term_si[t], u.term_unit[t]);
    else
      std::snprintf(text, sizeof text, "%s = %.4g ± %.2g %s", term.name.c_str(), term_in(term, u, t), term.sigma / u.term_si[t],
                    u.term_unit[t]);
    entry("<line stroke=\"" + std::string(colours[t]) + "\" stroke-dasharray=\"6,4\" x1=\"" + std::to_string(lx) + "\" y1=\"" +
              std::to_string(ly) + "\" x2=\"" + std::to_string(lx + 24) + "\" y2=\"" + std::to_string(ly) + "\"/>",
          text, colours[t]);
  }
  char chi[96];
  std::snprintf(chi, sizeof chi, "χ²/ν = %.3g (ν = %d)%s", fit.dof > 0 ? fit.chi2 / fit.dof : 0.0, fit.dof,
                fit.rejected ? ": model rejected" : "");
  entry("", chi, fit.rejected ? "#d62728" : "black");
  entry("", "α: noise type by lag-1 ACF");
  entry("", "2 W PM, 1 F PM, 0 W FM,", "#555");
  entry("", "−1 F FM, −2 RW FM", "#555");
  s << "</svg>\n";
  return s.str();
}

nlohmann::json json_output(const AllanArguments& a, const AllanSettings& st, const bench::AllanInput& in,
                           const calib::AllanResult& r, const calib::NoiseFit& fit, const calib::Psd& psd, bool modified) {
  nlohmann::json j;
  j["input"] = a.input;
  j["channel"] = in.column;
  j["sample_rate_hz"] = st.rate;
  j["samples"] = in.samples;
  j["confidence"] = st.confidence;
  for (const auto& p : r.points) {
    j["taus"].push_back(p.tau);
    j["adev"].push_back(p.adev);
    j["adev_lo"].push_back(p.adev_lo);
    j["adev_hi"].push_back(p.adev_hi);
    j["edf"].push_back(p.edf);
    if (modified) {
      j["mdev"].push_back(p.mdev);
      j["mdev_lo"].push_back(p.mdev_lo);
      j["mdev_hi"].push_back(p.mdev_hi);
      j["mdev_edf"].push_back(p.mdev_edf);
    }
    j["noise_alpha"].push_back(p.noise.identified ? nlohmann::json(p.noise.alpha) : nlohmann::json());
    j["noise_type"].push_back(p.noise.identified ? nlohmann::json(calib::noise_type_name(p.noise.alpha)) : nlohmann::json());
    j["noise_delta"].push_back(p.noise.identified ? nlohmann::json(p.noise.delta) : nlohmann::json());
  }
  for (const auto& t : fit.terms)
    j["terms"][t.name] = {{"value", t.value},          {"sigma", t.sigma},
                          {"unit", t.unit_si},          {"paper_value", t.paper_value},
                          {"paper_sigma", t.paper_sigma}, {"paper_unit", t.paper_unit},
                          {"at_bound", t.at_bound}};
  j["fit"] = {{"chi2", fit.chi2}, {"dof", fit.dof},         {"iterations", fit.iterations}, {"scale", fit.scale},
              {"p_value", fit.p_value}, {"rejected", fit.rejected}};
  j["psd"] = {{"frequency_hz", psd.frequency}, {"density", psd.density}, {"segment", psd.segment}, {"segments", psd.segments}};
  return j;
}

void print_table(const AllanArguments& a, const AllanSettings& st, const bench::AllanInput& in, const calib::AllanResult& r,
                 const calib::NoiseFit& fit, bool modified) {
  const RateUnit& u = *st.out;
  const double k = 1.0 / u.si;
  std::printf("fogcal allan: %s [%s], %lld samples at %g Hz, %s τ, deviations in %s\n", a.input.c_str(), in.column.c_str(),
              static_cast<long long>(in.samples), st.rate, a.taus.c_str(), u.name);
  std::printf("%12s %10s %13s %13s %13s %9s", "tau_s", "m", "adev", "lo", "hi", "edf");
  if (modified) std::printf(" %13s %13s %13s %9s", "mdev", "lo", "hi", "edf");
  std::printf("  %s\n", "noise");
  for (const auto& p : r.points) {
    std::printf("%12.5g %10lld %13.6e %13.6e %13.6e %9.4g", p.tau, static_cast<long long>(p.m), k * p.adev, k * p.adev_lo,
                k * p.adev_hi, p.edf);
    if (modified) std::printf(" %13.6e %13.6e %13.6e %9.4g", k * p.mdev, k * p.mdev_lo, k * p.mdev_hi, p.mdev_edf);
    if (p.noise.identified) std::printf("  %+d %s\n", p.noise.alpha, calib::noise_type_name(p.noise.alpha).c_str());
    else std::printf("  -\n");
  }
  std::printf("(%.1f %% χ² intervals; noise: α of S_y ∝ f^α by the lag-1 autocorrelation, - with fewer than %lld points)\n\n",
              100.0 * st.confidence, static_cast<long long>(calib::kMinNoiseIdPoints));
  std::printf("%-3s %14s %12s %-10s %14s %12s %s\n", "", "value", "±1σ", "unit", "value_si", "±1σ", "unit_si");
  for (std::size_t t = 0; t < fit.terms.size(); ++t) {
    const calib::Term& term = fit.terms[t];
    const int ti = static_cast<int>(t);
    std::printf("%-3s %14.6g %12.3g %-10s %14.6g %12.3g %s%s\n", term.name.c_str(), term_in(term, u, ti),
                term.sigma / u.term_si[t], u.term_unit[t], term.value, term.sigma, term.unit_si.c_str(),
                term.at_bound ? "  (at zero: upper limit)" : "");
  }
  std::printf("fit: chi2/dof = %.3g (dof %d), p = %.2g%s\n", fit.dof > 0 ? fit.chi2 / fit.dof : 0.0, fit.dof, fit.p_value,
              fit.rejected ? ": the model is rejected, see the warning" : "");
}

int run(const AllanArguments& a) {
  const bool from_store = bench::is_run_store(a.input);
  AllanSettings st = check(a, from_store);
  bench::AllanInput in;
  if (from_store) {
    bench::StoreRecordChoice c;
    c.run = st.run;
    c.record = a.record;
    c.channel = a.channel;
    c.rate = st.rate;
    bench::StoreRecord rec = bench::load_store_record(a.input, c, st.threads);
    st.rate = rec.sample_rate;
    in = std::move(rec.input);
  } else {
    bench::AllanInputOptions io;
    io.kind = st.counts ? bench::AllanInputKind::counts : bench::AllanInputKind::rate;
    io.scale = st.scale * (st.counts ? st.in->angle_si : st.in->si);  // to rad per count, or rad/s per unit
    io.channel = a.channel;
    io.sample_period = 1.0 / st.rate;
    io.threads = st.threads;
    in = bench::load_allan_input(a.input, io);
  }
  const std::vector<std::int64_t> m = factors(a, st, in.samples);
  const double tau0 = 1.0 / st.rate;
  calib::DeviationOptions d;
  d.sample_period = tau0;
  d.phase_scale = in.phase_scale;
  d.modified = !a.no_mdev;
  d.confidence = st.confidence;
  d.threads = st.threads;

  calib::AllanResult skeleton;
  skeleton.phase_points = in.samples + 1;
  skeleton.sample_period = tau0;
  for (std::int64_t f : m)
    if (f >= 1 && in.samples + 1 - 2 * f >= 1) {
      calib::AllanPoint p;
      p.m = f;
      p.tau = static_cast<double>(f) * tau0;
      p.terms = in.samples + 1 - 2 * f;
      skeleton.points.push_back(p);
    }
  std::sort(skeleton.points.begin(), skeleton.points.end(), [](const auto& x, const auto& y) { return x.m < y.m; });
  skeleton.points.erase(std::unique(skeleton.points.begin(), skeleton.points.end(),
                                    [](const auto& x, const auto& y) { return x.m == y.m; }),
                        skeleton.points.end());
  if (skeleton.points.empty()) throw bench::InputError(a.input + ": too few samples for any τ");
  // The deviations on every thread first; then the noise types and the PSD (--json), each shared
  // among the threads too. The fit's covariance needs only the factors, N and τ0: it is made from the
  // start on threads of the lowest priority (idle_priority), which take a core only when it would
  // otherwise wait — the deviations' last jobs, the noise types' — and what is left once it is waited
  // for. (At normal priority beside the deviations it left one of their two ranges behind: a tenth
  // of the wall time.)
  auto covariance_job = std::async(st.threads > 1 ? std::launch::async : std::launch::deferred, [&] {
    if (st.threads > 1) idle_priority();
    return calib::fit_covariance(skeleton, st.threads);
  });
  calib::AllanResult r = calib::allan_deviation(*in.phase, m, d);
  auto psd_job = std::async(a.json && st.threads > 1 ? std::launch::async : std::launch::deferred,
                            [&] { return a.json ? calib::welch_psd(*in.phase, tau0, in.phase_scale, 0, kPsdSegments) : calib::Psd{}; });
  calib::identify_noise(*in.phase, r, std::int64_t{1} << 16, st.threads);
  const calib::Psd psd = psd_job.get();
  // The phase is done with: its temporary file's pages are freed on a thread of their own while
  // the covariance and the fit run (freed last, they were the command's last 5 ms at 10^7).
  std::jthread release_phase([phase = std::move(in.phase)]() mutable { phase.reset(); });
  const calib::AvarCovariance prepared = covariance_job.get();
  const calib::NoiseFit fit = calib::fit_noise_terms(r, 12, true, &prepared);
  const std::string warning = fit_warning(fit);
  if (!warning.empty()) std::fprintf(stderr, "fogcal: warning: %s: %s\n", a.input.c_str(), warning.c_str());

  if (!a.csv.empty()) bench::write_file_atomically(a.csv, csv_text(r, fit, *st.out));
  if (!a.svg.empty()) bench::write_file_atomically(a.svg, svg_text(r, fit, a.input + " [" + in.column + "]", *st.out, d.modified));
  if (a.json) std::cout << json_output(a, st, in, r, fit, psd, d.modified).dump(2) << "\n";
  else print_table(a, st, in, r, fit, d.modified);
  return 0;
}

}  // namespace

void add_allan_command(CLI::App& app) {
  auto [c, a] = add_command<AllanArguments>(app, "allan", "Allan deviation, noise types and Q, N, B, K, R of a static record (docs/allan.md)", run);
  c->add_option("INPUT", a->input,
                "Text/CSV file: one column, or one line, of rates or counts; or a run store with a record step "
                "(docs/allan-input.md)")
      ->type_name("FILE")->required();
  c->add_option("--rate", a->rate, "Sample rate, Hz (text/CSV input; a run store knows its rate)")->type_name("HZ");
  c->add_option("--channel", a->channel, "Column name in the file's header line; for a run store gx, gy or gz")->type_name("NAME");
  c->add_option("--run", a->run, "Run store: the run (default: the latest)")->type_name("ID");
  c->add_option("--record", a->record, "Run store: the record step's label (needed if the run has several)")->type_name("LABEL");
  c->add_option("--input", a->kind, "What the column holds: rate (default) or counts (integer angle increments)")->type_name("rate|counts");
  c->add_option("--units", a->units,
                "Rate unit of the input column and of the output: rad/s (default), deg/s or deg/h")->type_name("UNIT");
  c->add_option("--output-units", a->output_units, "Rate unit of the table, CSV and plot if not --units's")->type_name("UNIT");
  c->add_option("--scale", a->scale,
                "Factor on the column: rates × S are in --units; counts × S are angles in its angle (rad or °) (default 1)")->type_name("S");
  c->add_option("--taus", a->taus, "octave (default), decade, all, or a comma list of τ in s")->type_name("TAUS");
  c->add_option("--max-taus", a->max_taus, "Most τ allowed for octave/decade/all (default 10000; each τ is a pass)")->type_name("K");
  c->add_option("--confidence", a->confidence, "Two-sided confidence of the intervals (default 0.683)")->type_name("P");
  c->add_option("--threads", a->threads, "Threads for parsing and the deviations (default: the cores, at most 8)")->type_name("N");
  c->add_flag("--json", a->json, "Print one JSON object (keys taus, adev, terms, ...; SI units)");
  c->add_flag("--no-mdev", a->no_mdev, "Skip the modified Allan deviation");
  c->add_option("--csv", a->csv, "Write the deviations as CSV to FILE")->type_name("FILE");
  c->add_option("--svg", a->svg, "Write a log-log plot to FILE")->type_name("FILE");
}

}  // namespace fogcal::cli
