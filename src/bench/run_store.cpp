// The run store on SQLite (docs/run-store.md).
#include "fogcal/bench/run_store.hpp"

#include <array>
#include <sqlite3.h>
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <limits>
#include <type_traits>
#include <variant>

#include "fogcal/bench/sha256.hpp"
#include "fogcal/bench/json_text.hpp"
#include "frame_columns.hpp"
#include "probe_type_json.hpp"

namespace fogcal::bench {

namespace {

constexpr std::int32_t kApplicationId = 0x46474331;  // "FGC1"
// 2: solutions and uploads; 3: stations, attitude frames, verifications; 4: runs.probe_type;
// 5: `columns` frame chunks (older stores are migrated)
constexpr int kSchemaVersion = 5;
constexpr std::size_t kMaxFramesPerChunk = 4096;     // bounds the memory a streaming read needs

// Version 1: kSchemaBeforeSteps, kStepsV1, kSchemaAfterSteps.
const char* const kSchemaBeforeSteps = R"sql(
CREATE TABLE runs (
  id INTEGER PRIMARY KEY,
  status TEXT NOT NULL CHECK (status IN ('running', 'held', 'aborted', 'complete')),
  started_at TEXT NOT NULL,
  software_version TEXT NOT NULL,
  probe_serial TEXT NOT NULL,
  probe_firmware TEXT NOT NULL,
  plan_name TEXT NOT NULL,
  plan_text TEXT NOT NULL,
  plan_sha256 TEXT NOT NULL,
  bench_text TEXT NOT NULL,
  turntable TEXT NOT NULL,
  probe_link TEXT NOT NULL,
  latitude_rad REAL NOT NULL,
  height_m REAL NOT NULL,
  surveyed_gravity_m_per_s2 REAL,
  nominal_accel_counts_per_s_per_m_per_s2 REAL NOT NULL,
  nominal_gyro_counts_per_rad REAL NOT NULL,
  sample_rate_hz REAL NOT NULL,
  step_count INTEGER NOT NULL CHECK (step_count >= 0),
  stand_axes INTEGER NOT NULL CHECK (stand_axes IN (1, 3))
) STRICT;
)sql";

// The `steps` table as schema versions 1 and 2 created it (version 3 rebuilds it: kSchemaV3).
const char* const kStepsV1 = R"sql(
CREATE TABLE steps (
  run INTEGER NOT NULL REFERENCES runs(id),
  step INTEGER NOT NULL CHECK (step >= 0),
  attempt INTEGER NOT NULL CHECK (attempt >= 0),
  kind TEXT NOT NULL CHECK (kind IN ('static', 'turn', 'record')),
  up TEXT NOT NULL,
  heading_rad REAL,
  azimuth_rad REAL, inclination_rad REAL, toolface_rad REAL,
  samples INTEGER NOT NULL,
  duration_s REAL, start_time_s REAL,
  accel_x_counts_per_s REAL, accel_y_counts_per_s REAL, accel_z_counts_per_s REAL,
  gyro_x_counts_per_s REAL, gyro_y_counts_per_s REAL, gyro_z_counts_per_s REAL,
  accel_spread_x_counts_per_s REAL, accel_spread_y_counts_per_s REAL, accel_spread_z_counts_per_s REAL,
  gyro_spread_x_counts_per_s REAL, gyro_spread_y_counts_per_s REAL, gyro_spread_z_counts_per_s REAL,
  temperature_degc REAL,
  angle_rad REAL, motion_start_s REAL, peak_rate_rad_per_s REAL, accel_rad_per_s2 REAL,
  gyro_x_counts REAL, gyro_y_counts REAL, gyro_z_counts REAL,
  accel_x_counts REAL, accel_y_counts REAL, accel_z_counts REAL,
  first_sequence INTEGER NOT NULL, last_sequence INTEGER NOT NULL,
  crc_errors INTEGER NOT NULL, frames_missing INTEGER NOT NULL,
  completed_at TEXT NOT NULL,
  PRIMARY KEY (run, step)
) STRICT;
)sql";

const char* const kSchemaAfterSteps = R"sql(
CREATE TABLE frame_chunks (
  id INTEGER PRIMARY KEY,
  run INTEGER NOT NULL REFERENCES runs(id),
  step INTEGER NOT NULL CHECK (step >= 0),
  attempt INTEGER NOT NULL CHECK (attempt >= 0),
  frame_count INTEGER NOT NULL CHECK (frame_count > 0),
  first_sequence INTEGER NOT NULL,
  last_sequence INTEGER NOT NULL,
  encoding TEXT NOT NULL CHECK (encoding IN ('raw', 'zlib')),
  raw_bytes INTEGER NOT NULL,
  data BLOB NOT NULL,
  written_at TEXT NOT NULL
) STRICT;
CREATE INDEX frame_chunks_by_attempt ON frame_chunks (run, step, attempt, id);
CREATE TABLE events (
  id INTEGER PRIMARY KEY,
  run INTEGER NOT NULL REFERENCES runs(id),
  at TEXT NOT NULL,
  text TEXT NOT NULL
) STRICT;
)sql";

// Added by schema version 2 (created with a new store, or by the migration of a version-1 store).
const char* const kSchemaV2 = R"sql(
CREATE TABLE solutions (
  id INTEGER PRIMARY KEY,
  run INTEGER NOT NULL REFERENCES runs(id),
  solved_at TEXT NOT NULL,
  software_version TEXT NOT NULL,
  git_commit TEXT NOT NULL,
  method TEXT NOT NULL CHECK (method IN ('full')),
  weighting TEXT NOT NULL CHECK (weighting IN ('noise model', 'sample spread')),
  noise_source TEXT NOT NULL,
  chi2 REAL NOT NULL,
  dof INTEGER NOT NULL,
  chi2_per_dof REAL NOT NULL,
  covariance_scale REAL NOT NULL,
  flagged INTEGER NOT NULL CHECK (flagged >= 0),
  solution TEXT NOT NULL
) STRICT;
CREATE INDEX solutions_by_run ON solutions (run, id);
CREATE TABLE uploads (
  id INTEGER PRIMARY KEY,
  run INTEGER REFERENCES runs(id),
  at TEXT NOT NULL,
  file TEXT NOT NULL,
  source_sha256 TEXT NOT NULL,
  image_sha256 TEXT NOT NULL,
  image_crc32 INTEGER NOT NULL CHECK (image_crc32 BETWEEN 0 AND 4294967295),
  image_bytes INTEGER NOT NULL CHECK (image_bytes >= 0),
  probe_uri TEXT NOT NULL,
  probe_serial TEXT NOT NULL,
  result TEXT NOT NULL CHECK (result IN ('ok', 'refused', 'failed')),
  detail TEXT NOT NULL
) STRICT;
)sql";

// Schema version 3 (created with a new store, or by the migration of a version-2 store): `steps`
// rebuilt to take verification stations (kind 'station' and their set angles; SQLite changes a
// CHECK constraint only by rebuilding the table), the probe's attitude frames, verifications.
#define FOGCAL_STEP_COLUMNS_V2                                                                                         \
  "run, step, attempt, kind, up, heading_rad, azimuth_rad, inclination_rad, toolface_rad, samples, duration_s, "   \
  "start_time_s, accel_x_counts_per_s, accel_y_counts_per_s, accel_z_counts_per_s, gyro_x_counts_per_s, "          \
  "gyro_y_counts_per_s, gyro_z_counts_per_s, accel_spread_x_counts_per_s, accel_spread_y_counts_per_s, "           \
  "accel_spread_z_counts_per_s, gyro_spread_x_counts_per_s, gyro_spread_y_counts_per_s, "                          \
  "gyro_spread_z_counts_per_s, temperature_degc, angle_rad, motion_start_s, peak_rate_rad_per_s, "                 \
  "accel_rad_per_s2, gyro_x_counts, gyro_y_counts, gyro_z_counts, accel_x_counts, accel_y_counts, "                \
  "accel_z_counts, first_sequence, last_sequence, crc_errors, frames_missing, completed_at"
const char* const kSchemaV3 =
    "CREATE TABLE steps_v3 ("
    "  run INTEGER NOT NULL REFERENCES runs(id),"
    "  step INTEGER NOT NULL CHECK (step >= 0),"
    "  attempt INTEGER NOT NULL CHECK (attempt >= 0),"
    "  kind TEXT NOT NULL CHECK (kind IN ('static', 'turn', 'record', 'station')),"
    "  up TEXT NOT NULL,"
    "  heading_rad REAL,"
    "  azimuth_rad REAL, inclination_rad REAL, toolface_rad REAL,"
    "  samples INTEGER NOT NULL,"
    "  duration_s REAL, start_time_s REAL,"
    "  accel_x_counts_per_s REAL, accel_y_counts_per_s REAL, accel_z_counts_per_s REAL,"
    "  gyro_x_counts_per_s REAL, gyro_y_counts_per_s REAL, gyro_z_counts_per_s REAL,"
    "  accel_spread_x_counts_per_s REAL, accel_spread_y_counts_per_s REAL, accel_spread_z_counts_per_s REAL,"
    "  gyro_spread_x_counts_per_s REAL, gyro_spread_y_counts_per_s REAL, gyro_spread_z_counts_per_s REAL,"
    "  temperature_degc REAL,"
    "  angle_rad REAL, motion_start_s REAL, peak_rate_rad_per_s REAL, accel_rad_per_s2 REAL,"
    "  gyro_x_counts REAL, gyro_y_counts REAL, gyro_z_counts REAL,"
    "  accel_x_counts REAL, accel_y_counts REAL, accel_z_counts REAL,"
    "  first_sequence INTEGER NOT NULL, last_sequence INTEGER NOT NULL,"
    "  crc_errors INTEGER NOT NULL, frames_missing INTEGER NOT NULL,"
    "  completed_at TEXT NOT NULL,"
    "  set_azimuth_rad REAL, set_inclination_rad REAL, set_toolface_rad REAL,"
    "  PRIMARY KEY (run, step)"
    ") STRICT;"
    "INSERT INTO steps_v3 (" FOGCAL_STEP_COLUMNS_V2 ") SELECT " FOGCAL_STEP_COLUMNS_V2 " FROM steps;"
    "DROP TABLE steps;"
    "ALTER TABLE steps_v3 RENAME TO steps;"
    "CREATE TABLE attitude_frames ("
    "  id INTEGER PRIMARY KEY,"
    "  run INTEGER NOT NULL REFERENCES runs(id),"
    "  step INTEGER NOT NULL CHECK (step >= 0),"
    "  attempt INTEGER NOT NULL CHECK (attempt >= 0),"
    "  sequence INTEGER NOT NULL,"
    "  data BLOB NOT NULL CHECK (length(data) = 56),"
    "  written_at TEXT NOT NULL"
    ") STRICT;"
    "CREATE INDEX attitude_frames_by_attempt ON attitude_frames (run, step, attempt, id);"
    "CREATE TABLE verifications ("
    "  id INTEGER PRIMARY KEY,"
    "  run INTEGER NOT NULL REFERENCES runs(id),"
    "  calibration_run INTEGER REFERENCES runs(id),"
    "  verified_at TEXT NOT NULL,"
    "  software_version TEXT NOT NULL,"
    "  git_commit TEXT NOT NULL,"
    "  coefficient_file TEXT NOT NULL,"
    "  coefficients_sha256 TEXT NOT NULL,"
    "  coefficients_json TEXT NOT NULL,"
    "  stations INTEGER NOT NULL CHECK (stations >= 0),"
    "  specification TEXT NOT NULL CHECK (specification IN ('pass', 'fail')),"
    "  target TEXT NOT NULL CHECK (target IN ('pass', 'fail')),"
    "  result TEXT NOT NULL"
    ") STRICT;"
    "CREATE INDEX verifications_by_run ON verifications (run, id);";
