// fogcal allan: Allan deviation, confidence intervals and Q, N, B, K, R of a static record.
#include "allan_command.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <array>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/bench/record_stream.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/calib/allan.hpp"
#include "fogcal/calib/allan_psd.hpp"

namespace fogcal::cli {

namespace {

struct AllanOptions {
  std::string input;
  double rate = 0.0;  // Hz
  std::string channel;
  std::string kind = "rate";
  double scale = 1.0;
  std::string taus = "octave";
  std::int64_t max_taus = 10000;
  bool json = false;
  bool no_mdev = false;
  double confidence = 0.683;
  std::string csv, svg;
  std::optional<std::int64_t> run;  // run-store input: the run (default: the latest)
  std::string record;                // run-store input: the record step's label
};

/// A run store is an SQLite file: its first 16 bytes say so.
bool is_run_store(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char head[16] = {};
  in.read(head, sizeof head);
  return in.gcount() == 16 && std::string(head, 16) == std::string("SQLite format 3\0", 16);
}

/// The record step of a run in a store, as Allan input (docs/allan-input.md §Run store). Sets
/// o.rate to the run's probe rate.
bench::AllanInput load_store_record(AllanOptions& o, bench::AllanInputOptions io) {
  const auto store = bench::RunStore::open_existing(o.input);
  const std::int64_t id = o.run ? *o.run : store->latest_run().value_or(0);
  if (id == 0) throw bench::InputError(o.input + ": the store holds no run");
  const bench::RunHeader h = store->run(id);
  const std::string where = o.input + " run " + std::to_string(id);
  if (o.rate > 0.0 && std::abs(o.rate - h.sample_rate) > 1e-9 * h.sample_rate)
    throw bench::InputError(where + ": --rate " + std::to_string(o.rate) + " Hz, but the run's probe ran at " +
                            std::to_string(h.sample_rate) + " Hz (leave --rate out)");
  o.rate = h.sample_rate;
  const calib::Plan plan = bench::parse_plan(h.plan_text, where + " (plan)");
  std::vector<std::pair<std::string, bench::StepRecord>> records;
  for (const bench::StepRecord& r : store->steps(id))
    if (r.noise_record && r.index < plan.steps.size())
      if (const auto* re = std::get_if<calib::RecordStep>(&plan.steps[r.index])) records.emplace_back(re->label, r);
  std::string labels;
  for (const auto& [label, r] : records) labels += (labels.empty() ? "'" : ", '") + label + "'";
  if (records.empty())
    throw bench::InputError(where + ": no completed record step (a plan position's `record = {...}`, docs/plan-format.md)");
  const bench::StepRecord* chosen = nullptr;
  std::string label;
  for (const auto& [l, r] : records)
    if (o.record.empty() ? records.size() == 1 : l == o.record) chosen = &r, label = l;
  if (!chosen)
    throw bench::InputError(where + (o.record.empty() ? ": several record steps, choose one with --record: "
                                                      : ": no completed record step '" + o.record + "'; it has ") +
                            labels);
  const std::string channels[3] = {"gx", "gy", "gz"};
  std::size_t channel = 3;
  for (std::size_t k = 0; k < 3; ++k)
    if (o.channel == channels[k]) channel = k;
  if (channel == 3)
    throw bench::InputError(where + ": --channel " + (o.channel.empty() ? std::string("is needed") : "'" + o.channel + "' is not a gyro") +
                            " (gx, gy or gz)");
  io.kind = bench::AllanInputKind::counts;
  io.sample_period = 1.0 / h.sample_rate;
  io.scale = 1.0 / h.nominal.gyro;  // rad per count, the probe type's nominal scale
  bench::StoreRecordStream stream(store->read_frames(id, chosen->index, chosen->attempt),
                           channel, static_cast<std::uint32_t>(chosen->first_sequence),
                           std::get<calib::StaticPoint>(chosen->summary).samples,
                           where + " record '" + label + "' " + o.channel);
  bench::AllanInput in = bench::allan_input_from_counts(stream, io);
  in.column = "record '" + label + "' " + o.channel;
  return in;
}

std::vector<std::int64_t> factors(const AllanOptions& o, std::int64_t samples) {
  if (o.taus == "octave" || o.taus == "decade" || o.taus == "all") {
    auto m = calib::averaging_factors(samples, calib::parse_tau_spacing(o.taus));
    // Each τ is one O(N) pass (docs/allan.md §Cost): `all` on a long record is O(N²).
    if (static_cast<std::int64_t>(m.size()) > o.max_taus)
      throw CLI::ValidationError("--taus", o.taus + " gives " + std::to_string(m.size()) + " τ for " +
                                               std::to_string(samples) + " samples (limit --max-taus " +
                                               std::to_string(o.max_taus) +
                                               "); each τ costs a pass over the record: use octave, decade or a list");
    return m;
  }
  std::vector<std::int64_t> m;  // a comma-separated list of τ in seconds
  std::stringstream ss(o.taus);
  std::string item;
  while (std::getline(ss, item, ',')) {
    double tau = 0.0;
    try {
      tau = std::stod(item);
    } catch (const std::exception&) {
      throw CLI::ValidationError("--taus", "'" + item + "' is not octave, decade, all or a number of seconds");
    }
    const auto k = static_cast<std::int64_t>(std::llround(tau * o.rate));
    if (k < 1 || std::abs(static_cast<double>(k) / o.rate - tau) > 1e-9 * tau)
      throw CLI::ValidationError("--taus", item + " s is not a whole number of sample periods");
    if (2 * k >= samples + 1) throw CLI::ValidationError("--taus", item + " s is longer than half the record");
    m.push_back(k);
  }
  return m;
}

// Writes through a temporary beside the target, renamed into place: never half a file.
void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream f(tmp, std::ios::binary);
    f << text;
    f.close();
    if (!f) {
      std::filesystem::remove(tmp);
      throw std::runtime_error("cannot write " + path);
    }
  }
  std::filesystem::rename(tmp, path);
}

