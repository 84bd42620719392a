// Points CSV (docs/points-csv.md).
#include "fogcal/bench/points_csv.hpp"

#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

namespace {

// Degrees go through long double both ways, so that rad -> text -> rad is exact for every double
// (the relative error of the two conversions, ~2^-63, is far below half an ulp of a double).
static_assert(std::numeric_limits<long double>::digits >= 64, "points CSV needs an extended long double");
constexpr long double kDegL = std::numbers::pi_v<long double> / 180.0L;

/// Both: every row has a value. BothTurnOptional: a static row has one; a turn row may leave it
/// empty (read as NaN, "not recorded": files written before turns kept it), and a NaN is written empty.
enum class Applies { Static, Turn, Both, BothTurnOptional };
enum class Scale { None, Deg };
/// Which physical range a column's values must lie in (docs/points-csv.md §Ranges): values far
/// outside are not measurements, and would reach the solver as overflows.
enum class Bound {
  Heading,       // the plan's: ±720°
  Encoder,       // ±7200° (20 turns)
  AccelRate,     // |counts/s| ≤ 10 g at the nominal scale
  GyroRate,      // |counts/s| ≤ 20 rad/s at the nominal scale (beyond the fastest turn a plan allows)
  AccelSpread,   // 0 … the AccelRate bound
  GyroSpread,    // 0 … the GyroRate bound
  Duration,      // > 0 s, ≤ 1e9 s
  StartTime,     // 0 … 1e10 s of probe clock
  Temperature,   // −60 … 250 °C
  TurnAngle,     // 0 < |angle| ≤ 3600°
  AccelCounts,   // the AccelRate bound × the turn's duration
  GyroCounts,    // the GyroRate bound × the turn's duration
  MotionStart,   // 0 … the turn's duration
  PeakRate,      // the plan's: > 0, ≤ 1000°/s
  TurnAccel,     // the plan's: > 0, ≤ 10000°/s²
};

struct Column {
  const char* name;
  Applies applies;
  Scale scale;
  double* (*point)(calib::StaticPoint&);
  double* (*turn)(calib::RateTurn&);
  Bound bound;
};

using P = calib::StaticPoint;
using T = calib::RateTurn;
constexpr auto kNoPoint = static_cast<double* (*)(P&)>(nullptr);
constexpr auto kNoTurn = static_cast<double* (*)(T&)>(nullptr);

// After `kind`, `up` and before/after `samples` (see kSamplesAfter): the real-valued columns.
const std::vector<Column>& real_columns() {
  static const std::vector<Column> c = {
      {"heading_deg", Applies::Static, Scale::Deg, +[](P& p) { return &p.heading; }, kNoTurn, Bound::Heading},
      {"azimuth_deg", Applies::Both, Scale::Deg, +[](P& p) { return &p.encoder.azimuth; },
       +[](T& t) { return &t.encoder.azimuth; }, Bound::Encoder},
      {"inclination_deg", Applies::Both, Scale::Deg, +[](P& p) { return &p.encoder.inclination; },
       +[](T& t) { return &t.encoder.inclination; }, Bound::Encoder},
      {"toolface_deg", Applies::Both, Scale::Deg, +[](P& p) { return &p.encoder.toolface; },
       +[](T& t) { return &t.encoder.toolface; }, Bound::Encoder},
      {"accel_x_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_rate[0]; }, kNoTurn, Bound::AccelRate},
      {"accel_y_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_rate[1]; }, kNoTurn, Bound::AccelRate},
      {"accel_z_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_rate[2]; }, kNoTurn, Bound::AccelRate},
      {"gyro_x_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_rate[0]; }, kNoTurn, Bound::GyroRate},
      {"gyro_y_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_rate[1]; }, kNoTurn, Bound::GyroRate},
      {"gyro_z_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_rate[2]; }, kNoTurn, Bound::GyroRate},
      {"accel_spread_x_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_spread[0]; }, kNoTurn, Bound::AccelSpread},
      {"accel_spread_y_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_spread[1]; }, kNoTurn, Bound::AccelSpread},
      {"accel_spread_z_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.accel_spread[2]; }, kNoTurn, Bound::AccelSpread},
      {"gyro_spread_x_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_spread[0]; }, kNoTurn, Bound::GyroSpread},
      {"gyro_spread_y_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_spread[1]; }, kNoTurn, Bound::GyroSpread},
      {"gyro_spread_z_counts_per_s", Applies::Static, Scale::None, +[](P& p) { return &p.gyro_spread[2]; }, kNoTurn, Bound::GyroSpread},
      // samples goes here
      {"duration_s", Applies::Both, Scale::None, +[](P& p) { return &p.duration; }, +[](T& t) { return &t.duration; }, Bound::Duration},
      {"start_time_s", Applies::Both, Scale::None, +[](P& p) { return &p.start_time; },
       +[](T& t) { return &t.start_time; }, Bound::StartTime},
      {"temperature_degC", Applies::BothTurnOptional, Scale::None, +[](P& p) { return &p.temperature; },
       +[](T& t) { return &t.temperature; }, Bound::Temperature},
      {"turn_angle_deg", Applies::Turn, Scale::Deg, kNoPoint, +[](T& t) { return &t.angle; }, Bound::TurnAngle},
      {"gyro_x_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.gyro_counts[0]; }, Bound::GyroCounts},
      {"gyro_y_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.gyro_counts[1]; }, Bound::GyroCounts},
      {"gyro_z_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.gyro_counts[2]; }, Bound::GyroCounts},
      {"accel_x_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.accel_counts[0]; }, Bound::AccelCounts},
      {"accel_y_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.accel_counts[1]; }, Bound::AccelCounts},
      {"accel_z_counts", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.accel_counts[2]; }, Bound::AccelCounts},
      {"motion_start_s", Applies::Turn, Scale::None, kNoPoint, +[](T& t) { return &t.motion_start; }, Bound::MotionStart},
      {"peak_rate_deg_per_s", Applies::Turn, Scale::Deg, kNoPoint, +[](T& t) { return &t.peak_rate; }, Bound::PeakRate},
      {"accel_deg_per_s2", Applies::Turn, Scale::Deg, kNoPoint, +[](T& t) { return &t.accel; }, Bound::TurnAccel},
  };
  return c;
}
constexpr std::size_t kSamplesAfter = 16;  // index in real_columns() before which `samples` sits
constexpr double kMaxNominal = 1e12;        // counts/s per m/s², counts per rad
constexpr std::size_t kMaxSamples = 1'000'000'000;  // a plan's steps acquire no more in all

std::vector<std::string> header_names() {
  std::vector<std::string> names = {"kind", "up"};
  const auto& c = real_columns();
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (i == kSamplesAfter) names.emplace_back("samples");
    names.emplace_back(c[i].name);
  }
  return names;
}

double from_text(const char* text, Scale scale, char** end) {
  if (scale == Scale::Deg) return static_cast<double>(std::strtold(text, end) * kDegL);
  return std::strtod(text, end);
}

// The shortest text (15 to 17 significant digits, up to 21 for degrees) that reads back exactly.
std::string format_real(double v, Scale scale) {
  char buf[64];
  const int max_digits = scale == Scale::Deg ? 21 : 17;
  for (int digits = 15; digits <= max_digits; ++digits) {
    if (scale == Scale::Deg)
      std::snprintf(buf, sizeof buf, "%.*Lg", digits, static_cast<long double>(v) / kDegL);
    else
      std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    const double back = from_text(buf, scale, nullptr);
    if (std::bit_cast<std::uint64_t>(back) == std::bit_cast<std::uint64_t>(v) || std::isnan(v)) break;
  }
  return buf;
}

std::string format_site_real(double v) { return format_real(v, Scale::None); }

/// A column's range in its own units (degrees for degree columns), docs/points-csv.md §Ranges.
struct Range {
  double lo, hi;
  bool open;     // the lower bound excluded (a positive quantity)
  bool nonzero;  // 0 excluded
  const char* why;
};

Range range_of(Bound b, const calib::Observations& obs, double duration) {
  const double accel = 10.0 * obs.site.gravity() * obs.nominal.accel.maxCoeff(), gyro = 20.0 * obs.nominal.gyro.maxCoeff();
  switch (b) {
    case Bound::Heading: return {-720.0, 720.0, false, false, "a plan's headings"};
    case Bound::Encoder: return {-7200.0, 7200.0, false, false, "20 turns"};
    case Bound::AccelRate: return {-accel, accel, false, false, "10 g at the nominal scale"};
    case Bound::GyroRate: return {-gyro, gyro, false, false, "20 rad/s at the nominal scale"};
    case Bound::AccelSpread: return {0.0, accel, false, false, "10 g at the nominal scale"};
    case Bound::GyroSpread: return {0.0, gyro, false, false, "20 rad/s at the nominal scale"};
    case Bound::Duration: return {0.0, 1e9, true, false, "seconds of probe clock"};
    case Bound::StartTime: return {0.0, 1e10, false, false, "seconds of probe clock"};
    case Bound::Temperature: return {-60.0, 250.0, false, false, "degrees Celsius a probe works at"};
    case Bound::TurnAngle: return {-3600.0, 3600.0, false, true, "10 turns"};
    case Bound::AccelCounts: return {-accel * duration, accel * duration, false, false, "10 g over the window"};
    case Bound::GyroCounts: return {-gyro * duration, gyro * duration, false, false, "20 rad/s over the window"};
    case Bound::MotionStart: return {0.0, duration, false, false, "within the window"};
    case Bound::PeakRate: return {0.0, 1000.0, true, false, "a plan's turn rates"};
    case Bound::TurnAccel: return {0.0, 10000.0, true, false, "a plan's turn accelerations"};
  }
  return {0.0, 0.0, false, false, ""};
}

bool within(double v, const Range& r) {
  if (r.nonzero && v == 0.0) return false;
  return (r.open ? v > r.lo : v >= r.lo) && v <= r.hi;
}

/// "is outside LO to HI (why)", "must be above LO and at most HI (why)", "must be non-zero, LO to HI (why)".
std::string range_text(const Range& r) {
  std::ostringstream s;
  s.precision(6);
  if (r.open) s << "must be above " << r.lo << " and at most " << r.hi;
  else if (r.nonzero) s << "must be non-zero, " << r.lo << " to " << r.hi;
  else s << "is outside " << r.lo << " to " << r.hi;
  s << " (" << r.why << ")";
  return s.str();
}

/// A plain decimal number: [+-] digits [. digits] [e [+-] digits], at least one digit before the
/// exponent. No hex floats, inf or nan.
bool is_decimal(const std::string& t) {
  std::size_t i = 0, digits = 0;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
  while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  if (i < t.size() && t[i] == '.') {
    ++i;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  }
  if (digits == 0) return false;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
    std::size_t exponent = 0;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++exponent;
    if (exponent == 0) return false;
  }
  return i == t.size();
}

class Reader {
 public:
  explicit Reader(const std::string& source) : source_(source) {}

  [[noreturn]] void fail(std::size_t line, const std::string& column, const std::string& what) const {
    throw InputError(source_ + ":" + std::to_string(line) + ": " + column + ": " + what);
  }

  double real(const std::string& text, Scale scale, std::size_t line, const std::string& column) const {
    if (text.empty()) fail(line, column, "missing value");
    if (!is_decimal(text)) fail(line, column, "'" + text + "' is not a decimal number");
    errno = 0;
    char* end = nullptr;
    const double v = from_text(text.c_str(), scale, &end);
    if (end != text.c_str() + text.size()) fail(line, column, "'" + text + "' is not a number");
    if (errno == ERANGE && std::isinf(v)) fail(line, column, "'" + text + "' is out of range");
    if (!std::isfinite(v)) fail(line, column, "'" + text + "' is not a finite number");
    return v;
  }

  /// `text` read as a number in lo … hi (the range of the file's site, as in a bench file).
  double bounded(const std::string& text, Scale scale, std::size_t line, const std::string& column, double lo,
                 double hi, const char* also = "") const {
    const double v = real(text, scale, line, column);
    const double shown = scale == Scale::Deg ? static_cast<double>(static_cast<long double>(v) / kDegL) : v;
    if (!(shown >= lo && shown <= hi)) {
      std::ostringstream m;
      m << text << " is outside " << lo << " to " << hi << also;
      fail(line, column, m.str());
    }
    return v;
  }

  std::size_t count(const std::string& text, std::size_t line, const std::string& column) const {
    if (text.empty()) fail(line, column, "missing value");
    if (text.find_first_not_of("0123456789") != std::string::npos)
      fail(line, column, "'" + text + "' is not a non-negative integer");
    errno = 0;
    const unsigned long long v = std::strtoull(text.c_str(), nullptr, 10);
    if (errno == ERANGE) fail(line, column, "'" + text + "' is out of range");
    return static_cast<std::size_t>(v);
  }

 private:
  const std::string& source_;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  for (char ch : line) {
    if (ch == ',') {
      out.push_back(field);
      field.clear();
    } else {
      field += ch;
    }
  }
  out.push_back(field);
  for (std::string& f : out) {  // a spreadsheet may quote or pad fields
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.erase(f.begin());
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t')) f.pop_back();
    if (f.size() >= 2 && f.front() == '"' && f.back() == '"') f = f.substr(1, f.size() - 2);
  }
  return out;
}

}  // namespace

void write_points_csv(std::ostream& out, const calib::Observations& obs) {
  out << "# fogcal-points," << kPointsCsvFormat << "\n";
  out << "# latitude_deg," << format_real(obs.site.latitude, Scale::Deg) << "\n";
  out << "# height_m," << format_site_real(obs.site.height) << "\n";
  out << "# gravity_m_per_s2," << (obs.site.surveyed_gravity ? format_site_real(*obs.site.surveyed_gravity) : "normal")
      << "\n";
  // One value when the three probe axes' nominal scales agree, else x, y, z.
  const auto per_axis = [](const Eigen::Vector3d& v) {
    if (v[0] == v[1] && v[1] == v[2]) return format_site_real(v[0]);
    return format_site_real(v[0]) + "," + format_site_real(v[1]) + "," + format_site_real(v[2]);
  };
  out << "# nominal_accel_counts_per_s_per_m_per_s2," << per_axis(obs.nominal.accel) << "\n";
  out << "# nominal_gyro_counts_per_rad," << per_axis(obs.nominal.gyro) << "\n";
  if (obs.stand_axes != 3) out << "# stand_axes," << obs.stand_axes << "\n";  // absent: 3
  const auto names = header_names();
  for (std::size_t i = 0; i < names.size(); ++i) out << (i ? "," : "") << names[i];
  out << "\n";
  const auto& cols = real_columns();
  const auto row = [&](const char* kind, model::UpAxis up, std::size_t samples, auto&& value_of) {
    out << kind << "," << model::to_string(up);
    for (std::size_t i = 0; i < cols.size(); ++i) {
      if (i == kSamplesAfter) out << "," << samples;
      out << ",";
      const double* v = value_of(cols[i]);
      if (v && !(std::isnan(*v) && cols[i].applies == Applies::BothTurnOptional)) out << format_real(*v, cols[i].scale);
    }
    out << "\n";
  };
  for (calib::StaticPoint p : obs.points)
    row("static", p.up, p.samples, [&](const Column& c) { return c.point ? c.point(p) : nullptr; });
  for (calib::RateTurn t : obs.turns)
    row("turn", t.up, t.samples, [&](const Column& c) { return c.turn ? c.turn(t) : nullptr; });
}

void save_points_csv(const std::string& path, const calib::Observations& obs) {
  if (path == "-") {
    write_points_csv(std::cout, obs);
    std::cout.flush();
    if (!std::cout) throw std::runtime_error("stdout: cannot write the points CSV");
    return;
  }
  std::ostringstream text;
  write_points_csv(text, obs);
  write_file_atomically(path, text.view());
}

calib::Observations parse_points_csv(std::istream& in, const std::string& source) {
  const Reader r(source);
  calib::Observations obs;
  std::map<std::string, std::string> meta;
  std::map<std::string, std::size_t> meta_line;
  std::vector<std::string> header;
  std::vector<int> real_index;  // per header column: index into real_columns(), -1 kind, -2 up, -3 samples
  std::map<std::vector<std::uint64_t>, std::size_t> rows_seen;  // a row's values (bits) → its line
  std::string line;
  std::size_t n = 0;
  bool format_seen = false;
  int format = kPointsCsvFormat;  // 1: a turn's temperature_degC is empty (format 2 added it)
  const auto& cols = real_columns();
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (n == 1 && line.starts_with("\xEF\xBB\xBF")) line.erase(0, 3);  // a spreadsheet's BOM
    if (line.find_first_not_of(" \t,") == std::string::npos) continue;  // blank (or only commas)
    if (line.front() == '#') {
      if (!header.empty()) continue;  // comments after the header are ignored
      auto f = split(line.substr(1));
      while (f.size() > 2 && f.back().empty()) f.pop_back();
      if (f.empty() || f[0].empty()) continue;
      if (!format_seen) {
        if (f[0] != "fogcal-points") r.fail(n, "format", "not a fogcal points CSV (expected '# fogcal-points,1')");
        if (f.size() != 2 || (f[1] != "1" && f[1] != std::to_string(kPointsCsvFormat)))
          r.fail(n, "format", "unsupported format '" + (f.size() > 1 ? f[1] : "") + "', this fogcal reads 1 and " +
                                  std::to_string(kPointsCsvFormat));
        format = f[1] == "1" ? 1 : kPointsCsvFormat;
        format_seen = true;
        continue;
      }
      const bool per_axis = f[0] == "nominal_accel_counts_per_s_per_m_per_s2" || f[0] == "nominal_gyro_counts_per_rad";
      if (f.size() != 2 && !(per_axis && f.size() == 4))
        r.fail(n, f[0], per_axis ? "expected '# key,value' or '# key,x,y,z'" : "expected '# key,value'");
      if (meta.count(f[0])) r.fail(n, f[0], "given twice");
      meta[f[0]] = f.size() == 4 ? f[1] + "," + f[2] + "," + f[3] : f[1];
      meta_line[f[0]] = n;
      continue;
    }
    if (!format_seen) r.fail(n, "format", "not a fogcal points CSV (expected '# fogcal-points,1' first)");
    auto fields = split(line);
    if (header.empty()) {
      while (fields.size() > 1 && fields.back().empty()) fields.pop_back();
      header = fields;
      std::map<std::string, int> known;
      known["kind"] = -1;
      known["up"] = -2;
      known["samples"] = -3;
      for (std::size_t i = 0; i < cols.size(); ++i) known[cols[i].name] = static_cast<int>(i);
      std::map<std::string, bool> seen;
      for (const std::string& h : header) {
        const auto it = known.find(h);
        if (it == known.end()) r.fail(n, h.empty() ? "(empty)" : h, "unknown column");
        if (seen[h]) r.fail(n, h, "column given twice");
        seen[h] = true;
        real_index.push_back(it->second);
      }
      for (const auto& name : header_names())
        if (!seen[name]) r.fail(n, name, "column missing");
      // Site and scales, now that the header block is complete.
      const auto need = [&](const char* key) -> const std::string& {
        const auto it = meta.find(key);
        if (it == meta.end()) r.fail(n, key, "missing from the comment block before the header");
        return it->second;
      };
      for (const auto& [key, value] : meta)
        if (key != "latitude_deg" && key != "height_m" && key != "gravity_m_per_s2" &&
            key != "nominal_accel_counts_per_s_per_m_per_s2" && key != "nominal_gyro_counts_per_rad" &&
            key != "stand_axes")
          r.fail(meta_line[key], key, "unknown key");
      // The site's ranges are the bench file's [site] ones (docs/bench-file.md).
      obs.site.latitude = r.bounded(need("latitude_deg"), Scale::Deg, meta_line["latitude_deg"], "latitude_deg", -90.0, 90.0);
      obs.site.height = r.bounded(need("height_m"), Scale::None, meta_line["height_m"], "height_m", -1000.0, 10000.0);
      const std::string& g = need("gravity_m_per_s2");
      if (g != "normal")
        obs.site.surveyed_gravity =
            r.bounded(g, Scale::None, meta_line["gravity_m_per_s2"], "gravity_m_per_s2", 9.7, 9.9, " (or 'normal')");
      // A nominal scale: one value for the three probe axes, or x, y, z.
      const auto nominal = [&](const char* key) {
        const std::string& text = need(key);
        std::vector<std::string> parts;
        for (std::size_t at = 0;;) {
          const std::size_t comma = text.find(',', at);
          parts.push_back(text.substr(at, comma == std::string::npos ? std::string::npos : comma - at));
          if (comma == std::string::npos) break;
          at = comma + 1;
        }
        Eigen::Vector3d v;
        for (Eigen::Index a = 0; a < 3; ++a) {
          v[a] = r.real(parts[parts.size() == 3 ? static_cast<std::size_t>(a) : 0], Scale::None, meta_line[key], key);
          if (!(v[a] > 0.0 && v[a] <= kMaxNominal)) r.fail(meta_line[key], key, "must be positive, at most 1e12");
        }
        return v;
      };
      obs.nominal.accel = nominal("nominal_accel_counts_per_s_per_m_per_s2");
      obs.nominal.gyro = nominal("nominal_gyro_counts_per_rad");
      // Optional (default 3): a single-axis table's fixture poses differ from a 3-axis stand's.
      if (const auto it = meta.find("stand_axes"); it != meta.end()) {
        if (it->second == "1") obs.stand_axes = 1;
        else if (it->second == "3") obs.stand_axes = 3;
        else r.fail(meta_line["stand_axes"], "stand_axes", "must be 1 or 3, not '" + it->second + "'");
      }
      continue;
    }
    while (fields.size() > header.size() && fields.back().empty()) fields.pop_back();
    if (fields.size() != header.size())
      r.fail(n, "row", std::to_string(fields.size()) + " fields, the header has " + std::to_string(header.size()));
    std::string kind;
    for (std::size_t i = 0; i < header.size(); ++i)
      if (real_index[i] == -1) kind = fields[i];
    if (kind != "static" && kind != "turn") r.fail(n, "kind", "'" + kind + "' is neither static nor turn");
    const bool is_static = kind == "static";
    calib::StaticPoint p;
    calib::RateTurn t;
    for (std::size_t i = 0; i < header.size(); ++i) {
      const std::string& v = fields[i];
      const int k = real_index[i];
      if (k == -1) continue;
      if (k == -2) {
        const auto up = model::parse_up_axis(v);
        if (!up) r.fail(n, "up", "'" + v + "' is not a position (+X, -X, +Y, -Y, +Z, -Z)");
        p.up = t.up = *up;
      } else if (k == -3) {
        p.samples = t.samples = r.count(v, n, "samples");
        if (p.samples < 1 || p.samples > kMaxSamples) r.fail(n, "samples", v + " is outside 1 to 1e9 (frames of a step)");
      } else {
        const Column& c = cols[static_cast<std::size_t>(k)];
        const bool applies = c.applies == Applies::Both ? true
                             : c.applies == Applies::BothTurnOptional ? is_static || format >= 2
                             : c.applies == Applies::Static ? is_static
                                                            : !is_static;
        if (!applies) {
          if (!v.empty()) r.fail(n, c.name, "must be empty in a " + kind + " row");
          continue;
        }
        if (!is_static && v.empty() && c.applies == Applies::BothTurnOptional) continue;  // not recorded: NaN
        *(is_static ? c.point(p) : c.turn(t)) = r.real(v, c.scale, n, c.name);
      }
    }
    // Ranges, once the row is read (the turns' counts are bounded over their window's duration).
    std::vector<std::uint64_t> key = {is_static ? 0u : 1u, static_cast<std::uint64_t>(p.up), p.samples};
    for (std::size_t i = 0; i < header.size(); ++i) {
      const int k = real_index[i];
      if (k < 0) continue;
      const Column& c = cols[static_cast<std::size_t>(k)];
      const double* value = is_static ? (c.point ? c.point(p) : nullptr) : (c.turn ? c.turn(t) : nullptr);
      if (!value) continue;
      key.push_back(std::bit_cast<std::uint64_t>(*value));
      if (std::isnan(*value)) continue;  // a turn's temperature not recorded (read as empty)
      const double in_units = c.scale == Scale::Deg ? static_cast<double>(static_cast<long double>(*value) / kDegL) : *value;
      const Range range = range_of(c.bound, obs, is_static ? p.duration : t.duration);
      if (!within(in_units, range)) r.fail(n, c.name, fields[i] + " " + range_text(range));
    }
    // An identical row is the same observation written twice, not a second one: counting it would
    // halve its variance in the fit. Refused, naming both lines.
    if (const auto [at, fresh] = rows_seen.emplace(key, n); !fresh)
      r.fail(n, "row", "the same " + kind + " row as line " + std::to_string(at->second) +
                           " (an identical row is not an independent observation)");
    if (is_static)
      obs.points.push_back(p);
    else
      obs.turns.push_back(t);
  }
  if (in.bad()) throw InputError(source + ": cannot read");
  if (!format_seen) throw InputError(source + ":1: format: not a fogcal points CSV (empty file)");
  if (header.empty()) throw InputError(source + ":" + std::to_string(n) + ": header: missing");
  return obs;
}

calib::Observations load_points_csv(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot open points CSV");
  return parse_points_csv(f, path);
}

}  // namespace fogcal::bench