#undef FOGCAL_STEP_COLUMNS_V2

// Schema version 5: frame chunks may be `columns` (docs/run-store.md §Frame chunks). Only the
// CHECK of `frame_chunks.encoding` changes, and every row it held satisfies the new one, so the
// table's definition is edited in place (SQLite's documented procedure for such a change,
// sqlite.org/lang_altertable.html §"Making Other Kinds Of Table Schema Changes"): no frame is
// copied, whatever the store holds.
const char* const kFrameEncodingsV1to4 = "CHECK (encoding IN ('raw', 'zlib'))";
const char* const kFrameEncodingsV5 = "CHECK (encoding IN ('raw', 'zlib', 'columns'))";

std::string now_iso8601() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}

// ---------------------------------------------------------------- solutions as JSON
// The `solution` column (docs/run-store.md §solutions): everything calib::FullFitResult holds,
// numbers as 17 significant digits (json_text), so that it reads back bit for bit.

double number_of(const nlohmann::json& j) {  // null is how a NaN was written
  return j.is_null() ? std::numeric_limits<double>::quiet_NaN() : j.get<double>();
}

Eigen::VectorXd vector_of(const nlohmann::json& j) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i) v[static_cast<Eigen::Index>(i)] = number_of(j[i]);
  return v;
}

