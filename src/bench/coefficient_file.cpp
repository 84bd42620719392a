// The coefficient file: JSON master and firmware image (docs/coefficient-file.md).
#include "fogcal/bench/coefficient_file.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <tuple>
#include <type_traits>

#include "fogcal/bench/bench_file.hpp"
#include "fogcal/bench/build_info.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/bench/json_text.hpp"
#include "probe_type_json.hpp"

namespace fogcal::bench {

namespace {

using nlohmann::json;
using namespace units;

// ------------------------------------------------------------------ engineering ↔ SI
// Every engineering unit of model::engineering_values is a linear function of an SI quantity:
// si = offset + factor · engineering (the offset is the nominal scale for scale errors).
struct SiConversion {
  std::string unit;
  double factor = 1.0;
  double offset = 0.0;
};

SiConversion si_conversion(const std::string& name, const std::string& unit, const model::NominalScales& nominal) {
  const bool accel = name.rfind("accel.", 0) == 0;
  // "accel.y.scale_error", "gyro.z.scale_error": the axis after the sensor's name
  const std::size_t dot = name.find('.');
  const Eigen::Index axis = dot != std::string::npos && dot + 1 < name.size() && name[dot + 1] >= 'x' && name[dot + 1] <= 'z'
                                ? name[dot + 1] - 'x'
                                : 0;
  if (unit == "ug") return {"m_per_s2", kMicroG, 0.0};
  if (unit == "arcsec") return {"rad", kArcsec, 0.0};
  if (unit == "deg_per_h") return {"rad_per_s", kDegPerHour, 0.0};
  if (unit == "deg_per_h_per_g") return {"rad_per_s_per_m_per_s2", kDegPerHour / kStandardGravity, 0.0};
  if (unit == "ppm" && accel) return {"counts_per_s_per_m_per_s2", nominal.accel[axis] * kPpm, nominal.accel[axis]};
  if (unit == "ppm") return {"counts_per_rad", nominal.gyro[axis] * kPpm, nominal.gyro[axis]};
  throw std::logic_error("coefficient file: no SI unit for " + name + " [" + unit + "]");
}

// ------------------------------------------------------------------ the correction, in words
struct Equation {
  const char* symbols;
  const char* words;
};
constexpr Equation kEquations[] = {
    {"n_a = N_a / T;  n_g = N_g / T",
     "Divide the accelerometer counts N_a and the gyro counts N_g of one sample period (x, y, z, as the probe's "
     "data frame carries them) by the period's length T in s: the count rates n_a and n_g, counts/s."},
    {"f = A · (n_a − k0)",
     "Subtract the accelerometer bias k0 (counts/s) from n_a and multiply by the accelerometer correction matrix "
     "A (m/s² per count/s; A = (diag(Ka)·Ua)⁻¹ removes the scale factors and the misalignments): the specific "
     "force f in the body frame, m/s² (an axis pointing up reads +g)."},
    {"w = n_g ⊘ Kg − d0 − Dg · f",
     "Divide each gyro's count rate by its scale factor Kg (counts/rad), then subtract its bias d0 (rad/s) and "
     "its g-sensitivity Dg (rad/s per m/s², a 3×3 matrix) times f from the previous step: the rate along each "
     "gyro's sensitive axis, rad/s."},
    {"ω = G · w",
     "Multiply by the gyro axis correction matrix G = Ug⁻¹ (removes the gyros' misalignments): the angular rate "
     "ω of the body frame, rad/s, right-handed about body x, y, z."},
};
constexpr const char* kCorrectionInputs =
    "Per sample: the data frame's accelerometer and gyro counts (docs/probe-protocol.md) and the sample period T. "
    "Vectors are x, y, z; matrices are given row by row, M[row][column]; '·' is the matrix product, '⊘' "
    "element-wise division. The body frame is the calibration fixture's (docs/conventions.md): z along the tool, "
    "downhole; x and y across it, right-handed.";
constexpr const char* kUncertaintyNote =
    "sigma: 1σ standard uncertainty; expanded_uncertainty_k2: U = 2σ, coverage factor k = 2 "
    "(about 95 % for a normal distribution). From the full fit's covariance (docs/model.md §Full fit).";

json rows(const std::array<double, 9>& m) {
  return json::array({json::array({m[0], m[1], m[2]}), json::array({m[3], m[4], m[5]}), json::array({m[6], m[7], m[8]})});
}

json uncertain(const UncertainValue& v) {
  return {{"estimate", v.estimate}, {"sigma", v.sigma}, {"expanded_uncertainty_k2", v.expanded}};
}

json temperature(const TemperatureRange& t) { return {{"mean", t.mean}, {"min", t.min}, {"max", t.max}}; }

json to_json(const CoefficientFile& f) {
  json j;
  j["schema_version"] = f.schema_version;
  j["file"] = "fogcal coefficient file";
  j["created_utc"] = f.created_utc;
  j["convention"] = {{"id", kConventionId}, {"document", "docs/conventions.md"}};
  j["probe"] = {{"serial", f.probe_serial}, {"firmware", f.probe_firmware}};
  j["bench"] = {{"name", f.bench_name}, {"stand_axes", f.stand_axes}};
  j["site"] = {{"latitude_deg", f.latitude_deg},
               {"height_m", f.height_m},
               {"gravity_m_per_s2", f.gravity_m_per_s2},
               {"gravity_source", f.gravity_surveyed ? "surveyed" : "WGS-84 normal gravity"}};
  j["temperature_degc"] = {{"gyro_block", temperature(f.gyro_temperature)},
                           {"accel_block", temperature(f.accel_temperature)},
                           {"frames", f.temperature_frames}};
  j["software"] = {{"name", "fogcal"}, {"version", f.software_version}, {"git_commit", f.git_commit}};
  j["run"] = {{"id", f.run_id}, {"started_at", f.run_started_at}, {"plan_name", f.plan_name}, {"plan_sha256", f.plan_sha256}};
  j["solution"] = {{"id", f.solution_id},
                   {"solved_at", f.solved_at},
                   {"method", f.method},
                   {"weighting", f.weighting},
                   {"noise_source", f.noise_source},
                   {"software_version", f.solution_software_version},
                   {"git_commit", f.solution_git_commit},
                   {"chi2", f.chi2},
                   {"dof", f.dof},
                   {"chi2_per_dof", f.chi2_per_dof},
                   {"covariance_scale", f.covariance_scale}};
  j["nominal_scales"] = {{"accel_counts_per_s_per_m_per_s2", per_axis_json(f.nominal.accel)},
                         {"gyro_counts_per_rad", per_axis_json(f.nominal.gyro)}};
  j["uncertainty"] = kUncertaintyNote;
  j["coefficients"] = json::array();
  for (const FileCoefficient& c : f.coefficients) {
    json e = uncertain(c.engineering);
    e["name"] = c.name;
    e["unit"] = c.unit;
    e["si"] = uncertain(c.si);
    e["si"]["unit"] = c.si_unit;
    j["coefficients"].push_back(std::move(e));
  }
  j["correlation"] = {{"parameters", f.parameter_names}, {"units", f.parameter_units}, {"sigma", f.parameter_sigma},
                      {"matrix", json_text::rows(f.correlation)}};
  j["stand"] = {{"tilt_arcmin", uncertain(f.tilt_arcmin)},
                {"tilt_direction_deg", uncertain(f.tilt_direction_deg)},
                {"north_offset_deg", uncertain(f.north_offset_deg)}};
  j["flagged_observations"] = json::array();
  for (const FlaggedObservation& o : f.flagged)
    j["flagged_observations"].push_back({{"kind", o.kind},
                                         {"index", o.index},
                                         {"up", o.up},
                                         {o.kind == "static" ? "heading_deg" : "angle_deg", o.heading_deg},
                                         {"normalised_residual", o.normalised}});
  j["flagged_accepted"] = f.flagged_accepted;
  const wire::coeff::Correction& k = f.correction;
  json equations = json::array();
  int step = 1;
  for (const Equation& e : kEquations) equations.push_back({{"step", step++}, {"symbols", e.symbols}, {"words", e.words}});
  if (f.temperature) {
    json terms = json::array();
    for (const FileTemperatureTerm& t : f.temperature->terms) {
      json e = uncertain(t.value);
      e["name"] = t.name;
      e["unit"] = t.unit;
      terms.push_back(std::move(e));
    }
    j["temperature_model"] = {{"reference_temperature_degc", f.temperature->reference_degc},
                              {"calibrated_range_degc", {{"min", f.temperature->min_degc}, {"max", f.temperature->max_degc}}},
                              {"terms", terms}};
  }
  json& correction = j["correction"] = {{"inputs", kCorrectionInputs}, {"equations", equations}};
  for_each_correction_array(
      [&](const char* key, const char*, const auto& a) {
        if constexpr (std::tuple_size_v<std::remove_cvref_t<decltype(a)>> == 9) correction[key] = rows(a);  // a matrix, row by row
        else correction[key] = a;
      },
      k);
  return j;
}

// ------------------------------------------------------------------ reading, field by field
class Reader {
 public:
  explicit Reader(const std::string& source) : source_(source) {}
  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw InputError(source_ + ": " + field + ": " + what);
  }
  const json& at(const json& j, const std::string& parent, const char* key) const {
    if (!j.is_object() || !j.contains(key)) fail(join(parent, key), "missing");
    return j.at(key);
  }
  const json& object(const json& j, const std::string& parent, const char* key) const {
    const json& v = at(j, parent, key);
    if (!v.is_object()) fail(join(parent, key), "must be an object");
    return v;
  }
  std::string string(const json& j, const std::string& parent, const char* key) const {
    const json& v = at(j, parent, key);
    if (!v.is_string()) fail(join(parent, key), "must be a string");
    return v.get<std::string>();
  }
  double number(const json& j, const std::string& parent, const char* key) const { return number_value(at(j, parent, key), join(parent, key)); }
  double number_value(const json& v, const std::string& field) const {
    if (!v.is_number()) fail(field, "must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(field, "must be finite");
    return x;
  }
  std::int64_t integer(const json& j, const std::string& parent, const char* key) const {
    const json& v = at(j, parent, key);
    if (!v.is_number_integer()) fail(join(parent, key), "must be an integer");
    return v.get<std::int64_t>();
  }
  bool boolean(const json& j, const std::string& parent, const char* key) const {
    const json& v = at(j, parent, key);
    if (!v.is_boolean()) fail(join(parent, key), "must be true or false");
    return v.get<bool>();
  }
  const json& array(const json& j, const std::string& parent, const char* key, std::size_t size) const {
    const json& v = at(j, parent, key);
    if (!v.is_array() || (size > 0 && v.size() != size))
      fail(join(parent, key), size > 0 ? "must be an array of " + std::to_string(size) : std::string("must be an array"));
    return v;
  }
  template <std::size_t N>
  std::array<double, N> numbers(const json& j, const std::string& parent, const char* key) const {
    const json& a = array(j, parent, key, N);
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i) out[i] = number_value(a[i], join(parent, key) + "[" + std::to_string(i) + "]");
    return out;
  }
  std::array<double, 9> matrix3(const json& j, const std::string& parent, const char* key) const {
    const json& a = array(j, parent, key, 3);
    std::array<double, 9> out{};
    for (std::size_t r = 0; r < 3; ++r) {
      const std::string field = join(parent, key) + "[" + std::to_string(r) + "]";
      if (!a[r].is_array() || a[r].size() != 3) fail(field, "must be an array of 3");
      for (std::size_t c = 0; c < 3; ++c) out[3 * r + c] = number_value(a[r][c], field + "[" + std::to_string(c) + "]");
    }
    return out;
  }
  UncertainValue uncertain(const json& j, const std::string& parent, const char* key) const {
    const json& v = object(j, parent, key);
    const std::string p = join(parent, key);
    return {number(v, p, "estimate"), number(v, p, "sigma"), number(v, p, "expanded_uncertainty_k2")};
  }
  static std::string join(const std::string& parent, const char* key) { return parent.empty() ? key : parent + "." + key; }