std::string csv_text(const calib::AllanResult& r, const calib::NoiseFit& fit) {
  std::ostringstream s;
  s.precision(10);
  s << "tau_s,m,adev_rad_per_s,adev_lo,adev_hi,edf,mdev_rad_per_s,mdev_lo,mdev_hi,mdev_edf,model_adev\n";
  for (const auto& p : r.points)
    s << p.tau << "," << p.m << "," << p.adev << "," << p.adev_lo << "," << p.adev_hi << "," << p.edf << ","
      << p.mdev << "," << p.mdev_lo << "," << p.mdev_hi << "," << p.mdev_edf << ","
      << std::sqrt(model::allan_variance(fit.noise, p.tau)) << "\n";
  return s.str();
}

std::string svg_text(const calib::AllanResult& r, const calib::NoiseFit& fit, const std::string& title) {
  const double W = 760, H = 520, left = 90, right = 20, top = 40, bottom = 60;
  double tmin = r.points.front().tau, tmax = r.points.back().tau, dmin = 1e300, dmax = 0;
  for (const auto& p : r.points) {
    dmin = std::min({dmin, p.adev_lo > 0 ? p.adev_lo : p.adev});
    dmax = std::max(dmax, p.adev_hi);
  }
  const double lx0 = std::floor(std::log10(tmin)), lx1 = std::ceil(std::log10(tmax));
  const double ly0 = std::floor(std::log10(dmin)), ly1 = std::ceil(std::log10(dmax));
  auto X = [&](double t) { return left + (std::log10(t) - lx0) / std::max(1.0, lx1 - lx0) * (W - left - right); };
  auto Y = [&](double d) {
    return top + (ly1 - std::log10(std::max(d, 1e-300))) / std::max(1.0, ly1 - ly0) * (H - top - bottom);
  };
  std::ostringstream s;
  s.precision(6);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">Allan deviation: " << title
    << "</text>\n<g stroke=\"#ddd\">\n";
  for (double e = lx0; e <= lx1; ++e)
    s << "<line x1=\"" << X(std::pow(10, e)) << "\" y1=\"" << top << "\" x2=\"" << X(std::pow(10, e)) << "\" y2=\""
      << H - bottom << "\"/>\n";
  for (double e = ly0; e <= ly1; ++e)
    s << "<line x1=\"" << left << "\" y1=\"" << Y(std::pow(10, e)) << "\" x2=\"" << W - right << "\" y2=\""
      << Y(std::pow(10, e)) << "\"/>\n";
  s << "</g>\n";
  for (double e = lx0; e <= lx1; ++e)
    s << "<text x=\"" << X(std::pow(10, e)) << "\" y=\"" << H - bottom + 18 << "\" text-anchor=\"middle\">1e" << e
      << "</text>\n";
  for (double e = ly0; e <= ly1; ++e)
    s << "<text x=\"" << left - 6 << "\" y=\"" << Y(std::pow(10, e)) + 4 << "\" text-anchor=\"end\">1e" << e
      << "</text>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"" << H - 15 << "\" text-anchor=\"middle\">τ (s)</text>\n"
    << "<text x=\"20\" y=\"" << H / 2 << "\" transform=\"rotate(-90 20 " << H / 2
    << ")\" text-anchor=\"middle\">σ(τ) (rad/s)</text>\n";
  // Fitted terms, each alone and the sum.
  const char* colours[5] = {"#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"};
  for (int k = -1; k < 5; ++k) {
    model::GyroNoise n{};
    if (k < 0) n = fit.noise;
    else if (fit.terms[static_cast<std::size_t>(k)].value <= 0.0) continue;
    else {
      const double v = fit.terms[static_cast<std::size_t>(k)].value;
      (k == 0 ? n.quantization : k == 1 ? n.angle_random_walk : k == 2 ? n.bias_instability
       : k == 3 ? n.rate_random_walk : n.rate_ramp) = v;
    }
    s << "<polyline fill=\"none\" stroke=\"" << (k < 0 ? "#d62728" : colours[k]) << "\" stroke-width=\""
      << (k < 0 ? 2 : 1) << "\"" << (k < 0 ? "" : " stroke-dasharray=\"5,4\"") << " points=\"";
    for (int i = 0; i <= 200; ++i) {
      const double t = std::pow(10.0, std::log10(tmin) + (std::log10(tmax) - std::log10(tmin)) * i / 200.0);
      const double d = std::sqrt(model::allan_variance(n, t));
      if (d >= std::pow(10, ly0) && d <= std::pow(10, ly1)) s << X(t) << "," << Y(d) << " ";
    }
    s << "\"/>\n";
    if (k >= 0)
      s << "<text x=\"" << W - right - 150 << "\" y=\"" << top + 16 * (k + 1) << "\" fill=\"" << colours[k] << "\">"
        << fit.terms[static_cast<std::size_t>(k)].name << " = " << fit.terms[static_cast<std::size_t>(k)].paper_value
        << " " << fit.terms[static_cast<std::size_t>(k)].paper_unit << "</text>\n";
  }
  for (const auto& p : r.points) {
    s << "<line stroke=\"black\" x1=\"" << X(p.tau) << "\" y1=\"" << Y(p.adev_lo) << "\" x2=\"" << X(p.tau)
      << "\" y2=\"" << Y(p.adev_hi) << "\"/>\n<circle fill=\"black\" r=\"2.5\" cx=\"" << X(p.tau) << "\" cy=\""
      << Y(p.adev) << "\"/>\n";
  }
  s << "</svg>\n";
  return s.str();
}