Eigen::MatrixXd matrix_of(const nlohmann::json& j, std::size_t n) {
  if (j.size() != n) throw std::runtime_error("a matrix of " + std::to_string(j.size()) + " rows, not " + std::to_string(n));
  Eigen::MatrixXd m(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  for (std::size_t r = 0; r < n; ++r) {
    if (j[r].size() != n) throw std::runtime_error("a matrix row of " + std::to_string(j[r].size()) + " columns");
    for (std::size_t c = 0; c < n; ++c) m(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = number_of(j[r][c]);
  }
  return m;
}

nlohmann::json solution_json(const calib::FullFitResult& f) {
  nlohmann::json j;
  j["nominal"] = {{"accel_counts_per_s_per_m_per_s2", per_axis_json(f.coefficients.nominal.accel)},
                  {"gyro_counts_per_rad", per_axis_json(f.coefficients.nominal.gyro)}};
  j["values"] = nlohmann::json::array();
  for (const calib::EstimatedValue& v : f.values)
    j["values"].push_back({{"name", v.name}, {"unit", v.unit}, {"estimate", v.value}, {"sigma", v.sigma},
                           {"expanded_uncertainty_k2", v.expanded}});
  j["parameters"] = {{"names", f.parameter_names},
                     {"units", f.parameter_units},
                     {"values", json_text::array(f.parameter_values)},
                     {"covariance", json_text::rows(f.parameter_covariance)}};
  const calib::StandEstimate& st = f.stand;
  j["stand"] = {{"north_offset_rad", st.north_offset},     {"north_offset_sigma_rad", st.north_offset_sigma},
                {"tilt_rad", st.tilt},                     {"tilt_sigma_rad", st.tilt_sigma},
                {"tilt_direction_rad", st.tilt_direction}, {"tilt_direction_sigma_rad", st.tilt_direction_sigma},
                {"tilt_north_rad", st.tilt_north},         {"tilt_east_rad", st.tilt_east},
                {"tilt_north_sigma_rad", st.tilt_north_sigma}, {"tilt_east_sigma_rad", st.tilt_east_sigma}};
  if (f.bias_drift) j["bias_drift_rad_per_s2"] = json_text::array(*f.bias_drift);
  if (f.bias_drift_sigma) j["bias_drift_sigma_rad_per_s2"] = json_text::array(*f.bias_drift_sigma);
  j["chi2"] = f.chi2;
  j["dof"] = f.dof;
  j["chi2_per_dof"] = f.chi2_per_dof;
  j["noise_model_weights"] = f.noise_model_weights;
  j["covariance_scale"] = f.covariance_scale;
  j["iterations"] = f.iterations;
  j["solver_report"] = f.solver_report;
  if (f.temperature_model) {
    const model::TemperatureModel& m = *f.temperature_model;
    nlohmann::json terms = nlohmann::json::array();
    for (const model::TemperatureTerm& t : m.terms)
      terms.push_back({{"coefficient", model::coefficient_name(t.coefficient)}, {"slopes", t.slopes}});
    j["temperature_model"] = {{"reference_temperature_degc", m.reference_temperature}, {"terms", terms}};
    j["temperature_values"] = nlohmann::json::array();
    for (const calib::EstimatedValue& v : f.temperature_values)
      j["temperature_values"].push_back({{"name", v.name}, {"unit", v.unit}, {"estimate", v.value}, {"sigma", v.sigma},
                                         {"expanded_uncertainty_k2", v.expanded}});
  }
  j["diagnostics"] = nlohmann::json::array();
  for (const calib::ObservationDiagnostic& d : f.diagnostics)
    j["diagnostics"].push_back({{"kind", d.kind == calib::ObservationDiagnostic::Kind::StaticPoint ? "static" : "turn"},
                                {"index", d.index},
                                {"up", model::to_string(d.up)},
                                {"heading_rad", d.heading},
                                {"statistic", d.statistic},
                                {"dof", d.dof},
                                {"normalised", d.normalised},
                                {"reacquire", d.reacquire},
                                {"accel_residual", json_text::array(d.accel_residual)},
                                {"gyro_residual", json_text::array(d.gyro_residual)}});
  return j;
}

calib::FullFitResult solution_from_json(const nlohmann::json& j) {
  calib::FullFitResult f;
  model::NominalScales nominal;
  nominal.accel = per_axis_from_json(j.at("nominal").at("accel_counts_per_s_per_m_per_s2"));
  nominal.gyro = per_axis_from_json(j.at("nominal").at("gyro_counts_per_rad"));
  std::vector<model::EngineeringValue> ev;
  for (const auto& v : j.at("values")) {
    calib::EstimatedValue e{v.at("name").get<std::string>(), v.at("unit").get<std::string>(),
                            number_of(v.at("estimate")), number_of(v.at("sigma")),
                            number_of(v.at("expanded_uncertainty_k2"))};
    ev.push_back({e.name, e.unit, e.value});
    f.values.push_back(std::move(e));
  }
  f.coefficients = model::from_engineering_values(ev, nominal);  // as fit_full builds them
  const auto& p = j.at("parameters");
  f.parameter_names = p.at("names").get<std::vector<std::string>>();
  f.parameter_units = p.at("units").get<std::vector<std::string>>();
  f.parameter_values = vector_of(p.at("values"));
  const std::size_t n = f.parameter_names.size();
  if (f.parameter_units.size() != n || static_cast<std::size_t>(f.parameter_values.size()) != n || n < f.values.size())
    throw std::runtime_error("parameter names, units and values differ in number");
  f.parameter_covariance = matrix_of(p.at("covariance"), n);
  const auto k = static_cast<Eigen::Index>(f.values.size());
  f.covariance = f.parameter_covariance.topLeftCorner(k, k);
  const Eigen::VectorXd sd = f.covariance.diagonal().cwiseSqrt();
  f.correlation = sd.cwiseInverse().asDiagonal() * f.covariance * sd.cwiseInverse().asDiagonal();
  const auto& st = j.at("stand");
  calib::StandEstimate& s = f.stand;
  s.north_offset = number_of(st.at("north_offset_rad"));
  s.north_offset_sigma = number_of(st.at("north_offset_sigma_rad"));
  s.tilt = number_of(st.at("tilt_rad"));
  s.tilt_sigma = number_of(st.at("tilt_sigma_rad"));
  s.tilt_direction = number_of(st.at("tilt_direction_rad"));
  s.tilt_direction_sigma = number_of(st.at("tilt_direction_sigma_rad"));
  s.tilt_north = number_of(st.at("tilt_north_rad"));
  s.tilt_east = number_of(st.at("tilt_east_rad"));
  s.tilt_north_sigma = number_of(st.at("tilt_north_sigma_rad"));
  s.tilt_east_sigma = number_of(st.at("tilt_east_sigma_rad"));
  auto vec3 = [](const nlohmann::json& a) { return Eigen::Vector3d(number_of(a.at(0)), number_of(a.at(1)), number_of(a.at(2))); };
  if (j.contains("bias_drift_rad_per_s2")) f.bias_drift = vec3(j.at("bias_drift_rad_per_s2"));
  if (j.contains("bias_drift_sigma_rad_per_s2")) f.bias_drift_sigma = vec3(j.at("bias_drift_sigma_rad_per_s2"));
  f.chi2 = number_of(j.at("chi2"));
  f.dof = j.at("dof").get<int>();
  f.chi2_per_dof = number_of(j.at("chi2_per_dof"));
  f.noise_model_weights = j.at("noise_model_weights").get<bool>();
  f.covariance_scale = number_of(j.at("covariance_scale"));
  f.iterations = j.at("iterations").get<int>();
  f.solver_report = j.at("solver_report").get<std::string>();
  for (const auto& e : j.at("diagnostics")) {
    calib::ObservationDiagnostic d;
    const std::string kind = e.at("kind").get<std::string>();
    if (kind != "static" && kind != "turn") throw std::runtime_error("a diagnostic of kind '" + kind + "'");
    d.kind = kind == "static" ? calib::ObservationDiagnostic::Kind::StaticPoint : calib::ObservationDiagnostic::Kind::RateTurn;
    d.index = e.at("index").get<std::size_t>();
    const auto up = model::parse_up_axis(e.at("up").get<std::string>());
    if (!up) throw std::runtime_error("a diagnostic with position '" + e.at("up").get<std::string>() + "'");
    d.up = *up;
    d.heading = number_of(e.at("heading_rad"));
    d.statistic = number_of(e.at("statistic"));
    d.dof = e.at("dof").get<int>();
    d.normalised = number_of(e.at("normalised"));
    d.reacquire = e.at("reacquire").get<bool>();
    d.accel_residual = vec3(e.at("accel_residual"));
    d.gyro_residual = vec3(e.at("gyro_residual"));
    f.diagnostics.push_back(d);
  }
  if (j.contains("temperature_model")) {
    const auto& t = j.at("temperature_model");
    model::TemperatureModel m;
    m.reference_temperature = number_of(t.at("reference_temperature_degc"));
    for (const auto& term : t.at("terms")) {
      const std::string name = term.at("coefficient").get<std::string>();
      const int index = model::coefficient_index(name);
      if (index < 0) throw std::runtime_error("a temperature polynomial of an unknown coefficient '" + name + "'");
      std::vector<double> slopes;
      for (const auto& a : term.at("slopes")) slopes.push_back(number_of(a));
      m.terms.push_back({index, std::move(slopes)});
    }
    model::validate(m);
    f.temperature_model = std::move(m);
    for (const auto& v : j.at("temperature_values"))
      f.temperature_values.push_back({v.at("name").get<std::string>(), v.at("unit").get<std::string>(),
                                      number_of(v.at("estimate")), number_of(v.at("sigma")),
                                      number_of(v.at("expanded_uncertainty_k2"))});
  }
  return f;
}

// A fit over temperature's diagnostics (docs/run-store.md §solutions, `over_temperature`).
nlohmann::json temperature_fit_json(const SavedTemperatureFit& t) {
  nlohmann::json degrees = nlohmann::json::array(), set_points = nlohmann::json::array();
  for (const calib::DegreeChoice& d : t.degrees)
    degrees.push_back({{"coefficient", d.name}, {"degree", d.degree}, {"statistics", d.statistics}});
  for (const calib::SetPointFit& s : t.set_points)
    set_points.push_back({{"temperature_degc", s.temperature},
                          {"min_temperature_degc", s.min_temperature},
                          {"max_temperature_degc", s.max_temperature},
                          {"points", s.points},
                          {"turns", s.turns},
                          {"fit", s.fit ? solution_json(*s.fit) : nlohmann::json()},
                          {"error", s.error}});
  return {{"min_temperature_degc", t.min_temperature},
          {"max_temperature_degc", t.max_temperature},
          {"fits", t.fits},
          {"degrees", degrees},
          {"set_points", set_points}};
}

SavedTemperatureFit temperature_fit_from_json(const nlohmann::json& j) {
  SavedTemperatureFit t;
  t.min_temperature = number_of(j.at("min_temperature_degc"));
  t.max_temperature = number_of(j.at("max_temperature_degc"));
  t.fits = j.at("fits").get<int>();
  for (const auto& d : j.at("degrees")) {
    calib::DegreeChoice c;
    c.name = d.at("coefficient").get<std::string>();
    c.coefficient = model::coefficient_index(c.name);
    if (c.coefficient < 0) throw std::runtime_error("a degree of an unknown coefficient '" + c.name + "'");
    c.degree = d.at("degree").get<int>();
    for (const auto& s : d.at("statistics")) c.statistics.push_back(number_of(s));
    t.degrees.push_back(std::move(c));
  }
  for (const auto& s : j.at("set_points")) {
    calib::SetPointFit p;
    p.temperature = number_of(s.at("temperature_degc"));
    p.min_temperature = number_of(s.at("min_temperature_degc"));
    p.max_temperature = number_of(s.at("max_temperature_degc"));
    p.points = s.at("points").get<std::size_t>();
    p.turns = s.at("turns").get<std::size_t>();
    if (!s.at("fit").is_null()) p.fit = solution_from_json(s.at("fit"));
    p.error = s.at("error").get<std::string>();
    t.set_points.push_back(std::move(p));
  }
  return t;
}

/// One SQLite value: NULL, INTEGER, REAL or TEXT.
using Cell = std::variant<std::monostate, std::int64_t, double, std::string>;

class Statement {
 public:
  Statement(sqlite3* db, const std::string& path, const char* sql) : db_(db), path_(path) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) fail("cannot prepare a query");
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& bind(int i, std::int64_t v) {
    check(sqlite3_bind_int64(stmt_, i, v));
    return *this;
  }
  Statement& bind(int i, double v) {
    check(std::isnan(v) ? sqlite3_bind_null(stmt_, i) : sqlite3_bind_double(stmt_, i, v));
    return *this;
  }
  Statement& bind(int i, const std::string& v) {
    check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
    return *this;
  }
  Statement& bind(int i, std::span<const std::uint8_t> v) {
    check(sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
    return *this;
  }
  Statement& bind_null(int i) {
    check(sqlite3_bind_null(stmt_, i));
    return *this;
  }
  // Not std::visit: GCC 12 at -O1 with ASan warns maybe-uninitialized inside it for a NULL cell
  // (and -Werror makes that a build failure).
  Statement& bind(int i, const Cell& v) {
    if (const auto* n = std::get_if<std::int64_t>(&v)) return bind(i, *n);
    if (const auto* d = std::get_if<double>(&v)) return bind(i, *d);
    if (const auto* t = std::get_if<std::string>(&v)) return bind(i, *t);
    return bind_null(i);
  }
  /// true: a row is ready; false: done.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail(nullptr);
  }
  void run() {
    while (step()) {
    }
  }
  std::int64_t integer(int c) const { return sqlite3_column_int64(stmt_, c); }
  double real(int c) const {
    return sqlite3_column_type(stmt_, c) == SQLITE_NULL ? std::numeric_limits<double>::quiet_NaN()
                                                        : sqlite3_column_double(stmt_, c);
  }
  bool is_null(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  Cell cell(int c) const {
    switch (sqlite3_column_type(stmt_, c)) {
      case SQLITE_INTEGER: return integer(c);
      case SQLITE_FLOAT: return sqlite3_column_double(stmt_, c);
      case SQLITE_TEXT: return text(c);
      default: return Cell();  // NULL (a BLOB never is in `runs` or `steps`)
    }
  }
  std::string text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, c));
    return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c))) : std::string();
  }
  std::span<const std::uint8_t> blob(int c) const {
    const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(stmt_, c));
    return {p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c))};
  }
  void reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  [[noreturn]] void fail(const char* what) const {
    throw StoreError(path_ + ": " + (what ? std::string(what) + ": " : std::string()) + sqlite3_errmsg(db_));
  }

 private:
  void check(int rc) const {
    if (rc != SQLITE_OK) fail("cannot bind a value");
  }
  sqlite3* db_;
  const std::string& path_;
  sqlite3_stmt* stmt_ = nullptr;
};

// Added by schema version 4: the run's probe type ([probe.type]: per-channel scales, mapping,
// temperature scale), as JSON (bench::probe_type_json).
const char* const kSchemaV4 = "ALTER TABLE runs ADD COLUMN probe_type TEXT;";

// ---- the columns of `runs` and `steps`, each listed once ----------------------------------
// A column is its name (as in the schema) and how its value is taken from and put into the record.
// The INSERTs' placeholders and the SELECTs' column lists are generated from these tables, so
// no column's position is ever written by hand. The key column (runs.id, steps.run) is not in
// the tables: it is assigned by SQLite or given by the caller.

/// A stored value the record cannot take (an unknown position, status or kind): the store is
/// corrupt; the reader adds the file's name.
class BadCell : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

template <class Record>
struct Column {
  const char* name;
  Cell (*get)(const Record&);
  void (*set)(Record&, const Cell&);
};

// A field's value as a cell and back. Doubles: NaN is NULL (Statement::bind); unsigned 64-bit
// counters as their two's-complement INTEGER.
template <class V>
Cell to_cell(const V& v) {
  if constexpr (std::is_same_v<V, double>) return v;
  else if constexpr (std::is_integral_v<V>) return static_cast<std::int64_t>(v);
  else if constexpr (std::is_same_v<V, std::string>) return v;
  else if constexpr (std::is_same_v<V, std::optional<double>>) return v ? Cell(*v) : Cell();
  else if constexpr (std::is_same_v<V, std::optional<std::int64_t>>) return v ? Cell(*v) : Cell();
  else if constexpr (std::is_same_v<V, model::UpAxis>) return model::to_string(v);
  else if constexpr (std::is_same_v<V, RunStatus>) return std::string(to_string(v));
  else static_assert(sizeof(V) == 0, "no SQLite mapping for this field type");
}

double real_of(const Cell& c) {
  if (const auto* d = std::get_if<double>(&c)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&c)) return static_cast<double>(*i);
  return std::numeric_limits<double>::quiet_NaN();
}
const std::string& text_of(const Cell& c) {
  static const std::string empty;
  const auto* t = std::get_if<std::string>(&c);
  return t ? *t : empty;
}