 private:
  const std::string& source_;
};

TemperatureRange read_temperature(const Reader& r, const json& j, const std::string& parent, const char* key) {
  const json& t = r.object(j, parent, key);
  const std::string p = Reader::join(parent, key);
  return {r.number(t, p, "mean"), r.number(t, p, "min"), r.number(t, p, "max")};
}

CoefficientFile from_json(const json& j, const std::string& source) {
  const Reader r(source);
  CoefficientFile f;
  if (!j.is_object()) throw InputError(source + ": not a JSON object");
  const std::int64_t schema = r.integer(j, "", "schema_version");
  if (schema > kCoefficientFileSchema)
    throw InputError(source + ": coefficient file schema_version " + std::to_string(schema) +
                     " is newer than this fogcal reads (" + std::to_string(kCoefficientFileSchema) + ")");
  if (schema < 1) r.fail("schema_version", "must be 1 or more, got " + std::to_string(schema));
  f.schema_version = static_cast<int>(schema);
  if (r.string(j, "", "file") != "fogcal coefficient file") r.fail("file", "must be \"fogcal coefficient file\"");
  f.created_utc = r.string(j, "", "created_utc");
  if (!parse_utc_seconds(f.created_utc)) r.fail("created_utc", "must be an ISO 8601 UTC time like 2024-05-01T12:00:00Z");
  const json& conv = r.object(j, "", "convention");
  if (const std::string id = r.string(conv, "convention", "id"); id != kConventionId)
    r.fail("convention.id", "'" + id + "' is not the convention this fogcal follows (" + kConventionId + ")");
  const json& probe = r.object(j, "", "probe");
  f.probe_serial = r.string(probe, "probe", "serial");
  if (f.probe_serial.empty() || f.probe_serial.size() > wire::coeff::kSerialMax ||
      f.probe_serial.find('\0') != std::string::npos)
    r.fail("probe.serial", "must have 1 to 64 bytes and no NUL");
  f.probe_firmware = r.string(probe, "probe", "firmware");
  const json& bench = r.object(j, "", "bench");
  f.bench_name = r.string(bench, "bench", "name");
  f.stand_axes = static_cast<int>(r.integer(bench, "bench", "stand_axes"));
  const json& site = r.object(j, "", "site");
  f.latitude_deg = r.number(site, "site", "latitude_deg");
  f.height_m = r.number(site, "site", "height_m");
  f.gravity_m_per_s2 = r.number(site, "site", "gravity_m_per_s2");
  const std::string gsource = r.string(site, "site", "gravity_source");
  if (gsource != "surveyed" && gsource != "WGS-84 normal gravity")
    r.fail("site.gravity_source", "must be \"surveyed\" or \"WGS-84 normal gravity\"");
  f.gravity_surveyed = gsource == "surveyed";
  const json& temp = r.object(j, "", "temperature_degc");
  f.gyro_temperature = read_temperature(r, temp, "temperature_degc", "gyro_block");
  f.accel_temperature = read_temperature(r, temp, "temperature_degc", "accel_block");
  f.temperature_frames = static_cast<std::uint64_t>(r.integer(temp, "temperature_degc", "frames"));
  const json& sw = r.object(j, "", "software");
  f.software_version = r.string(sw, "software", "version");
  f.git_commit = r.string(sw, "software", "git_commit");
  const json& run = r.object(j, "", "run");
  f.run_id = r.integer(run, "run", "id");
  f.run_started_at = r.string(run, "run", "started_at");
  f.plan_name = r.string(run, "run", "plan_name");
  f.plan_sha256 = r.string(run, "run", "plan_sha256");
  const json& sol = r.object(j, "", "solution");
  f.solution_id = r.integer(sol, "solution", "id");
  f.solved_at = r.string(sol, "solution", "solved_at");
  f.method = r.string(sol, "solution", "method");
  f.weighting = r.string(sol, "solution", "weighting");
  f.noise_source = r.string(sol, "solution", "noise_source");
  f.solution_software_version = r.string(sol, "solution", "software_version");
  f.solution_git_commit = r.string(sol, "solution", "git_commit");
  f.chi2 = r.number(sol, "solution", "chi2");
  f.dof = static_cast<int>(r.integer(sol, "solution", "dof"));
  f.chi2_per_dof = r.number(sol, "solution", "chi2_per_dof");
  f.covariance_scale = r.number(sol, "solution", "covariance_scale");
  const json& nominal = r.object(j, "", "nominal_scales");
  // One number (the three probe axes alike) or [x, y, z]; each positive.
  const auto per_axis = [&](const char* key) {
    const json& v = r.at(nominal, "nominal_scales", key);
    const std::string field = std::string("nominal_scales.") + key;
    Eigen::Vector3d out;
    if (v.is_array()) {
      if (v.size() != 3) r.fail(field, "must be a number or an array of 3 numbers (x, y, z)");
      for (std::size_t a = 0; a < 3; ++a) out[static_cast<Eigen::Index>(a)] = r.number_value(v[a], field);
    } else {
      out.setConstant(r.number_value(v, field));
    }
    if (!(out.minCoeff() > 0.0)) r.fail(field, "must be positive");
    return out;
  };
  f.nominal.accel = per_axis("accel_counts_per_s_per_m_per_s2");
  f.nominal.gyro = per_axis("gyro_counts_per_rad");

  const auto expected = model::engineering_values(model::CoefficientSet::ideal(f.nominal));
  const json& coefficients = r.array(j, "", "coefficients", expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const std::string p = "coefficients[" + std::to_string(i) + "]";
    const json& c = coefficients[i];
    FileCoefficient fc;
    fc.name = r.string(c, p, "name");
    fc.unit = r.string(c, p, "unit");
    if (fc.name != expected[i].name || fc.unit != expected[i].unit)
      r.fail(p, "is " + fc.name + " [" + fc.unit + "], expected " + expected[i].name + " [" + expected[i].unit + "]");
    fc.engineering = {r.number(c, p, "estimate"), r.number(c, p, "sigma"), r.number(c, p, "expanded_uncertainty_k2")};
    fc.si = r.uncertain(c, p, "si");
    fc.si_unit = r.string(r.object(c, p, "si"), p + ".si", "unit");
    f.coefficients.push_back(std::move(fc));
  }
  const json& corr = r.object(j, "", "correlation");
  const json& names = r.array(corr, "correlation", "parameters", 0);
  const std::size_t n = names.size();
  if (n < expected.size()) r.fail("correlation.parameters", "must list at least the 33 coefficients");
  const json& units_j = r.array(corr, "correlation", "units", n);
  const json& sigma_j = r.array(corr, "correlation", "sigma", n);
  const json& matrix = r.array(corr, "correlation", "matrix", n);
  f.correlation.resize(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    if (!names[i].is_string() || !units_j[i].is_string())
      r.fail("correlation", "parameters and units must be strings");
    f.parameter_names.push_back(names[i].get<std::string>());
    f.parameter_units.push_back(units_j[i].get<std::string>());
    f.parameter_sigma.push_back(r.number_value(sigma_j[i], "correlation.sigma[" + std::to_string(i) + "]"));
    const std::string row = "correlation.matrix[" + std::to_string(i) + "]";
    if (!matrix[i].is_array() || matrix[i].size() != n) r.fail(row, "must be an array of " + std::to_string(n));
    for (std::size_t c = 0; c < n; ++c)
      f.correlation(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(c)) =
          r.number_value(matrix[i][c], row + "[" + std::to_string(c) + "]");
  }
  const json& stand = r.object(j, "", "stand");
  f.tilt_arcmin = r.uncertain(stand, "stand", "tilt_arcmin");
  f.tilt_direction_deg = r.uncertain(stand, "stand", "tilt_direction_deg");
  f.north_offset_deg = r.uncertain(stand, "stand", "north_offset_deg");
  const json& flagged = r.array(j, "", "flagged_observations", 0);
  for (std::size_t i = 0; i < flagged.size(); ++i) {
    const std::string p = "flagged_observations[" + std::to_string(i) + "]";
    FlaggedObservation o;
    o.kind = r.string(flagged[i], p, "kind");
    if (o.kind != "static" && o.kind != "turn") r.fail(p + ".kind", "must be \"static\" or \"turn\"");
    o.index = static_cast<std::size_t>(r.integer(flagged[i], p, "index"));
    o.up = r.string(flagged[i], p, "up");
    o.heading_deg = r.number(flagged[i], p, o.kind == "static" ? "heading_deg" : "angle_deg");
    o.normalised = r.number(flagged[i], p, "normalised_residual");
    f.flagged.push_back(std::move(o));
  }
  f.flagged_accepted = r.boolean(j, "", "flagged_accepted");
  if (!f.flagged.empty() && !f.flagged_accepted)
    r.fail("flagged_accepted", "is false, but the file lists flagged observations");
  const json& k = r.object(j, "", "correction");
  wire::coeff::Correction& c = f.correction;
  for_each_correction_array(
      [&](const char* key, const char*, auto& a) {
        if constexpr (std::tuple_size_v<std::remove_cvref_t<decltype(a)>> == 9) a = r.matrix3(k, "correction", key);
        else a = r.numbers<3>(k, "correction", key);
      },
      c);
  // The correction must follow from the coefficients (to rounding: another build may invert the
  // matrices in another order).
  if (j.contains("temperature_model")) {
    const json& t = r.object(j, "", "temperature_model");
    FileTemperatureModel m;
    m.reference_degc = r.number(t, "temperature_model", "reference_temperature_degc");
    const json& range = r.object(t, "temperature_model", "calibrated_range_degc");
    m.min_degc = r.number(range, "temperature_model.calibrated_range_degc", "min");
    m.max_degc = r.number(range, "temperature_model.calibrated_range_degc", "max");
    if (!(m.min_degc <= m.max_degc)) r.fail("temperature_model.calibrated_range_degc", "min is above max");
    const json& terms = r.array(t, "temperature_model", "terms", 0);
    for (std::size_t i = 0; i < terms.size(); ++i) {
      const std::string p = "temperature_model.terms[" + std::to_string(i) + "]";
      FileTemperatureTerm term{r.string(terms[i], p, "name"), r.string(terms[i], p, "unit"),
                               {r.number(terms[i], p, "estimate"), r.number(terms[i], p, "sigma"),
                                r.number(terms[i], p, "expanded_uncertainty_k2")}};
      const std::optional<model::TemperatureTermName> named = model::parse_temperature_term_name(term.name);
      if (!named) r.fail(p + ".name", "'" + term.name + "' is not COEFFICIENT.tc1, .tc2 or .tc3 of a coefficient");
      const std::string unit = model::temperature_term_unit(named->coefficient, named->power);
      if (term.unit != unit) r.fail(p + ".unit", "is " + term.unit + ", expected " + unit);
      for (const FileTemperatureTerm& other : m.terms)
        if (other.name == term.name) r.fail(p + ".name", term.name + " is given twice");
      m.terms.push_back(std::move(term));
    }
    try {
      c.temperature = temperature_correction_of(f.coefficient_set(), m.model(), m.min_degc, m.max_degc);
    } catch (const std::invalid_argument& e) {
      r.fail("temperature_model", e.what());
    }
    f.temperature = std::move(m);
  }
  const wire::coeff::Correction derived = correction_of(f.coefficient_set());
  for_each_correction_array(
      [&](const char* key, const char*, const auto& got, const auto& want) {
        double scale = 0.0;
        for (double w : want) scale = std::max(scale, std::abs(w));
        for (std::size_t i = 0; i < got.size(); ++i)
          if (std::abs(got[i] - want[i]) > 1e-12 * scale)
            r.fail(std::string("correction.") + key,
                   "does not follow from the coefficients (element " + std::to_string(i) + ")");
      },
      c, derived);
  return f;
}

json parse_json_text(std::string_view text, const std::string& source) {
  try {
    return json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {
    // Found by fuzz/coefficient_file_fuzz.cpp: a number past the double range is not a
    // parse_error but an out_of_range (406). nlohmann's message:
    // "[json.exception.parse_error.101] parse error at line 3, column 5: ...".
    std::string what = e.what();
    if (const auto at = what.find("] "); at != std::string::npos) what = what.substr(at + 2);
    throw InputError(source + ": not valid JSON: " + what);
  }
}

std::string now_utc_seconds() {
  return format_utc_seconds(std::chrono::duration_cast<std::chrono::seconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count());
}

std::string up_name(const calib::ObservationDiagnostic& d) { return model::to_string(d.up); }

}  // namespace

// ------------------------------------------------------------------ public

model::CoefficientSet CoefficientFile::coefficient_set() const {
  std::vector<model::EngineeringValue> ev;
  for (const FileCoefficient& c : coefficients) ev.push_back({c.name, c.unit, c.engineering.estimate});
  return model::from_engineering_values(ev, nominal);
}

Eigen::MatrixXd CoefficientFile::covariance() const {
  const Eigen::VectorXd s = Eigen::Map<const Eigen::VectorXd>(parameter_sigma.data(), static_cast<Eigen::Index>(parameter_sigma.size()));
  return s.asDiagonal() * correlation * s.asDiagonal();
}

wire::coeff::Correction correction_of(const model::CoefficientSet& c) {
  wire::coeff::Correction k;
  const Eigen::Matrix3d a = c.accel.scale_matrix().inverse();
  const Eigen::Matrix3d g = c.gyro.axes.inverse();
  for (int i = 0; i < 3; ++i) {
    k.accel_bias[i] = c.accel.bias[i];
    k.gyro_scale[i] = c.gyro.scale[i];
    k.gyro_bias[i] = c.gyro.bias[i];
    for (int j = 0; j < 3; ++j) {
      k.accel_matrix[3 * i + j] = a(i, j);
      k.gyro_g_sensitivity[3 * i + j] = c.gyro.g_sensitivity(i, j);
      k.gyro_axis_matrix[3 * i + j] = g(i, j);
    }
  }
  return k;
}

model::TemperatureModel FileTemperatureModel::model() const {
  model::TemperatureModel m;
  m.reference_temperature = reference_degc;
  for (const FileTemperatureTerm& t : terms) {
    const std::optional<model::TemperatureTermName> named = model::parse_temperature_term_name(t.name);
    if (!named) throw std::invalid_argument("temperature model: '" + t.name + "' is not COEFFICIENT.tc1, .tc2 or .tc3 of a coefficient");
    const auto power = static_cast<std::size_t>(named->power);
    auto it = std::find_if(m.terms.begin(), m.terms.end(), [&](const auto& x) { return x.coefficient == named->coefficient; });
    if (it == m.terms.end()) it = m.terms.insert(m.terms.end(), {named->coefficient, {}});
    if (it->slopes.size() < power) it->slopes.resize(power, 0.0);
    it->slopes[power - 1] = t.value.estimate;
  }
  return m;
}

wire::coeff::TemperatureCorrection temperature_correction_of(const model::CoefficientSet& c,
                                                             const model::TemperatureModel& m, double min_degc,
                                                             double max_degc) {
  namespace b = model::coefficient_blocks;
  using namespace units;
  model::validate(m);
  wire::coeff::TemperatureCorrection t;
  t.reference_temperature = m.reference_temperature;
  t.min_temperature = min_degc;
  t.max_temperature = max_degc;
  for (const model::TemperatureTerm& term : m.terms) {
    // Per engineering unit of the term, what one unit is in the section's terms, for axis j.
    const model::ParameterBlock* block = nullptr;
    for (const model::ParameterBlock* candidate : {&b::kAccelBias, &b::kAccelScaleError, &b::kGyroBias, &b::kGyroScaleError})
      if (term.coefficient >= candidate->offset && term.coefficient < candidate->end()) block = candidate;
    if (block == nullptr)
      throw std::invalid_argument("coefficient file: the image carries temperature polynomials of accelerometer and gyro "
                                  "bias and scale error only, not of " + model::coefficient_name(term.coefficient));
    const int j = term.coefficient - block->offset;
    const auto ju = static_cast<std::size_t>(j);
    std::array<double, 9>* out = nullptr;
    double unit = 0.0;
    if (block == &b::kAccelBias) {  // k0 = b·1 µg·Ka: counts/s per µg at T0's scale
      out = &t.accel_bias;
      unit = kMicroG * c.accel.scale[j];
    } else if (block == &b::kAccelScaleError) {  // Ka = nominal·(1 + e·1 ppm): relative to Ka(T0)
      out = &t.accel_scale;
      unit = kPpm * c.nominal.accel[j] / c.accel.scale[j];
    } else if (block == &b::kGyroBias) {
      out = &t.gyro_bias;
      unit = kDegPerHour;
    } else {
      out = &t.gyro_scale;
      unit = kPpm * c.nominal.gyro[j] / c.gyro.scale[j];
    }
    for (int k = 0; k < term.degree(); ++k) (*out)[3 * ju + static_cast<std::size_t>(k)] = term.slopes[static_cast<std::size_t>(k)] * unit;
  }
  return t;
}

CoefficientFile make_coefficient_file(const CoefficientFileSources& src) {
  const RunHeader& h = src.run;
  const SavedSolution& sol = src.solution;
  const calib::FullFitResult& fit = sol.fit;
  const std::string where = "run " + std::to_string(h.id);
  CoefficientFile f;
  for (const calib::ObservationDiagnostic& d : fit.diagnostics)
    if (d.reacquire) {
      const bool point = d.kind == calib::ObservationDiagnostic::Kind::StaticPoint;
      f.flagged.push_back({point ? "static" : "turn", d.index, up_name(d), d.heading / kDeg, d.normalised});
    }
  if (!f.flagged.empty() && !src.accept_flagged) {
    std::ostringstream s;
    s.precision(2);
    s << std::fixed;
    for (std::size_t i = 0; i < f.flagged.size(); ++i) {
      const FlaggedObservation& o = f.flagged[i];
      s << (i ? ", " : "") << (o.kind == "static" ? "static point " : "turn ") << o.index << " (" << o.up << " up, "
        << o.heading_deg << " deg) at " << o.normalised << " sigma";
    }
    throw InputError(where + ": the fit (solution " + std::to_string(sol.id) + ") flags " + s.str() +
                     " beyond 4 sigma: re-acquire, or export with --accept-flagged");
  }
  f.flagged_accepted = !f.flagged.empty();
  f.created_utc = src.created_utc.empty() ? now_utc_seconds() : src.created_utc;
  if (!parse_utc_seconds(f.created_utc)) throw InputError("created time '" + f.created_utc + "' is not like 2024-05-01T12:00:00Z");
  f.probe_serial = h.probe_serial;
  f.probe_firmware = h.probe_firmware;
  try {
    f.bench_name = parse_bench(h.bench_text, where + "'s bench file").name;
  } catch (const InputError& e) {
    throw InputError(std::string("cannot name the bench: ") + e.what());
  }
  f.stand_axes = h.stand_axes;
  f.latitude_deg = h.site.latitude / kDeg;
  f.height_m = h.site.height;
  f.gravity_m_per_s2 = h.site.gravity();
  f.gravity_surveyed = h.site.surveyed_gravity.has_value();
  f.gyro_temperature = src.temperatures.gyro;
  f.accel_temperature = src.temperatures.accel;
  f.temperature_frames = src.temperatures.frames;
  f.software_version = software_version();
  f.git_commit = git_commit();
  f.run_id = h.id;
  f.run_started_at = h.started_at;
  f.plan_name = h.plan_name;
  f.plan_sha256 = h.plan_hash;
  f.solution_id = sol.id;
  f.solved_at = sol.solved_at;
  f.method = sol.method;
  f.weighting = sol.weighting();
  f.noise_source = sol.noise_source;
  f.solution_software_version = sol.software_version;
  f.solution_git_commit = sol.git_commit;
  f.chi2 = fit.chi2;
  f.dof = fit.dof;
  f.chi2_per_dof = fit.chi2_per_dof;
  f.covariance_scale = fit.covariance_scale;
  f.nominal = fit.coefficients.nominal;
  for (const calib::EstimatedValue& v : fit.values) {
    const SiConversion si = si_conversion(v.name, v.unit, f.nominal);
    f.coefficients.push_back({v.name, v.unit, {v.value, v.sigma, v.expanded}, si.unit,
                              {si.offset + si.factor * v.value, si.factor * v.sigma, si.factor * v.expanded}});
  }
  f.parameter_names = fit.parameter_names;
  f.parameter_units = fit.parameter_units;
  const Eigen::VectorXd sd = fit.parameter_covariance.diagonal().cwiseSqrt();
  f.parameter_sigma.assign(sd.data(), sd.data() + sd.size());
  f.correlation = sd.cwiseInverse().asDiagonal() * fit.parameter_covariance * sd.cwiseInverse().asDiagonal();
  f.correlation.diagonal().setOnes();  // exactly, not to rounding
  const calib::StandEstimate& st = fit.stand;
  f.tilt_arcmin = {st.tilt / kArcmin, st.tilt_sigma / kArcmin, 2.0 * st.tilt_sigma / kArcmin};
  f.tilt_direction_deg = {st.tilt_direction / kDeg, st.tilt_direction_sigma / kDeg, 2.0 * st.tilt_direction_sigma / kDeg};
  f.north_offset_deg = {st.north_offset / kDeg, st.north_offset_sigma / kDeg, 2.0 * st.north_offset_sigma / kDeg};
  f.correction = correction_of(fit.coefficients);
  if (fit.temperature_model) {
    // The calibrated range: that of the observations the joint fit was given (their mean
    // temperatures, the gyro block's channel); a solution without it, the gyro block's over the
    // run's frames (which include the soaks' ramps, where nothing was calibrated).
    FileTemperatureModel m;
    m.reference_degc = fit.temperature_model->reference_temperature;
    m.min_degc = sol.over_temperature ? sol.over_temperature->min_temperature : src.temperatures.gyro.min;
    m.max_degc = sol.over_temperature ? sol.over_temperature->max_temperature : src.temperatures.gyro.max;
    for (const calib::EstimatedValue& v : fit.temperature_values)
      m.terms.push_back({v.name, v.unit, {v.value, v.sigma, v.expanded}});
    try {
      f.correction.temperature = temperature_correction_of(fit.coefficients, *fit.temperature_model, m.min_degc, m.max_degc);
    } catch (const std::invalid_argument& e) {
      throw InputError(where + ": " + e.what());
    }
    f.temperature = std::move(m);
  }
  if (!f.correlation.allFinite()) throw InputError(where + ": the solution's covariance is not finite");
  return f;
}

std::string coefficient_file_json(CoefficientFile& file) {
  json j = to_json(file);
  file.content_sha256 = sha256_hex(json_text::canonical(j));
  j["content_sha256"] = file.content_sha256;
  return json_text::pretty(j);
}

std::string canonical_coefficient_json(std::string_view text, const std::string& source) {
  json j = parse_json_text(text, source);
  if (!j.is_object()) throw InputError(source + ": not a JSON object");
  j.erase("content_sha256");
  return json_text::canonical(j);
}

CoefficientFile parse_coefficient_file(std::string_view text, const std::string& source) {
  json j = parse_json_text(text, source);
  if (!j.is_object()) throw InputError(source + ": not a JSON object (a coefficient file is one)");
  if (!j.contains("content_sha256") || !j["content_sha256"].is_string())
    throw InputError(source + ": content_sha256: missing");
  const std::string stated = j["content_sha256"].get<std::string>();
  j.erase("content_sha256");
  const std::string computed = sha256_hex(json_text::canonical(j));
  if (stated != computed)
    throw InputError(source + ": content_sha256 mismatch: the file states " + stated.substr(0, 16) +
                     "…, its content hashes to " + computed.substr(0, 16) + "… (the file was changed)");
  CoefficientFile f = from_json(j, source);
  f.content_sha256 = computed;
  return f;
}

wire::coeff::Image image_of(const CoefficientFile& f) {
  wire::coeff::Image img;
  img.flags = f.flagged_accepted ? wire::coeff::flags::kFlaggedAccepted : 0;
  img.probe_serial = f.probe_serial;
  if (!parse_sha256_hex(f.content_sha256, img.source_sha256))
    throw std::logic_error("coefficient file: content_sha256 '" + f.content_sha256 + "' is not 64 hex digits");
  img.run_id = f.run_id;
  const auto created = parse_utc_seconds(f.created_utc);
  if (!created) throw std::logic_error("coefficient file: created_utc '" + f.created_utc + "' is not a UTC time");
  img.created_unix_s = *created;
  img.correction = f.correction;
  return img;
}

std::vector<std::uint8_t> encode_image(const CoefficientFile& f) { return wire::coeff::encode(image_of(f)); }

LoadedCoefficientFile load_coefficient_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the coefficient file");
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path + ": cannot read the coefficient file");
  LoadedCoefficientFile out;
  out.path = path;
  if (wire::coeff::has_magic(bytes)) {
    try {
      out.image = wire::coeff::decode(bytes);
    } catch (const wire::coeff::ImageError& e) {
      throw InputError(path + ": " + e.what());
    }
    out.image_bytes = std::move(bytes);
    return out;
  }
  const auto first = std::find_if(bytes.begin(), bytes.end(), [](std::uint8_t c) { return !std::isspace(c); });
  if (first == bytes.end() || *first != '{')
    throw InputError(path + ": neither a coefficient image (\"FGCI\" magic) nor a JSON coefficient file");
  out.is_json = true;
  out.json = parse_coefficient_file(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), path);
  out.image = image_of(*out.json);
  out.image_bytes = wire::coeff::encode(out.image);
  return out;
}

