// fogcal verify: run a plan of verification stations through the sequencer, then verify a
// coefficient file at them (docs/verification.md).
#include "verify_command.hpp"
#include "command.hpp"

#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>

#include "fogcal/bench/build_info.hpp"
#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/bench/text_file.hpp"
#include "fogcal/bench/verification.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "run_command.hpp"

namespace fogcal::cli {

namespace {

using calib::Angle;

struct VerifyOptions {
  bench::RunRequest run;
  std::string coefficients_path;
  bool json = false;
};

double deg(double rad) { return rad / units::kDeg; }

std::string fixed(double v, int digits) {
  char b[48];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

/// One angle's "error U En" for the table, or its absence.
std::string angle_cells(const calib::AngleCheck& a) {
  char b[64];
  if (!a.reported) return "       -       -      -";
  std::snprintf(b, sizeof b, "%+8.4f %7.4f %+6.2f", deg(a.error), deg(a.expanded_uncertainty), a.normalised);
  return b;
}

void print_table(const bench::VerificationResult& r, std::FILE* out) {
  std::fprintf(out, "verification of %s (probe %s) at %zu stations of run %lld\n", r.coefficient_file.c_str(), r.probe_serial.c_str(),
               r.stations.size(), static_cast<long long>(r.run));
  std::fprintf(out, "errors = measured - true (stand encoders, tilt and north offset of the calibration), deg; "
                    "U = expanded uncertainty (k=2), deg; En = error / U\n");
  std::fprintf(out, "%4s %6s %6s %6s | %-23s | %-23s | %-23s | %-4s %-6s | %s\n", "stn", "incl", "azim", "tface",
               "inclination  error U En", "azimuth      error U En", "toolface     error U En", "spec", "target",
               "probe: incl/azim/tface error, diff to fogcal (udeg)");
  for (std::size_t i = 0; i < r.stations.size(); ++i) {
    const bench::StationResult& s = r.stations[i];
    const calib::StationCheck& c = s.check;
    // Near vertical the gyro toolface stands in for azimuth and toolface (docs/verification.md §Judging).
    const bool vertical = !c[Angle::Azimuth].reported;
    std::string probe = s.probe_note.empty() ? "" : "none: " + s.probe_note;
    if (s.probe) {
      const calib::StationCheck& p = s.probe->check;
      probe = fixed(deg(p[Angle::Inclination].error), 4) + "/" +
              (vertical ? "(G " + fixed(deg(p[Angle::GyroToolface].error), 3) + ")" : fixed(deg(p[Angle::Azimuth].error), 3) + "/" +
                                                                                         fixed(deg(p[Angle::Toolface].error), 3)) +
              ", " + fixed(deg(s.probe->largest_difference) * 1e6, 3) + (s.probe->agrees ? "" : " DISAGREES");
    }
    std::fprintf(out, "%4zu %6.1f %6.1f %6.1f | %s | %s | %s | %-4s %-6s | %s\n", i + 1, deg(s.set.inclination), deg(s.set.azimuth),
                 deg(s.set.toolface), angle_cells(c[Angle::Inclination]).c_str(),
                 angle_cells(vertical ? c[Angle::GyroToolface] : c[Angle::Azimuth]).c_str(),
                 vertical ? "   (gyro toolface left)" : angle_cells(c[Angle::Toolface]).c_str(), c.spec_pass ? "pass" : "FAIL",
                 c.target_pass ? "pass" : "FAIL", probe.c_str());
  }
  auto verdict_lines = [&](const calib::Verdicts& v, const char* whose) {
    std::fprintf(out, "%s: specification (inclination +-0.15 deg; azimuth +-1.5 deg above 3 deg inclination): %s\n", whose,
                 v.specification ? "PASS" : "FAIL");
    std::fprintf(out, "%s: target (+-0.02 deg, +-0.3 deg; normalised errors consistent with U): %s: tolerances %s; %zu of %zu "
                      "normalised errors beyond 1 (at most %zu allowed), largest %.2f\n",
                 whose, v.target() ? "PASS" : "FAIL", v.target_tolerances ? "met" : "NOT met", v.consistency.beyond_one,
                 v.consistency.count, v.consistency.allowed, v.consistency.largest);
  };
  verdict_lines(r.verdicts, "fogcal");
  if (r.probe_verdicts) {
    verdict_lines(*r.probe_verdicts, "probe");
    std::fprintf(out, "probe: its own attitude at %zu stations %s fogcal's from the same frames to the wire's rounding "
                      "(largest difference %.3f udeg; rounding %.3f udeg)\n",
                 r.probe_compared, r.probe_agrees ? "agrees with" : "DISAGREES with", deg(r.probe_largest_difference) * 1e6,
                 bench::kAgreementMicroDegrees);
  } else {
    std::fprintf(out, "probe: no attitude frames compared\n");
  }
}

int run(VerifyOptions& o) {
  // The coefficient file: the JSON master (its covariance gives the uncertainties).
  const bench::LoadedCoefficientFile loaded = bench::load_coefficient_file(o.coefficients_path);
  if (!loaded.is_json)
    throw bench::InputError(o.coefficients_path + ": verify needs the JSON coefficient file (its covariance gives the "
                            "uncertainties), not the firmware image");
  const bench::CoefficientFile& file = *loaded.json;
  const std::string file_text = bench::read_text_file(o.coefficients_path, "coefficient file");
  (void)bench::knowledge_of(file, o.coefficients_path);  // refuses a file without the fit's parameters, before anything runs
  const bench::BenchFile bench_file = bench::load_bench(o.run.bench_path);
  bool probe_runs_file = false;
  std::string probe_file_note;
  o.run.check = [&](const bench::BenchFile& b, const calib::Plan& plan, const wire::probe::Identity& id,
                    const bench::Turntable& stand) {
    if (plan.station_count() == 0 || plan.station_count() != plan.steps.size())
      throw bench::InputError(plan.source + ": a verification plan has verification stations only ([stations], [[station]])");
    if (stand.axis_count() != 3)
      throw bench::InputError(o.run.bench_path + ": verification stations need a 3-axis stand; " + stand.describe() + " has " +
                              std::to_string(stand.axis_count()));
    if (b.name != file.bench_name)
      throw bench::InputError(o.coefficients_path + " was calibrated on bench '" + file.bench_name + "' (its stand tilt and north offset), "
                              "not on '" + b.name + "' (" + o.run.bench_path + ")");
    if (id.serial_number != file.probe_serial)
      throw bench::InputError(o.coefficients_path + " is made for probe '" + file.probe_serial + "', the probe on the bench is '" +
                              id.serial_number + "'");
    // Which file the probe runs (Identify 1.1): its own attitude frames are compared only when it is this one.
    if (!id.coefficient_file) {
      probe_file_note = "the probe does not say which coefficient file it runs (protocol 1.0)";
    } else if (!id.coefficient_file->valid) {
      probe_file_note = "the probe runs no valid coefficient file; upload it first";
    } else if (bench::to_hex(id.coefficient_file->source_sha256) != file.content_sha256) {
      probe_file_note = "the probe runs another coefficient file (source " + bench::to_hex(id.coefficient_file->source_sha256) + ")";
    } else {
      probe_runs_file = true;
    }
  };
  o.run.command = "verify";
  o.run.command_options = "--coefficients " + o.coefficients_path;
  const RunOutcome outcome = execute_run(o.run);
  if (outcome.exit_code != 0) return outcome.exit_code;

  const std::unique_ptr<bench::RunStore> store = bench::RunStore::open_existing(o.run.store_path);
  bench::VerificationInputs in;
  in.store = store.get();
  in.run = outcome.run;
  in.file = &file;
  in.file_path = o.coefficients_path;
  in.noise = bench_file.probe.noise;
  in.noise_source = o.run.bench_path + " [probe.noise]";
  if (outcome.encoder_counts_per_rev > 0)
    in.encoder_resolution = 2.0 * units::kPi / static_cast<double>(outcome.encoder_counts_per_rev);
  bench::VerificationResult result = bench::verify_stations(in);
  if (!probe_runs_file) {  // its attitude frames were computed with something else: not evidence
    for (bench::StationResult& s : result.stations) {
      s.probe.reset();
      s.probe_note = probe_file_note;
    }
    result.probe_verdicts.reset();
    result.probe_compared = 0;
    result.probe_agrees = true;
    result.probe_largest_difference = 0.0;
  }
  const std::string json = bench::verification_json(result);

  bench::VerificationRecord v;
  v.run = outcome.run;
  for (const bench::RunHeader& h : store->runs())
    if (h.id == file.run_id && h.probe_serial == file.probe_serial && h.started_at == file.run_started_at) v.calibration_run = h.id;
  v.software_version = bench::software_version();
  v.git_commit = bench::git_commit();
  v.coefficient_file = o.coefficients_path;
  v.coefficients_sha256 = file.content_sha256;
  v.coefficients_json = file_text;
  v.stations = result.stations.size();
  v.specification = result.verdicts.specification;
  v.target = result.verdicts.target();
  v.result = json;
  const std::int64_t id = store->save_verification(v);
  if (o.json) {
    std::fputs(json.c_str(), stdout);
    std::fputs("\n", stdout);
  } else {
    print_table(result, stdout);
  }
  std::fprintf(stderr, "fogcal verify: verification %lld of run %lld saved in %s; certificate: fogcal report --store %s --run %lld --out FILE.html\n",
               static_cast<long long>(id), static_cast<long long>(outcome.run), o.run.store_path.c_str(), o.run.store_path.c_str(),
               static_cast<long long>(outcome.run));
  return result.verdicts.specification ? 0 : 4;
}

}  // namespace

void add_verify_command(CLI::App& app) {
  auto [cmd, o] = add_command<VerifyOptions>(app, "verify", "Verify a coefficient file at the stations of a plan (docs/verification.md)", run);
  add_run_options(cmd, o->run);
  cmd->add_option("--coefficients", o->coefficients_path, "The coefficient file (JSON) the probe runs")->required();
  cmd->add_flag("--json", o->json, "Print the result as JSON (docs/verification.md §Result)");

}

}  // namespace fogcal::cli