template <class V>
void from_cell(V& v, const Cell& c) {
  if constexpr (std::is_same_v<V, double>) {
    v = real_of(c);
  } else if constexpr (std::is_integral_v<V>) {
    const auto* i = std::get_if<std::int64_t>(&c);
    v = i ? static_cast<V>(*i) : V{};
  } else if constexpr (std::is_same_v<V, std::string>) {
    v = text_of(c);
  } else if constexpr (std::is_same_v<V, std::optional<double>>) {
    v = std::holds_alternative<std::monostate>(c) ? std::nullopt : std::optional<double>(real_of(c));
  } else if constexpr (std::is_same_v<V, std::optional<std::int64_t>>) {
    const auto* i = std::get_if<std::int64_t>(&c);
    v = i ? std::optional<std::int64_t>(*i) : std::nullopt;
  } else if constexpr (std::is_same_v<V, model::UpAxis>) {
    const auto up = model::parse_up_axis(text_of(c));
    if (!up) throw BadCell("a step with an unknown position '" + text_of(c) + "'");
    v = *up;
  } else if constexpr (std::is_same_v<V, RunStatus>) {
    const auto status = parse_run_status(text_of(c));
    if (!status) throw BadCell("a run with an unknown status '" + text_of(c) + "'");
    v = *status;
  } else {
    static_assert(sizeof(V) == 0, "no SQLite mapping for this field type");
  }
}

/// The column `name` of the field `Field(record)` points at (a captureless lambda, called with
/// the record or the const record); a null pointer: the column does not apply (NULL).
template <class Record, class Field>
Column<Record> column(const char* name, Field) {
  return {name,
          [](const Record& r) -> Cell {
            const auto* v = Field{}(r);
            return v ? to_cell(*v) : Cell();
          },
          [](Record& r, const Cell& c) {
            if (auto* v = Field{}(r)) from_cell(*v, c);
          }};
}

/// A field of the step's summary of kind S (calib::StaticPoint or calib::RateTurn) only.
template <class S, class Field>
auto of(Field) {
  return [](auto& r) {
    auto* s = std::get_if<S>(&r.summary);
    return s ? Field{}(*s) : nullptr;
  };
}
/// A field both kinds of summary have.
template <class Field>
auto of_either(Field) {
  return [](auto& r) { return std::visit([](auto& s) { return Field{}(s); }, r.summary); };
}

using calib::RateTurn;
using calib::StaticPoint;

const char* step_kind(const StepRecord& r) {
  if (std::holds_alternative<RateTurn>(r.summary)) return "turn";
  return r.noise_record ? "record" : r.station ? "station" : "static";
}