int run(AllanOptions o) {
  bench::AllanInputOptions io;
  io.kind = o.kind == "counts" ? bench::AllanInputKind::counts : bench::AllanInputKind::rate;
  io.scale = o.scale;
  io.channel = o.channel;
  const bool from_store = is_run_store(o.input);
  if (!from_store && !(o.rate > 0.0)) throw bench::InputError(o.input + ": --rate HZ is needed for a text or CSV record");
  if (!from_store && (o.run || !o.record.empty()))
    throw bench::InputError(o.input + ": --run and --record are for a run store, this is a text or CSV record");
  io.sample_period = from_store ? 1.0 : 1.0 / o.rate;
  const bench::AllanInput in = from_store ? load_store_record(o, io) : bench::load_allan_input(o.input, io);
  io.sample_period = 1.0 / o.rate;
  const auto m = factors(o, in.samples);
  if (m.empty()) throw bench::InputError(o.input + ": too few samples for any τ");
  calib::DeviationOptions d;
  d.sample_period = io.sample_period;
  d.phase_scale = in.phase_scale;
  d.modified = !o.no_mdev;
  d.confidence = o.confidence;
  calib::AllanResult r = calib::allan_deviation(*in.phase, m, d);
  const calib::NoiseFit fit = calib::fit_noise_terms(r);
  const calib::Psd psd = calib::welch_psd(*in.phase, io.sample_period, in.phase_scale);

  if (!o.csv.empty()) write_atomically(o.csv, csv_text(r, fit));
  if (!o.svg.empty()) write_atomically(o.svg, svg_text(r, fit, o.input + " [" + in.column + "]"));

  if (o.json) {
    nlohmann::json j;
    j["input"] = o.input;
    j["channel"] = in.column;
    j["sample_rate_hz"] = o.rate;
    j["samples"] = in.samples;
    j["confidence"] = o.confidence;
    for (const auto& p : r.points) {
      j["taus"].push_back(p.tau);
      j["adev"].push_back(p.adev);
      j["adev_lo"].push_back(p.adev_lo);
      j["adev_hi"].push_back(p.adev_hi);
      j["edf"].push_back(p.edf);
      if (d.modified) {
        j["mdev"].push_back(p.mdev);
        j["mdev_lo"].push_back(p.mdev_lo);
        j["mdev_hi"].push_back(p.mdev_hi);
        j["mdev_edf"].push_back(p.mdev_edf);
      }
    }
    for (const auto& t : fit.terms)
      j["terms"][t.name] = {{"value", t.value},          {"sigma", t.sigma},
                            {"unit", t.unit_si},          {"paper_value", t.paper_value},
                            {"paper_sigma", t.paper_sigma}, {"paper_unit", t.paper_unit},
                            {"at_bound", t.at_bound}};
    j["fit"] = {{"chi2", fit.chi2}, {"dof", fit.dof}, {"iterations", fit.iterations}, {"scale", fit.scale}};
    j["psd"] = {{"frequency_hz", psd.frequency}, {"density", psd.density}, {"segment", psd.segment},
                {"segments", psd.segments}};
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal allan: %s [%s], %lld samples at %g Hz, %s τ\n", o.input.c_str(), in.column.c_str(),
              static_cast<long long>(in.samples), o.rate, o.taus.c_str());
  std::printf("%12s %10s %13s %13s %13s %9s", "tau_s", "m", "adev_rad/s", "lo", "hi", "edf");
  if (d.modified) std::printf(" %13s %13s %13s %9s", "mdev_rad/s", "lo", "hi", "edf");
  std::printf("\n");
  for (const auto& p : r.points) {
    std::printf("%12.5g %10lld %13.6e %13.6e %13.6e %9.4g", p.tau, static_cast<long long>(p.m), p.adev, p.adev_lo,
                p.adev_hi, p.edf);
    if (d.modified) std::printf(" %13.6e %13.6e %13.6e %9.4g", p.mdev, p.mdev_lo, p.mdev_hi, p.mdev_edf);
    std::printf("\n");
  }
  std::printf("(%.1f %% χ² intervals)\n\n%-3s %14s %12s %-10s %14s %12s %s\n", 100.0 * o.confidence, "", "value",
              "±1σ", "unit", "value_si", "±1σ", "unit_si");
  for (const auto& t : fit.terms)
    std::printf("%-3s %14.6g %12.3g %-10s %14.6g %12.3g %s%s\n", t.name.c_str(), t.paper_value, t.paper_sigma,
                t.paper_unit.c_str(), t.value, t.sigma, t.unit_si.c_str(), t.at_bound ? "  (at zero: upper limit)" : "");
  return 0;
}

}  // namespace