std::optional<std::int64_t> parse_utc_seconds(std::string_view s) {
  // Exactly YYYY-MM-DDTHH:MM:SSZ.
  if (s.size() != 20 || s[4] != '-' || s[7] != '-' || s[10] != 'T' || s[13] != ':' || s[16] != ':' || s[19] != 'Z')
    return std::nullopt;
  auto digits = [&](std::size_t at, std::size_t n) -> int {
    int v = 0;
    for (std::size_t i = at; i < at + n; ++i) {
      if (s[i] < '0' || s[i] > '9') return -1;
      v = v * 10 + (s[i] - '0');
    }
    return v;
  };
  const int y = digits(0, 4), mo = digits(5, 2), d = digits(8, 2), h = digits(11, 2), mi = digits(14, 2), se = digits(17, 2);
  if (y < 1970 || mo < 1 || mo > 12 || d < 1 || d > 31 || h < 0 || h > 23 || mi < 0 || mi > 59 || se < 0 || se > 60)
    return std::nullopt;
  std::tm tm{};
  tm.tm_year = y - 1900;
  tm.tm_mon = mo - 1;
  tm.tm_mday = d;
  tm.tm_hour = h;
  tm.tm_min = mi;
  tm.tm_sec = se;
  const std::time_t t = ::timegm(&tm);
  if (format_utc_seconds(t) != s) return std::nullopt;  // 31 April and the like
  return static_cast<std::int64_t>(t);
}

std::string format_utc_seconds(std::int64_t seconds) {
  const std::time_t t = static_cast<std::time_t>(seconds);
  std::tm tm{};
  ::gmtime_r(&t, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec);
  return buf;
}

}  // namespace fogcal::bench
