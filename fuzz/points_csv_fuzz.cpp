// Fuzz target: the points-CSV reader, bench::parse_points_csv (docs/points-csv.md). Input: the
// file.
//
// Properties:
//  1. It returns observations or throws bench::InputError with one line naming the file; never
//     another exception and no crash.
//  2. Every value read is finite; nominal scales are positive, a surveyed gravity positive, the
//     stand has 1 or 3 axes.
//  3. Exact round trip (the page's "Exactness"): what was read, written with write_points_csv
//     and read again, is the same observations bit for bit; and that second text, written again,
//     is the same text.
#include <bit>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>

#include "fogcal/bench/points_csv.hpp"
#include "fuzz_reader.hpp"

namespace calib = fogcal::calib;

namespace {

bool same(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }
bool same(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return same(a[0], b[0]) && same(a[1], b[1]) && same(a[2], b[2]);
}
bool same(const calib::StandAngles& a, const calib::StandAngles& b) {
  return same(a.azimuth, b.azimuth) && same(a.inclination, b.inclination) && same(a.toolface, b.toolface);
}

bool same(const calib::StaticPoint& a, const calib::StaticPoint& b) {
  return a.up == b.up && same(a.heading, b.heading) && same(a.encoder, b.encoder) && same(a.accel_rate, b.accel_rate) &&
         same(a.gyro_rate, b.gyro_rate) && same(a.accel_spread, b.accel_spread) && same(a.gyro_spread, b.gyro_spread) &&
         a.samples == b.samples && same(a.duration, b.duration) && same(a.start_time, b.start_time) &&
         same(a.temperature, b.temperature);
}

bool same(const calib::RateTurn& a, const calib::RateTurn& b) {
  return a.up == b.up && same(a.angle, b.angle) && same(a.duration, b.duration) && same(a.encoder, b.encoder) &&
         same(a.motion_start, b.motion_start) && same(a.peak_rate, b.peak_rate) && same(a.accel, b.accel) &&
         same(a.gyro_counts, b.gyro_counts) && same(a.accel_counts, b.accel_counts) && a.samples == b.samples &&
         same(a.start_time, b.start_time);
}

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }
bool finite(const calib::StandAngles& e) {
  return std::isfinite(e.azimuth) && std::isfinite(e.inclination) && std::isfinite(e.toolface);
}

void check_values(const calib::Observations& o) {
  FUZZ_CHECK(std::isfinite(o.site.latitude) && std::isfinite(o.site.height));
  if (o.site.surveyed_gravity) FUZZ_CHECK(std::isfinite(*o.site.surveyed_gravity) && *o.site.surveyed_gravity > 0.0);
  FUZZ_CHECK(o.nominal.accel.allFinite() && o.nominal.accel.minCoeff() > 0.0);
  FUZZ_CHECK(o.nominal.gyro.allFinite() && o.nominal.gyro.minCoeff() > 0.0);
  FUZZ_CHECK(o.stand_axes == 1 || o.stand_axes == 3);
  for (const calib::StaticPoint& p : o.points)
    FUZZ_CHECK(std::isfinite(p.heading) && finite(p.encoder) && finite(p.accel_rate) && finite(p.gyro_rate) &&
               finite(p.accel_spread) && finite(p.gyro_spread) && std::isfinite(p.duration) &&
               std::isfinite(p.start_time) && std::isfinite(p.temperature));
  for (const calib::RateTurn& t : o.turns)
    FUZZ_CHECK(std::isfinite(t.angle) && std::isfinite(t.duration) && finite(t.encoder) &&
               std::isfinite(t.motion_start) && std::isfinite(t.peak_rate) && std::isfinite(t.accel) &&
               finite(t.gyro_counts) && finite(t.accel_counts) && std::isfinite(t.start_time));
}

std::string written(const calib::Observations& o) {
  std::ostringstream out;
  fogcal::bench::write_points_csv(out, o);
  return out.str();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string source = "fuzz.csv";
  calib::Observations first;
  const bool read = fogcal::fuzz::reads_or_refuses(source, [&] {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    first = fogcal::bench::parse_points_csv(in, source);
  });
  if (!read) return 0;
  check_values(first);

  const std::string text = written(first);
  calib::Observations second;
  FUZZ_CHECK(fogcal::fuzz::reads_or_refuses("again.csv", [&] {
               std::istringstream in(text);
               second = fogcal::bench::parse_points_csv(in, "again.csv");
             }),
             "what write_points_csv wrote is refused:\n" + text);
  FUZZ_CHECK(same(first.site.latitude, second.site.latitude) && same(first.site.height, second.site.height));
  FUZZ_CHECK(first.site.surveyed_gravity.has_value() == second.site.surveyed_gravity.has_value());
  if (first.site.surveyed_gravity) FUZZ_CHECK(same(*first.site.surveyed_gravity, *second.site.surveyed_gravity));
  for (Eigen::Index a = 0; a < 3; ++a)
    FUZZ_CHECK(same(first.nominal.accel[a], second.nominal.accel[a]) && same(first.nominal.gyro[a], second.nominal.gyro[a]));
  FUZZ_CHECK(first.stand_axes == second.stand_axes);
  FUZZ_CHECK(first.points.size() == second.points.size() && first.turns.size() == second.turns.size());
  for (std::size_t k = 0; k < first.points.size(); ++k)
    FUZZ_CHECK(same(first.points[k], second.points[k]), "static row " + std::to_string(k) + " changed:\n" + text);
  for (std::size_t k = 0; k < first.turns.size(); ++k)
    FUZZ_CHECK(same(first.turns[k], second.turns[k]), "turn row " + std::to_string(k) + " changed:\n" + text);
  FUZZ_CHECK(written(second) == text);
  return 0;
}