/// `steps` after its key `run`. `kind` comes before every summary column: reading it chooses the
/// summary's type, which the later columns fill.
const std::vector<Column<StepRecord>>& step_columns() {
  static const std::vector<Column<StepRecord>> c = {
      column<StepRecord>("step", [](auto& r) { return &r.index; }),
      column<StepRecord>("attempt", [](auto& r) { return &r.attempt; }),
      {"kind", [](const StepRecord& r) -> Cell { return std::string(step_kind(r)); },
       [](StepRecord& r, const Cell& cell) {
         const std::string& kind = text_of(cell);
         if (kind == "static" || kind == "record" || kind == "station") r.summary = StaticPoint{};
         else if (kind == "turn") r.summary = RateTurn{};
         else throw BadCell("a step of unknown kind '" + kind + "'");
         r.noise_record = kind == "record";
         if (kind == "station") r.station = calib::StandAngles{};  // its set angles: the set_* columns
       }},
      column<StepRecord>("up", of_either([](auto& s) { return &s.up; })),
      column<StepRecord>("heading_rad", of<StaticPoint>([](auto& p) { return &p.heading; })),
      column<StepRecord>("azimuth_rad", of_either([](auto& s) { return &s.encoder.azimuth; })),
      column<StepRecord>("inclination_rad", of_either([](auto& s) { return &s.encoder.inclination; })),
      column<StepRecord>("toolface_rad", of_either([](auto& s) { return &s.encoder.toolface; })),
      column<StepRecord>("samples", of_either([](auto& s) { return &s.samples; })),
      column<StepRecord>("duration_s", of_either([](auto& s) { return &s.duration; })),
      column<StepRecord>("start_time_s", of_either([](auto& s) { return &s.start_time; })),
      column<StepRecord>("accel_x_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_rate[0]; })),
      column<StepRecord>("accel_y_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_rate[1]; })),
      column<StepRecord>("accel_z_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_rate[2]; })),
      column<StepRecord>("gyro_x_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_rate[0]; })),
      column<StepRecord>("gyro_y_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_rate[1]; })),
      column<StepRecord>("gyro_z_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_rate[2]; })),
      column<StepRecord>("accel_spread_x_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_spread[0]; })),
      column<StepRecord>("accel_spread_y_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_spread[1]; })),
      column<StepRecord>("accel_spread_z_counts_per_s", of<StaticPoint>([](auto& p) { return &p.accel_spread[2]; })),
      column<StepRecord>("gyro_spread_x_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_spread[0]; })),
      column<StepRecord>("gyro_spread_y_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_spread[1]; })),
      column<StepRecord>("gyro_spread_z_counts_per_s", of<StaticPoint>([](auto& p) { return &p.gyro_spread[2]; })),
      column<StepRecord>("temperature_degc", of_either([](auto& s) { return &s.temperature; })),  // a turn's too (NULL: not recorded, NaN)
      column<StepRecord>("angle_rad", of<RateTurn>([](auto& t) { return &t.angle; })),
      column<StepRecord>("motion_start_s", of<RateTurn>([](auto& t) { return &t.motion_start; })),
      column<StepRecord>("peak_rate_rad_per_s", of<RateTurn>([](auto& t) { return &t.peak_rate; })),
      column<StepRecord>("accel_rad_per_s2", of<RateTurn>([](auto& t) { return &t.accel; })),
      column<StepRecord>("gyro_x_counts", of<RateTurn>([](auto& t) { return &t.gyro_counts[0]; })),
      column<StepRecord>("gyro_y_counts", of<RateTurn>([](auto& t) { return &t.gyro_counts[1]; })),
      column<StepRecord>("gyro_z_counts", of<RateTurn>([](auto& t) { return &t.gyro_counts[2]; })),
      column<StepRecord>("accel_x_counts", of<RateTurn>([](auto& t) { return &t.accel_counts[0]; })),
      column<StepRecord>("accel_y_counts", of<RateTurn>([](auto& t) { return &t.accel_counts[1]; })),
      column<StepRecord>("accel_z_counts", of<RateTurn>([](auto& t) { return &t.accel_counts[2]; })),
      column<StepRecord>("first_sequence", [](auto& r) { return &r.first_sequence; }),
      column<StepRecord>("last_sequence", [](auto& r) { return &r.last_sequence; }),
      column<StepRecord>("crc_errors", [](auto& r) { return &r.crc_errors; }),
      column<StepRecord>("frames_missing", [](auto& r) { return &r.frames_missing; }),
      column<StepRecord>("completed_at", [](auto& r) { return &r.completed_at; }),
      // A verification station's set angles (schema 3).
      column<StepRecord>("set_azimuth_rad", [](auto& r) { return r.station ? &r.station->azimuth : nullptr; }),
      column<StepRecord>("set_inclination_rad", [](auto& r) { return r.station ? &r.station->inclination : nullptr; }),
      column<StepRecord>("set_toolface_rad", [](auto& r) { return r.station ? &r.station->toolface : nullptr; }),
  };
  return c;
}

/// `runs` after its key `id`.
const std::vector<Column<RunHeader>>& run_columns() {
  static const std::vector<Column<RunHeader>> c = {
      column<RunHeader>("status", [](auto& h) { return &h.status; }),
      column<RunHeader>("started_at", [](auto& h) { return &h.started_at; }),
      column<RunHeader>("software_version", [](auto& h) { return &h.software_version; }),
      column<RunHeader>("probe_serial", [](auto& h) { return &h.probe_serial; }),
      column<RunHeader>("probe_firmware", [](auto& h) { return &h.probe_firmware; }),
      column<RunHeader>("plan_name", [](auto& h) { return &h.plan_name; }),
      column<RunHeader>("plan_text", [](auto& h) { return &h.plan_text; }),
      column<RunHeader>("plan_sha256", [](auto& h) { return &h.plan_hash; }),
      column<RunHeader>("bench_text", [](auto& h) { return &h.bench_text; }),
      column<RunHeader>("turntable", [](auto& h) { return &h.turntable; }),
      column<RunHeader>("probe_link", [](auto& h) { return &h.probe_link; }),
      column<RunHeader>("latitude_rad", [](auto& h) { return &h.site.latitude; }),
      column<RunHeader>("height_m", [](auto& h) { return &h.site.height; }),
      column<RunHeader>("surveyed_gravity_m_per_s2", [](auto& h) { return &h.site.surveyed_gravity; }),
      // Probe axis x's nominal scales (before schema 4 the three axes'); runs.probe_type has them all.
      Column<RunHeader>{"nominal_accel_counts_per_s_per_m_per_s2",
                        [](const RunHeader& h) -> Cell { return h.probe_type.nominal().accel[0]; },
                        [](RunHeader& h, const Cell& cell) { h.probe_type.accel.counts_per_unit.fill(real_of(cell)); }},
      Column<RunHeader>{"nominal_gyro_counts_per_rad",
                        [](const RunHeader& h) -> Cell { return h.probe_type.nominal().gyro[0]; },
                        [](RunHeader& h, const Cell& cell) { h.probe_type.gyro.counts_per_unit.fill(real_of(cell)); }},
      column<RunHeader>("sample_rate_hz", [](auto& h) { return &h.sample_rate; }),
      column<RunHeader>("step_count", [](auto& h) { return &h.step_count; }),
      column<RunHeader>("stand_axes", [](auto& h) { return &h.stand_axes; }),
      // Schema 4: the whole probe type (JSON); NULL in a run of an older store, whose type is the
      // two columns above for all three channels, mapped as the conventions, in 0.01 °C.
      Column<RunHeader>{"probe_type", [](const RunHeader& h) -> Cell { return probe_type_json(h.probe_type).dump(); },
                        [](RunHeader& h, const Cell& cell) {
                          if (std::holds_alternative<std::monostate>(cell)) return;
                          try {
                            h.probe_type = probe_type_from_json(nlohmann::json::parse(text_of(cell)));
                          } catch (const std::exception& e) {
                            throw BadCell(std::string("a run whose probe type cannot be read (") + e.what() + ")");
                          }
                        }},
  };
  return c;
}

/// A verdict column: "pass" or "fail".
template <class Record, class Field>
Column<Record> verdict_column(const char* name, Field) {
  return {name, [](const Record& r) -> Cell { return std::string(*Field{}(r) ? "pass" : "fail"); },
          [](Record& r, const Cell& c) { *Field{}(r) = text_of(c) == "pass"; }};
}

/// `solutions` after its key `id`. weighting … flagged are for queries (docs/run-store.md); a
/// solution reads back from its JSON.
const std::vector<Column<SavedSolution>>& solution_columns() {
  static const std::vector<Column<SavedSolution>> c = {
      column<SavedSolution>("run", [](auto& s) { return &s.run; }),
      column<SavedSolution>("solved_at", [](auto& s) { return &s.solved_at; }),
      column<SavedSolution>("software_version", [](auto& s) { return &s.software_version; }),
      column<SavedSolution>("git_commit", [](auto& s) { return &s.git_commit; }),
      column<SavedSolution>("method", [](auto& s) { return &s.method; }),
      {"weighting", [](const SavedSolution& s) -> Cell { return s.weighting(); }, [](SavedSolution&, const Cell&) {}},
      column<SavedSolution>("noise_source", [](auto& s) { return &s.noise_source; }),
      column<SavedSolution>("chi2", [](auto& s) { return &s.fit.chi2; }),
      column<SavedSolution>("dof", [](auto& s) { return &s.fit.dof; }),
      column<SavedSolution>("chi2_per_dof", [](auto& s) { return &s.fit.chi2_per_dof; }),
      column<SavedSolution>("covariance_scale", [](auto& s) { return &s.fit.covariance_scale; }),
      {"flagged",
       [](const SavedSolution& s) -> Cell {
         std::int64_t flagged = 0;
         for (const auto& d : s.fit.diagnostics) flagged += d.reacquire ? 1 : 0;
         return flagged;
       },
       [](SavedSolution&, const Cell&) {}},
      {"solution",
       [](const SavedSolution& s) -> Cell {
         nlohmann::json solution = solution_json(s.fit);
         if (s.over_temperature) solution["over_temperature"] = temperature_fit_json(*s.over_temperature);
         return json_text::canonical(solution);
       },
       [](SavedSolution& s, const Cell& text) {
         try {
           const nlohmann::json j = nlohmann::json::parse(text_of(text));
           s.fit = solution_from_json(j);
           if (j.contains("over_temperature")) s.over_temperature = temperature_fit_from_json(j.at("over_temperature"));
         } catch (const std::exception& e) {
           throw BadCell("solution " + std::to_string(s.id) + " does not read: " + e.what());
         }
       }},
  };
  return c;
}

/// `uploads` after its key `id`.
const std::vector<Column<UploadRecord>>& upload_columns() {
  static const std::vector<Column<UploadRecord>> c = {
      column<UploadRecord>("run", [](auto& u) { return &u.run; }),
      column<UploadRecord>("at", [](auto& u) { return &u.at; }),
      column<UploadRecord>("file", [](auto& u) { return &u.file; }),
      column<UploadRecord>("source_sha256", [](auto& u) { return &u.source_sha256; }),
      column<UploadRecord>("image_sha256", [](auto& u) { return &u.image_sha256; }),
      column<UploadRecord>("image_crc32", [](auto& u) { return &u.image_crc32; }),
      column<UploadRecord>("image_bytes", [](auto& u) { return &u.image_bytes; }),
      column<UploadRecord>("probe_uri", [](auto& u) { return &u.probe_uri; }),
      column<UploadRecord>("probe_serial", [](auto& u) { return &u.probe_serial; }),
      column<UploadRecord>("result", [](auto& u) { return &u.result; }),
      column<UploadRecord>("detail", [](auto& u) { return &u.detail; }),
  };
  return c;
}

/// `verifications` after its key `id`.
const std::vector<Column<VerificationRecord>>& verification_columns() {
  static const std::vector<Column<VerificationRecord>> c = {
      column<VerificationRecord>("run", [](auto& v) { return &v.run; }),
      column<VerificationRecord>("calibration_run", [](auto& v) { return &v.calibration_run; }),
      column<VerificationRecord>("verified_at", [](auto& v) { return &v.verified_at; }),
      column<VerificationRecord>("software_version", [](auto& v) { return &v.software_version; }),
      column<VerificationRecord>("git_commit", [](auto& v) { return &v.git_commit; }),
      column<VerificationRecord>("coefficient_file", [](auto& v) { return &v.coefficient_file; }),
      column<VerificationRecord>("coefficients_sha256", [](auto& v) { return &v.coefficients_sha256; }),
      column<VerificationRecord>("coefficients_json", [](auto& v) { return &v.coefficients_json; }),
      column<VerificationRecord>("stations", [](auto& v) { return &v.stations; }),
      verdict_column<VerificationRecord>("specification", [](auto& v) { return &v.specification; }),
      verdict_column<VerificationRecord>("target", [](auto& v) { return &v.target; }),
      column<VerificationRecord>("result", [](auto& v) { return &v.result; }),
  };
  return c;
}

/// "key, a, b, …" for a SELECT.
template <class Record>
std::string column_list(const char* key, const std::vector<Column<Record>>& columns) {
  std::string s = key;
  for (const auto& c : columns) s.append(", ").append(c.name);
  return s;
}

/// "INSERT INTO table (key, a, b, …) VALUES (?1, ?2, …)", the key first (or left out).
template <class Record>
std::string insert_sql(const char* table, const char* key, const std::vector<Column<Record>>& columns) {
  std::string names = key ? key : "", values = key ? "?1" : "";
  int i = key ? 1 : 0;
  for (const auto& c : columns) {
    const char* separator = i > 0 ? ", " : "";
    ++i;
    names.append(separator).append(c.name);
    values.append(separator).append("?").append(std::to_string(i));
  }
  return std::string("INSERT INTO ") + table + " (" + names + ") VALUES (" + values + ")";
}

class SqliteRunStore final : public RunStore {
 public:
  SqliteRunStore(const std::string& path, bool create) : path_(path) {
    if (!create) {
      std::error_code ec;
      if (!std::filesystem::exists(path, ec)) throw StoreError(path + ": no such run store");
      if (std::filesystem::file_size(path, ec) == 0 && !ec)
        throw StoreError(path + ": not a fogcal run store (empty file)");
    }
    const int flags = SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0) | SQLITE_OPEN_NOMUTEX;
    if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      db_ = nullptr;
      throw StoreError(path + ": cannot open run store: " + msg);
    }
    try {
      sqlite3_busy_timeout(db_, 5000);
      sqlite3_extended_result_codes(db_, 1);
      check_or_create_schema();
      exec("PRAGMA foreign_keys = ON");
      exec("PRAGMA synchronous = FULL");
      Statement wal(db_, path_, "PRAGMA journal_mode = WAL");
      if (!wal.step() || wal.text(0) != "wal") throw StoreError(path_ + ": cannot switch the run store to WAL mode");
    } catch (...) {
      sqlite3_close(db_);
      db_ = nullptr;
      throw;
    }
  }
  ~SqliteRunStore() override { sqlite3_close(db_); }

  const std::string& path() const override { return path_; }

  std::int64_t begin_run(RunHeader h) override {
    const std::string hash = sha256_hex(h.plan_text);
    if (h.plan_hash.empty()) h.plan_hash = hash;
    if (h.plan_hash != hash)
      throw StoreError(path_ + ": plan hash " + h.plan_hash + " is not the SHA-256 of the plan text (" + hash + ")");
    if (h.stand_axes != 1 && h.stand_axes != 3)
      throw StoreError(path_ + ": a run's stand has 1 or 3 axes, not " + std::to_string(h.stand_axes));
    if (h.started_at.empty()) h.started_at = now_iso8601();
    Transaction tx(*this);
    return insert_row("runs", run_columns(), h, tx);
  }

  std::vector<RunHeader> runs() const override {
    std::vector<RunHeader> out;
    Statement s(db_, path_, ("SELECT " + column_list("id", run_columns()) + " FROM runs ORDER BY id").c_str());
    while (s.step()) out.push_back(read_run(s));
    return out;
  }

  RunHeader run(std::int64_t id) const override {
    Statement s(db_, path_, ("SELECT " + column_list("id", run_columns()) + " FROM runs WHERE id = ?1").c_str());
    s.bind(1, id);
    if (!s.step()) throw StoreError(path_ + ": no run " + std::to_string(id));
    return read_run(s);
  }

  std::optional<std::int64_t> latest_run() const override {
    Statement s(db_, path_, "SELECT max(id) FROM runs");
    if (!s.step() || s.is_null(0)) return std::nullopt;
    return s.integer(0);
  }

  void set_status(std::int64_t id, RunStatus status) override {
    Transaction tx(*this);
    Statement s(db_, path_, "UPDATE runs SET status = ?1 WHERE id = ?2");
    s.bind(1, std::string(to_string(status))).bind(2, id);
    s.run();
    if (sqlite3_changes(db_) != 1) throw StoreError(path_ + ": no run " + std::to_string(id));
    tx.commit();
  }

  void append_frames(std::int64_t run_id, std::size_t step, int attempt,
                     std::span<const wire::probe::DataFrame> frames) override {
    if (attempt < 0) throw StoreError(path_ + ": attempt " + std::to_string(attempt) + " is negative");
    if (frames.empty()) return;
    Transaction tx(*this);
    check_step(run_id, step);
    if (completed(run_id, step))
      throw StoreError(path_ + ": run " + std::to_string(run_id) + " step " + std::to_string(step + 1) +
                       " is already completed; no more frames can be added to it");
    const std::string at = now_iso8601();
    Statement s(db_, path_,
                "INSERT INTO frame_chunks (run, step, attempt, frame_count, first_sequence, last_sequence, "
                "encoding, raw_bytes, data, written_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
    for (std::size_t begin = 0; begin < frames.size(); begin += kMaxFramesPerChunk) {
      const auto chunk = frames.subspan(begin, std::min(kMaxFramesPerChunk, frames.size() - begin));
      const std::vector<std::uint8_t> packed = frame_columns::encode(chunk);
      s.reset();
      s.bind(1, run_id).bind(2, static_cast<std::int64_t>(step)).bind(3, std::int64_t{attempt});
      s.bind(4, static_cast<std::int64_t>(chunk.size())).bind(5, std::int64_t{chunk.front().sequence});
      s.bind(6, std::int64_t{chunk.back().sequence}).bind(7, std::string("columns"));
      s.bind(8, static_cast<std::int64_t>(chunk.size() * wire::probe::kDataPayloadSize));
      s.bind(9, std::span<const std::uint8_t>(packed));
      s.bind(10, at);
      s.run();
    }
    tx.commit();
  }

  /// Pull-based reading of one attempt's frames, a chunk (one row) at a time; one gyro axis a
  /// batch of rows at a time, inflated by up to two threads.
  class Reader final : public FrameReader {
   public:
    Reader(const SqliteRunStore& store, std::int64_t run_id, std::size_t step, int attempt)
        : store_(store),
          s_(store.db_, store.path_,
             "SELECT frame_count, encoding, raw_bytes, data FROM frame_chunks "
             "WHERE run = ?1 AND step = ?2 AND attempt = ?3 ORDER BY id") {
      s_.bind(1, run_id).bind(2, static_cast<std::int64_t>(step)).bind(3, std::int64_t{attempt});
    }
    ~Reader() override { stop_worker(); }
    Reader(const Reader&) = delete;
    Reader& operator=(const Reader&) = delete;

    std::size_t read(std::span<wire::probe::DataFrame> out) override {
      if (gyro_started_) throw std::logic_error("read after read_gyro");
      std::size_t n = 0;
      while (n < out.size()) {
        if (at_ == chunk_.size()) {
          chunk_.clear();
          at_ = 0;
          if (fetch(rows_, 1) == 0) break;
          decode_frames(rows_[0], chunk_);
          continue;
        }
        const std::size_t k = std::min(out.size() - n, chunk_.size() - at_);
        std::copy_n(chunk_.begin() + static_cast<std::ptrdiff_t>(at_), k, out.begin() + static_cast<std::ptrdiff_t>(n));
        n += k;
        at_ += k;
      }
      return n;
    }
    std::size_t read_gyro(std::size_t axis, std::span<std::uint32_t> sequence, std::span<std::int32_t> counts) override {
      if (axis > 2) throw std::out_of_range("read_gyro: axis " + std::to_string(axis) + " is not 0, 1 or 2");
      if (counts_only_) throw std::logic_error("read_gyro after read_gyro_counts");
      const std::size_t want = std::min(sequence.size(), counts.size());
      return pull_gyro(axis, sequence.first(want), counts.first(want));
    }
    std::size_t read_gyro_counts(std::size_t axis, std::span<std::int32_t> counts) override {
      if (axis > 2) throw std::out_of_range("read_gyro_counts: axis " + std::to_string(axis) + " is not 0, 1 or 2");
      counts_only_ = true;  // the batches still to come without their sequences
      return pull_gyro(axis, {}, counts);
    }
    void set_threads(int threads) override { threads_ = std::max(1, threads); }

   private:
    // Up to counts.size() frames' counts of the axis, and their sequences unless `sequence` is
    // empty (else it is as long as counts), a batch of rows at a time.
    std::size_t pull_gyro(std::size_t axis, std::span<std::uint32_t> sequence, std::span<std::int32_t> counts) {
      std::size_t n = 0;
      while (n < counts.size()) {
        if (at_ == gyro_.size()) {
          if (!next_batch(axis)) break;
          continue;
        }
        const std::size_t k = std::min(counts.size() - n, gyro_.size() - at_);
        const auto from = static_cast<std::ptrdiff_t>(at_), to = static_cast<std::ptrdiff_t>(n);
        if (!sequence.empty()) std::copy_n(sequence_.begin() + from, k, sequence.begin() + to);
        std::copy_n(gyro_.begin() + from, k, counts.begin() + to);
        n += k;
        at_ += k;
      }
      return n;
    }

    struct Row {
      std::size_t count = 0;
      std::string encoding;
      std::vector<std::uint8_t> data;
    };
    static constexpr std::size_t kBatch = 32;  // rows a gyro batch inflates (≤ 131 072 frames, 1 MB decoded)

    // Up to `rows` more rows into `into`; their number (0 at the end).
    std::size_t fetch(std::vector<Row>& into, std::size_t rows) {
      if (into.size() < rows) into.resize(rows);
      std::size_t fetched = 0;
      while (fetched < rows && !done_) {
        if (!s_.step()) {
          done_ = true;  // (a finished statement is not stepped again: it would start over)
          break;
        }
        Row& r = into[fetched++];
        r.count = static_cast<std::size_t>(s_.integer(0));
        r.encoding = s_.text(1);
        const auto raw_bytes = static_cast<std::size_t>(s_.integer(2));
        if (r.count == 0 || raw_bytes != r.count * wire::probe::kDataPayloadSize) store_.corrupt("a frame chunk of the wrong size");
        const auto data = s_.blob(3);
        r.data.assign(data.begin(), data.end());
      }
      return fetched;
    }

    // Every frame of a row, appended to out.
    void decode_frames(const Row& r, std::vector<wire::probe::DataFrame>& out) const {
      const std::size_t raw_bytes = r.count * wire::probe::kDataPayloadSize;
      if (r.encoding == "columns") {
        if (!frame_columns::decode(r.data, r.count, out)) store_.corrupt("a frame chunk whose columns do not decode");
        return;
      }
      std::vector<std::uint8_t> inflated;
      std::span<const std::uint8_t> raw(r.data);
      if (r.encoding == "zlib") {
        inflated.resize(raw_bytes);
        uLongf size = static_cast<uLongf>(raw_bytes);
        if (uncompress(inflated.data(), &size, r.data.data(), static_cast<uLong>(r.data.size())) != Z_OK || size != raw_bytes)
          store_.corrupt("a frame chunk that does not decompress");
        raw = inflated;
      } else if (r.encoding != "raw" || r.data.size() != raw_bytes) {
        store_.corrupt("a frame chunk of the wrong size");
      }
      wire::probe::Packet packet;
      packet.type = static_cast<std::uint8_t>(wire::probe::Type::Data);
      out.reserve(out.size() + r.count);
      for (std::size_t k = 0; k < r.count; ++k) {
        const auto* p = raw.data() + k * wire::probe::kDataPayloadSize;
        packet.payload.assign(p, p + wire::probe::kDataPayloadSize);
        const auto frame = wire::probe::decode_data(packet);
        if (!frame) store_.corrupt("an undecodable frame");
        out.push_back(*frame);
      }
    }

    // One row's sequences (unless `sequence` is empty) and gyro axis into the spans (its count long).
    void decode_axis(const Row& r, std::size_t axis, std::span<std::uint32_t> sequence, std::span<std::int32_t> gyro) const {
      if (r.encoding == "columns") {
        if (!frame_columns::decode_gyro(r.data, axis, sequence, gyro))
          store_.corrupt("a frame chunk whose columns do not decode");
        return;
      }
      std::vector<wire::probe::DataFrame> frames;
      decode_frames(r, frames);
      for (std::size_t k = 0; k < frames.size(); ++k) {
        if (!sequence.empty()) sequence[k] = frames[k].sequence;
        gyro[k] = frames[k].gyro[axis];
      }
    }

    // The next batch of rows' sequences and gyro axis into sequence_, gyro_. With threads, a
    // worker of this reader's own decodes the batch's rows while this thread fetches the next
    // batch from SQLite, then helps it with the rows left (each row taken once, by either: the
    // result is the same). Fetching, then decoding two halves on a thread started per batch had
    // the stream waiting on one or the other most of the time (0.8 s for 10^8 frames, 55 % busy).
    bool next_batch(std::size_t axis) {
      gyro_started_ = true;
      sequence_.clear();
      gyro_.clear();
      at_ = 0;
      const bool parallel = threads_ > 1;
      if (prefetched_ > 0) {  // fetched by the last call, as it decoded
        std::swap(rows_, next_rows_);
        fetched_ = std::exchange(prefetched_, 0);
      } else {
        fetched_ = fetch(rows_, parallel ? kBatch : 1);
      }
      if (fetched_ == 0) return false;
      std::vector<std::size_t> first(fetched_ + 1, 0);
      for (std::size_t k = 0; k < fetched_; ++k) first[k + 1] = first[k] + rows_[k].count;
      sequence_.resize(counts_only_ ? 0 : first[fetched_]);
      gyro_.resize(first[fetched_]);
      auto row = [this, &first, axis](std::size_t k) {
        decode_axis(rows_[k], axis,
                    counts_only_ ? std::span<std::uint32_t>() : std::span(sequence_).subspan(first[k], rows_[k].count),
                    std::span(gyro_).subspan(first[k], rows_[k].count));
      };
      if (!parallel) {
        for (std::size_t k = 0; k < fetched_; ++k) row(k);
        return true;
      }
      Worker& w = worker();
      std::atomic<std::size_t> next{0};
      auto rows_left = [&] {
        for (std::size_t k = next++; k < fetched_; k = next++) row(k);
      };
      {
        std::lock_guard<std::mutex> lock(w.mutex);
        w.job = rows_left;
        w.error = nullptr;
      }
      w.changed.notify_all();
      std::exception_ptr mine;
      try {
        prefetched_ = fetch(next_rows_, kBatch);
        rows_left();
      } catch (...) {
        mine = std::current_exception();
        next = fetched_;  // the worker takes no more rows
      }
      std::unique_lock<std::mutex> lock(w.mutex);
      w.changed.wait(lock, [&] { return !w.job; });
      if (mine) std::rethrow_exception(mine);
      if (w.error) std::rethrow_exception(w.error);
      return true;
    }

    // The thread that decodes rows beside the reader's: one job at a time, cleared when done.
    struct Worker {
      std::mutex mutex;
      std::condition_variable changed;
      std::function<void()> job;
      std::exception_ptr error;
      bool stop = false;
      std::thread thread;
    };
    Worker& worker() {
      if (!worker_) {
        worker_ = std::make_unique<Worker>();
        worker_->thread = std::thread([w = worker_.get()] {
          std::unique_lock<std::mutex> lock(w->mutex);
          for (;;) {
            w->changed.wait(lock, [&] { return w->stop || w->job; });
            if (!w->job) return;
            lock.unlock();
            std::exception_ptr failed;
            try {
              w->job();
            } catch (...) {
              failed = std::current_exception();
            }
            lock.lock();
            w->error = failed;
            w->job = nullptr;
            w->changed.notify_all();
          }
        });
      }
      return *worker_;
    }
    void stop_worker() {
      if (!worker_) return;
      {
        std::lock_guard<std::mutex> lock(worker_->mutex);
        worker_->stop = true;
      }
      worker_->changed.notify_all();
      worker_->thread.join();
    }

    const SqliteRunStore& store_;
    Statement s_;
    std::vector<Row> rows_, next_rows_;  // the batch being decoded; the next one, fetched meanwhile
    std::size_t fetched_ = 0, prefetched_ = 0;
    std::unique_ptr<Worker> worker_;
    std::vector<wire::probe::DataFrame> chunk_;
    std::vector<std::uint32_t> sequence_;
    std::vector<std::int32_t> gyro_;
    std::size_t at_ = 0;
    int threads_ = 1;
    bool done_ = false;
    bool counts_only_ = false;  // read_gyro_counts was called: the sequences are not decoded
    bool gyro_started_ = false;  // a gyro batch was read (rows may have been fetched ahead)
  };

  int resolve_attempt(std::int64_t run_id, std::size_t step, int attempt) const {
    if (attempt >= 0) return attempt;
    Statement a(db_, path_, "SELECT attempt FROM steps WHERE run = ?1 AND step = ?2");
    a.bind(1, run_id).bind(2, static_cast<std::int64_t>(step));
    if (!a.step())
      throw StoreError(path_ + ": run " + std::to_string(run_id) + " step " + std::to_string(step + 1) + " is not completed");
    return static_cast<int>(a.integer(0));
  }

  std::unique_ptr<FrameReader> read_frames(std::int64_t run_id, std::size_t step, int attempt) const override {
    return std::make_unique<Reader>(*this, run_id, step, resolve_attempt(run_id, step, attempt));
  }

  void for_each_frame(std::int64_t run_id, std::size_t step, int attempt,
                      const std::function<void(const wire::probe::DataFrame&)>& visit) const override {
    Reader reader(*this, run_id, step, resolve_attempt(run_id, step, attempt));
    std::array<wire::probe::DataFrame, 256> buffer;
    while (const std::size_t n = reader.read(buffer))
      for (std::size_t k = 0; k < n; ++k) visit(buffer[k]);
  }

  int attempts(std::int64_t run_id, std::size_t step) const override {
    Statement s(db_, path_,
                "SELECT max(a) FROM (SELECT max(attempt) AS a FROM frame_chunks WHERE run = ?1 AND step = ?2 "
                "UNION ALL SELECT attempt FROM steps WHERE run = ?1 AND step = ?2)");
    s.bind(1, run_id).bind(2, static_cast<std::int64_t>(step));
    if (!s.step() || s.is_null(0)) return 0;
    return static_cast<int>(s.integer(0)) + 1;
  }

  void complete_step(std::int64_t run_id, const StepRecord& r) override {
    if (r.attempt < 0) throw StoreError(path_ + ": attempt " + std::to_string(r.attempt) + " is negative");
    Transaction tx(*this);
    check_step(run_id, r.index);
    if (completed(run_id, r.index))
      throw StoreError(path_ + ": run " + std::to_string(run_id) + " step " + std::to_string(r.index + 1) +
                       " is already completed");
    if (r.noise_record && r.station) throw StoreError(path_ + ": a step is a noise record or a station, not both");
    if ((r.noise_record || r.station) && !std::holds_alternative<StaticPoint>(r.summary))
      throw StoreError(path_ + ": a noise record's or a station's summary must be a static point");
    StepRecord row = r;
    if (row.completed_at.empty()) row.completed_at = now_iso8601();
    Statement s(db_, path_, insert_sql("steps", "run", step_columns()).c_str());
    s.bind(1, run_id);
    int i = 1;
    for (const auto& c : step_columns()) s.bind(++i, c.get(row));
    s.run();
    tx.commit();
  }

  std::vector<StepRecord> steps(std::int64_t run_id) const override {
    Statement s(db_, path_,
                ("SELECT " + column_list("run", step_columns()) + " FROM steps WHERE run = ?1 ORDER BY step").c_str());
    s.bind(1, run_id);
    std::vector<StepRecord> out;
    while (s.step()) {
      StepRecord r;
      int i = 0;
      for (const auto& c : step_columns()) read_cell(c, r, s, ++i);
      out.push_back(std::move(r));
    }
    return out;
  }

  std::size_t first_incomplete_step(std::int64_t run_id) const override {
    const RunHeader h = run(run_id);
    Statement s(db_, path_, "SELECT step FROM steps WHERE run = ?1 ORDER BY step");
    s.bind(1, run_id);
    std::size_t expected = 0;
    while (s.step() && static_cast<std::size_t>(s.integer(0)) == expected) ++expected;
    return std::min(expected, h.step_count);
  }

  void log_event(std::int64_t run_id, const std::string& text) override {
    Transaction tx(*this);
    run(run_id);
    Statement s(db_, path_, "INSERT INTO events (run, at, text) VALUES (?1, ?2, ?3)");
    s.bind(1, run_id).bind(2, now_iso8601()).bind(3, text);
    s.run();
    tx.commit();
  }

  std::int64_t save_solution(const SavedSolution& sol) override {
    if (sol.method != "full")
      throw StoreError(path_ + ": only full-fit solutions are kept, not '" + sol.method + "'");
    if (sol.over_temperature && !sol.fit.temperature_model)
      throw StoreError(path_ + ": a fit over temperature's joint fit has no temperature model");
    SavedSolution row = sol;
    if (row.solved_at.empty()) row.solved_at = now_iso8601();
    Transaction tx(*this);
    run(sol.run);
    return insert_row("solutions", solution_columns(), row, tx);
  }

  std::optional<SavedSolution> latest_solution(std::int64_t run_id) const override {
    run(run_id);
    return read_solution("WHERE run = ?1 ORDER BY id DESC LIMIT 1", run_id);
  }

  std::optional<SavedSolution> solution(std::int64_t id) const override { return read_solution("WHERE id = ?1", id); }

  std::optional<SavedSolution> read_solution(const std::string& where, std::int64_t key) const {
    Statement s(db_, path_, ("SELECT " + column_list("id", solution_columns()) + " FROM solutions " + where).c_str());
    s.bind(1, key);
    if (!s.step()) return std::nullopt;
    return read_row<SavedSolution>(s, solution_columns());
  }

  std::int64_t record_upload(const UploadRecord& u) override {
    if (u.result != "ok" && u.result != "refused" && u.result != "failed")
      throw StoreError(path_ + ": unknown upload result '" + u.result + "'");
    Transaction tx(*this);
    UploadRecord row = u;
    if (!holds_run(row.run)) row.run.reset();  // the file's run may be in another store
    if (row.at.empty()) row.at = now_iso8601();
    return insert_row("uploads", upload_columns(), row, tx);
  }

  std::vector<UploadRecord> uploads() const override {
    Statement s(db_, path_, ("SELECT " + column_list("id", upload_columns()) + " FROM uploads ORDER BY id").c_str());
    std::vector<UploadRecord> out;
    while (s.step()) out.push_back(read_row<UploadRecord>(s, upload_columns()));
    return out;
  }

  void append_attitude_frames(std::int64_t run_id, std::size_t step, int attempt,
                              std::span<const wire::probe::AttitudeFrame> frames) override {
    if (frames.empty()) return;
    if (attempt < 0) throw StoreError(path_ + ": attempt " + std::to_string(attempt) + " is negative");
    Transaction tx(*this);
    check_step(run_id, step);
    Statement s(db_, path_,
                "INSERT INTO attitude_frames (run, step, attempt, sequence, data, written_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
    const std::string at = now_iso8601();
    for (const wire::probe::AttitudeFrame& a : frames) {
      const std::vector<std::uint8_t> packet = wire::probe::encode_attitude(a);
      const std::span<const std::uint8_t> payload(packet.data() + wire::probe::kHeaderSize, wire::probe::kAttitudePayloadSize);
      s.reset();
      s.bind(1, run_id).bind(2, static_cast<std::int64_t>(step)).bind(3, std::int64_t{attempt});
      s.bind(4, static_cast<std::int64_t>(a.sequence)).bind(5, payload).bind(6, at);
      s.run();
    }
    tx.commit();
  }

  std::vector<wire::probe::AttitudeFrame> attitude_frames(std::int64_t run_id, std::size_t step, int attempt) const override {
    const int a = resolve_attempt(run_id, step, attempt);
    Statement s(db_, path_, "SELECT data FROM attitude_frames WHERE run = ?1 AND step = ?2 AND attempt = ?3 ORDER BY id");
    s.bind(1, run_id).bind(2, static_cast<std::int64_t>(step)).bind(3, std::int64_t{a});
    std::vector<wire::probe::AttitudeFrame> out;
    wire::probe::Packet packet;
    packet.type = static_cast<std::uint8_t>(wire::probe::Type::Attitude);
    while (s.step()) {
      const auto data = s.blob(0);
      packet.payload.assign(data.begin(), data.end());
      const auto frame = wire::probe::decode_attitude(packet);
      if (!frame) corrupt("an undecodable attitude frame");
      out.push_back(*frame);
    }
    return out;
  }

  std::int64_t save_verification(const VerificationRecord& v) override {
    Transaction tx(*this);
    run(v.run);
    VerificationRecord row = v;
    if (!holds_run(row.calibration_run)) row.calibration_run.reset();  // the file's run may be in another store
    if (row.verified_at.empty()) row.verified_at = now_iso8601();
    return insert_row("verifications", verification_columns(), row, tx);
  }

  std::vector<VerificationRecord> verifications() const override {
    Statement s(db_, path_,
                ("SELECT " + column_list("id", verification_columns()) + " FROM verifications ORDER BY id").c_str());
    std::vector<VerificationRecord> out;
    while (s.step()) out.push_back(read_row<VerificationRecord>(s, verification_columns()));
    return out;
  }

  calib::Observations observations(std::int64_t run_id) const override {
    const RunHeader h = run(run_id);
    calib::Observations obs;
    obs.site = h.site;
    obs.nominal = h.probe_type.nominal();
    obs.stand_axes = h.stand_axes;
    for (const StepRecord& r : steps(run_id)) {
      if (r.noise_record || r.station) continue;  // for the noise analysis (fogcal allan) or verification, not the solvers
      if (const auto* p = std::get_if<calib::StaticPoint>(&r.summary))
        obs.points.push_back(*p);
      else
        obs.turns.push_back(std::get<calib::RateTurn>(r.summary));
    }
    return obs;
  }

 private:
  class Transaction {
   public:
    explicit Transaction(SqliteRunStore& store) : store_(store) { store_.exec("BEGIN IMMEDIATE"); }
    ~Transaction() {
      if (!done_) sqlite3_exec(store_.db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void commit() {
      store_.exec("COMMIT");
      done_ = true;
    }

   private:
    SqliteRunStore& store_;
    bool done_ = false;
  };

  void exec(const char* sql) const {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string msg = err ? err : sqlite3_errmsg(db_);
      sqlite3_free(err);
      throw StoreError(path_ + ": " + msg);
    }
  }

  [[noreturn]] void corrupt(const std::string& what) const {
    throw StoreError(path_ + ": corrupt run store: " + what);
  }

  void check_or_create_schema() {
    std::int64_t app_id = 0, version = 0, objects = 0;
    try {
      Statement s(db_, path_, "PRAGMA application_id");
      s.step();
      app_id = s.integer(0);
    } catch (const StoreError&) {
      if ((sqlite3_extended_errcode(db_) & 0xff) == SQLITE_NOTADB)
        throw StoreError(path_ + ": not a fogcal run store (not an SQLite database)");
      throw;
    }
    {
      Statement s(db_, path_, "PRAGMA user_version");
      s.step();
      version = s.integer(0);
    }
    {
      Statement s(db_, path_, "SELECT count(*) FROM sqlite_schema");
      s.step();
      objects = s.integer(0);
    }
    if (app_id == 0 && version == 0 && objects == 0) {
      Transaction tx(*this);
      exec(kSchemaBeforeSteps);
      exec(kStepsV1);
      exec(kSchemaAfterSteps);
      exec(kSchemaV2);
      exec(kSchemaV3);
      exec(kSchemaV4);
      migrate_to_v5();
      exec(("PRAGMA application_id = " + std::to_string(kApplicationId)).c_str());
      exec(("PRAGMA user_version = " + std::to_string(kSchemaVersion)).c_str());
      tx.commit();
      return;
    }
    if (app_id != kApplicationId) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "0x%08x", static_cast<unsigned>(app_id));
      throw StoreError(path_ + ": not a fogcal run store (SQLite application_id " + buf + ")");
    }
    if (version > kSchemaVersion)
      throw StoreError(path_ + ": run store schema version " + std::to_string(version) +
                       " is newer than this fogcal reads (" + std::to_string(kSchemaVersion) + ")");
    if (version < 1) throw StoreError(path_ + ": corrupt run store: schema version " + std::to_string(version));
    if (version < kSchemaVersion) {  // migrate in place, one version at a time, in one transaction
      Transaction tx(*this);
      std::int64_t now = 0;
      {
        Statement again(db_, path_, "PRAGMA user_version");  // another process may have migrated it
        again.step();
        now = again.integer(0);
      }  // (finalised: a pending statement would lock the table the migration drops)
      if (now <= 1) exec(kSchemaV2);  // version 2 only adds tables
      if (now <= 2) exec(kSchemaV3);  // version 3 rebuilds `steps` and adds tables
      if (now <= 3) exec(kSchemaV4);  // version 4 adds a column to `runs`
      if (now <= 4) migrate_to_v5();  // version 5 lets frame chunks be `columns`
      exec(("PRAGMA user_version = " + std::to_string(kSchemaVersion)).c_str());
      tx.commit();
    }
  }

  // Version 5 (inside the caller's transaction): `frame_chunks` takes `columns` chunks.
  void migrate_to_v5() {
    std::int64_t schema = 0;
    {
      Statement s(db_, path_, "PRAGMA schema_version");
      s.step();
      schema = s.integer(0);
    }
    exec("PRAGMA writable_schema = ON");
    {
      Statement s(db_, path_,
                  "UPDATE sqlite_schema SET sql = replace(sql, ?1, ?2) WHERE type = 'table' AND name = 'frame_chunks' "
                  "AND instr(sql, ?1) > 0");
      s.bind(1, std::string(kFrameEncodingsV1to4)).bind(2, std::string(kFrameEncodingsV5));
      s.run();
      if (sqlite3_changes(db_) != 1) {
        exec("PRAGMA writable_schema = OFF");
        corrupt("frame_chunks is not the table schema versions 1 to 4 made");
      }
    }
    exec(("PRAGMA schema_version = " + std::to_string(schema + 1)).c_str());
    exec("PRAGMA writable_schema = OFF");
  }

  /// Whether `id` names a run of this store.
  bool holds_run(std::optional<std::int64_t> id) const {
    if (!id) return false;
    Statement r(db_, path_, "SELECT 1 FROM runs WHERE id = ?1");
    r.bind(1, *id);
    return r.step();
  }

  RunHeader read_run(const Statement& s) const { return read_row<RunHeader>(s, run_columns()); }

  /// Inserts `r` as a new row of `table` (its key assigned by SQLite), commits, returns the key.
  template <class Record>
  std::int64_t insert_row(const char* table, const std::vector<Column<Record>>& columns, const Record& r, Transaction& tx) {
    Statement s(db_, path_, insert_sql(table, nullptr, columns).c_str());
    int i = 0;
    for (const auto& c : columns) s.bind(++i, c.get(r));
    s.run();
    const std::int64_t id = sqlite3_last_insert_rowid(db_);
    tx.commit();
    return id;
  }

  /// The record of the row `s` stands at, selected as column_list("id", columns).
  template <class Record>
  Record read_row(const Statement& s, const std::vector<Column<Record>>& columns) const {
    Record r;
    r.id = s.integer(0);
    int i = 0;
    for (const auto& c : columns) read_cell(c, r, s, ++i);
    return r;
  }

  template <class Record>
  void read_cell(const Column<Record>& c, Record& r, const Statement& s, int index) const {
    try {
      c.set(r, s.cell(index));
    } catch (const BadCell& e) {
      corrupt(e.what());
    }
  }

  void check_step(std::int64_t run_id, std::size_t step) const {
    const RunHeader h = run(run_id);
    if (step >= h.step_count)
      throw StoreError(path_ + ": run " + std::to_string(run_id) + " has " + std::to_string(h.step_count) +
                       " steps, no step " + std::to_string(step + 1));
  }

  bool completed(std::int64_t run_id, std::size_t step) const {
    Statement s(db_, path_, "SELECT 1 FROM steps WHERE run = ?1 AND step = ?2");
    s.bind(1, run_id).bind(2, static_cast<std::int64_t>(step));
    return s.step();
  }

  std::string path_;
  sqlite3* db_ = nullptr;
};

}  // namespace

std::string_view detail::steps_table_v1() { return kStepsV1; }

void RunStore::append_attitude_frames(std::int64_t, std::size_t, int, std::span<const wire::probe::AttitudeFrame> frames) {
  if (!frames.empty()) throw StoreError(path() + ": this run store keeps no attitude frames");
}
std::vector<wire::probe::AttitudeFrame> RunStore::attitude_frames(std::int64_t, std::size_t, int) const { return {}; }
std::int64_t RunStore::save_verification(const VerificationRecord&) {
  throw StoreError(path() + ": this run store keeps no verifications");
}
std::vector<VerificationRecord> RunStore::verifications() const { return {}; }
std::optional<SavedSolution> RunStore::solution(std::int64_t id) const {
  for (const RunHeader& h : runs())
    if (auto s = latest_solution(h.id); s && s->id == id) return s;
  return std::nullopt;
}

const char* to_string(RunStatus status) {
  switch (status) {
    case RunStatus::Running: return "running";
    case RunStatus::Held: return "held";
    case RunStatus::Aborted: return "aborted";
    case RunStatus::Complete: return "complete";
  }
  return "unknown";
}

std::optional<RunStatus> parse_run_status(std::string_view text) {
  for (RunStatus s : {RunStatus::Running, RunStatus::Held, RunStatus::Aborted, RunStatus::Complete})
    if (text == to_string(s)) return s;
  return std::nullopt;
}

std::size_t FrameReader::read_gyro(std::size_t axis, std::span<std::uint32_t> sequence, std::span<std::int32_t> counts) {
  std::array<wire::probe::DataFrame, 256> buffer;
  const std::size_t want = std::min({sequence.size(), counts.size(), buffer.size()});
  const std::size_t n = read(std::span(buffer).first(want));
  for (std::size_t k = 0; k < n; ++k) {
    sequence[k] = buffer[k].sequence;
    counts[k] = buffer[k].gyro.at(axis);
  }
  return n;
}

std::size_t FrameReader::read_gyro_counts(std::size_t axis, std::span<std::int32_t> counts) {
  std::array<std::uint32_t, 256> sequence;
  return read_gyro(axis, std::span(sequence).first(std::min(sequence.size(), counts.size())), counts);
}

std::unique_ptr<RunStore> RunStore::open(const std::string& path) {
  return std::make_unique<SqliteRunStore>(path, true);
}

std::unique_ptr<RunStore> RunStore::open_existing(const std::string& path) {
  return std::make_unique<SqliteRunStore>(path, false);
}

}  // namespace fogcal::bench