void add_allan_command(CLI::App& app) {
  auto o = std::make_shared<AllanOptions>();
  CLI::App* c = app.add_subcommand("allan", "Allan deviation and Q, N, B, K, R of a static record (docs/allan.md)");
  c->add_option("INPUT", o->input,
                "Text/CSV file, one column of rates or counts, or a run store with a record step (docs/allan-input.md)")
      ->required();
  c->add_option("--rate", o->rate, "Sample rate, Hz (text/CSV input; a run store knows its rate)")->check(CLI::PositiveNumber);
  c->add_option("--channel", o->channel, "Column name in the file's header line; for a run store gx, gy or gz");
  c->add_option("--run", o->run, "Run store: the run (default: the latest)");
  c->add_option("--record", o->record, "Run store: the record step's label (needed if the run has several)");
  c->add_option("--input", o->kind, "What the column holds: rate (default) or counts (integer angle increments)")
      ->check(CLI::IsMember({"rate", "counts"}));
  c->add_option("--scale", o->scale, "SI per input unit: rad/s per rate unit, or rad per count (default 1)")
      ->check(CLI::PositiveNumber);
  c->add_option("--taus", o->taus, "octave (default), decade, all, or a comma list of τ in s");
  c->add_option("--max-taus", o->max_taus, "Most τ allowed for octave/decade/all (default 10000; each τ is a pass)")
      ->check(CLI::PositiveNumber);
  c->add_option("--confidence", o->confidence, "Two-sided confidence of the intervals (default 0.683)")
      ->check(CLI::Range(0.01, 0.999));
  c->add_flag("--json", o->json, "Print one JSON object (keys taus, adev, terms, ...)");
  c->add_flag("--no-mdev", o->no_mdev, "Skip the modified Allan deviation");
  c->add_option("--csv", o->csv, "Write the deviations as CSV to FILE");
  c->add_option("--svg", o->svg, "Write a log-log plot to FILE");
  c->callback([o] { throw CLI::RuntimeError(run(*o)); });
}

}  // namespace fogcal::cli
