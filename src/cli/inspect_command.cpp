// fogcal inspect: verify and print a coefficient file, JSON master or firmware image
// (docs/coefficient-file.md). A bad file: one line, exit 2.
#include "inspect_command.hpp"
#include "command.hpp"

#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/wire/coefficient_image.hpp"

namespace fogcal::cli {

namespace {

struct InspectOptions {
  std::string path;
  std::string serial;  // the probe the file must be made for
  bool json = false;
};

std::string hex(const std::array<std::uint8_t, 32>& d) { return bench::to_hex(d); }

nlohmann::json image_json(const bench::LoadedCoefficientFile& f) {
  const wire::coeff::Image& img = f.image;
  nlohmann::json correction = nlohmann::json::object();
  bench::for_each_correction_array([&](const char* key, const char*, const auto& a) { correction[key] = a; },
                                   img.correction);
  return {{"format", std::to_string(img.major) + "." + std::to_string(img.minor)},
          {"bytes", f.image_bytes.size()},
          {"crc32", wire::coeff::file_crc32(f.image_bytes)},
          {"sha256", bench::sha256_hex(f.image_bytes)},
          {"flags", img.flags},
          {"probe_serial", img.probe_serial},
          {"source_sha256", hex(img.source_sha256)},
          {"run_id", img.run_id},
          {"created_utc", bench::format_utc_seconds(img.created_unix_s)},
          {"correction", correction}};
}

/// A vector on one line, a matrix on three (one a row), the label on the first.
template <std::size_t N>
void print_array(const char* label, const std::array<double, N>& a) {
  for (std::size_t r = 0; r < N / 3; ++r)
    std::printf("  %-44s [%22.15e %22.15e %22.15e]\n", r == 0 ? label : "", a[3 * r], a[3 * r + 1], a[3 * r + 2]);
}

void print_image(const bench::LoadedCoefficientFile& f) {
  const wire::coeff::Image& img = f.image;
  std::printf("%s image: format %u.%u, %zu bytes, its CRC-32 field verified; CRC-32 of the file 0x%08x (what "
              "CoeffCommit takes), SHA-256 %s\n",
              f.is_json ? "generated" : "firmware", unsigned{img.major}, unsigned{img.minor}, f.image_bytes.size(),
              wire::coeff::file_crc32(f.image_bytes), bench::sha256_hex(f.image_bytes).c_str());
  std::printf("  probe %s, run %lld, made %s from the JSON file with content_sha256 %s%s\n", img.probe_serial.c_str(),
              static_cast<long long>(img.run_id), bench::format_utc_seconds(img.created_unix_s).c_str(),
              hex(img.source_sha256).c_str(),
              (img.flags & wire::coeff::flags::kFlaggedAccepted) ? "; flagged observations accepted" : "");
  const wire::coeff::Correction& c = img.correction;
  std::printf("correction (f = A (n_a - k0); w = n_g / Kg - d0 - Dg f; omega = G w):\n");
  bench::for_each_correction_array([](const char*, const char* label, const auto& a) { print_array(label, a); }, c);
}

void print_json_file(const bench::CoefficientFile& f) {
  std::printf("JSON coefficient file, schema %d, content_sha256 %s (verified)\n", f.schema_version, f.content_sha256.c_str());
  std::printf("  probe %s (firmware %s), bench %s (%d-axis stand), made %s by fogcal %s (%s)\n", f.probe_serial.c_str(),
              f.probe_firmware.c_str(), f.bench_name.c_str(), f.stand_axes, f.created_utc.c_str(), f.software_version.c_str(),
              f.git_commit.c_str());
  std::printf("  site %.6f deg, %.1f m, g %.7f m/s^2 (%s)\n", f.latitude_deg, f.height_m, f.gravity_m_per_s2,
              f.gravity_surveyed ? "surveyed" : "WGS-84 normal gravity");
  std::printf("  run %lld started %s, plan %s (SHA-256 %s)\n", static_cast<long long>(f.run_id), f.run_started_at.c_str(),
              f.plan_name.c_str(), f.plan_sha256.c_str());
  std::printf("  solution %lld (%s fit, weighted by %s), chi2/dof %.3f (%d dof)\n", static_cast<long long>(f.solution_id),
              f.method.c_str(), f.weighting.c_str(), f.chi2_per_dof, f.dof);
  std::printf("  probe temperature over %llu frames: gyro block %.2f (%.2f..%.2f) degC, accel block %.2f (%.2f..%.2f) degC\n",
              static_cast<unsigned long long>(f.temperature_frames), f.gyro_temperature.mean, f.gyro_temperature.min,
              f.gyro_temperature.max, f.accel_temperature.mean, f.accel_temperature.min, f.accel_temperature.max);
  std::printf("%-24s %-16s %14s %12s %12s %24s %12s %-26s\n", "coefficient", "unit", "estimate", "sigma", "U(k=2)",
              "si_estimate", "si_sigma", "si_unit");
  for (const bench::FileCoefficient& c : f.coefficients)
    std::printf("%-24s %-16s %14.4f %12.4f %12.4f %24.15e %12.4e %-26s\n", c.name.c_str(), c.unit.c_str(),
                c.engineering.estimate, c.engineering.sigma, c.engineering.expanded, c.si.estimate, c.si.sigma,
                c.si_unit.c_str());
  auto stand = [](const char* name, const bench::UncertainValue& v) {
    std::printf("%-24s %-16s %14.4f %12.4f %12.4f\n", name, "", v.estimate, v.sigma, v.expanded);
  };
  stand("stand.tilt_arcmin", f.tilt_arcmin);
  stand("stand.tilt_direction_deg", f.tilt_direction_deg);
  stand("stand.north_offset_deg", f.north_offset_deg);
  std::printf("(sigma: 1-sigma standard uncertainty; U(k=2) = 2 sigma, coverage factor k = 2)\n");
  for (const bench::FlaggedObservation& o : f.flagged)
    std::printf("flagged (accepted): %s %zu (%s up, %.1f deg) at %.1f sigma\n", o.kind == "static" ? "static point" : "turn",
                o.index, o.up.c_str(), o.heading_deg, o.normalised);
}

int run(const InspectOptions& o) {
  const bench::LoadedCoefficientFile f = bench::load_coefficient_file(o.path);  // InputError: exit 2
  if (!o.serial.empty() && f.image.probe_serial != o.serial)
    throw bench::InputError(o.path + ": coefficient image is made for probe '" + f.image.probe_serial + "', not '" +
                            o.serial + "'");
  if (o.json) {
    nlohmann::json j;
    j["file"] = o.path;
    j["kind"] = f.is_json ? "json" : "image";
    if (f.json) {
      j["content_sha256"] = f.json->content_sha256;
      j["schema_version"] = f.json->schema_version;
      j["probe_serial"] = f.json->probe_serial;
      j["run_id"] = f.json->run_id;
      j["created_utc"] = f.json->created_utc;
    }
    j["image"] = image_json(f);
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("fogcal inspect: %s\n", o.path.c_str());
  if (f.json) print_json_file(*f.json);
  print_image(f);
  return 0;
}

}  // namespace

void add_inspect_command(CLI::App& app) {
  auto [c, o] = add_command<InspectOptions>(app, "inspect", "Verify and print a coefficient file (JSON or firmware image)", run);
  c->add_option("file", o->path, "FILE.json or FILE.bin (docs/coefficient-file.md)")->required();
  c->add_option("--serial", o->serial, "Also check that the file is made for this probe serial");
  c->add_flag("--json", o->json, "Print one JSON object (the file's identity and its image's fields)");
}

}  // namespace fogcal::cli
