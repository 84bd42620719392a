#pragma once
// The coefficient file (docs/coefficient-file.md): the JSON master file that leaves the bench
// with the probe, and the firmware image generated from it (fogcal/wire/coefficient_image.hpp).
//
// The JSON carries everything needed to use and to trust the calibration: who and what (probe,
// bench, site, software, run, plan hash), the correction the probe applies (in words, symbols
// and numbers), every coefficient in engineering and SI units with 1σ and U(k = 2), the
// correlation of all fitted parameters, χ²/ν, the stand's tilt and north offset, the flagged
// observations; and a content_sha256 over its canonical form that every reader checks.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fogcal/bench/run_store.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/wire/coefficient_image.hpp"

namespace fogcal::bench {

inline constexpr int kCoefficientFileSchema = 1;
/// The convention the file's frames, axes, signs and units follow: docs/conventions.md.
inline constexpr const char* kConventionId = "fogcal-conventions-1";

/// A value with its 1σ standard uncertainty and its k = 2 expanded uncertainty.
struct UncertainValue {
  double estimate = 0.0;
  double sigma = 0.0;
  double expanded = 0.0;  // U = 2σ
};

/// One coefficient, in engineering units (model::engineering_values) and in SI.
struct FileCoefficient {
  std::string name;        // e.g. "gyro.x.bias"
  std::string unit;        // engineering unit, e.g. "deg_per_h"
  UncertainValue engineering;
  std::string si_unit;     // e.g. "rad_per_s"
  UncertainValue si;
};

/// A probe temperature (one block) over the calibration's frames, °C.
struct TemperatureRange {
  double mean = 0.0, min = 0.0, max = 0.0;
};

/// An observation the fit flagged beyond the re-acquisition threshold (4σ).
struct FlaggedObservation {
  std::string kind;        // "static" or "turn"
  std::size_t index = 0;   // among the run's static points / turns, 0-based
  std::string up;          // "+X" ... "-Z"
  double heading_deg = 0.0;  // static: the plan's heading; turn: the angle turned
  double normalised = 0.0;   // σ
};

/// The temperature model of a calibration over temperature (docs/coefficient-file.md
/// §temperature_model): the polynomial terms with their uncertainties, the reference temperature
/// and the calibrated range.
struct FileTemperatureTerm {
  std::string name;  // "accel.x.bias.tc1" (model::temperature_term_name)
  std::string unit;  // "ug_per_degC"
  UncertainValue value;
};
struct FileTemperatureModel {
  double reference_degc = 25.0;
  double min_degc = 0.0, max_degc = 0.0;  // the calibrated range
  std::vector<FileTemperatureTerm> terms;
  /// The polynomials (terms not listed are 0).
  model::TemperatureModel model() const;
};

struct CoefficientFile {
  int schema_version = kCoefficientFileSchema;
  std::string created_utc;           // ISO 8601 UTC, whole seconds: "2024-05-01T12:00:00Z"
  std::string probe_serial, probe_firmware;
  std::string bench_name;
  int stand_axes = 3;
  double latitude_deg = 0.0, height_m = 0.0;
  double gravity_m_per_s2 = 0.0;     // the g the fit used
  bool gravity_surveyed = false;     // else WGS-84 normal gravity at latitude and height
  TemperatureRange gyro_temperature, accel_temperature;
  std::uint64_t temperature_frames = 0;
  std::string software_version, git_commit;  // the fogcal that wrote the file
  std::int64_t run_id = 0;
  std::string run_started_at, plan_name, plan_sha256;
  std::int64_t solution_id = 0;
  std::string solved_at, method = "full", weighting, noise_source, solution_software_version, solution_git_commit;
  double chi2 = 0.0, chi2_per_dof = 0.0, covariance_scale = 1.0;
  int dof = 0;
  model::NominalScales nominal;
  std::vector<FileCoefficient> coefficients;  // 33, in model::engineering_values order
  /// Every fitted parameter (the 33, then the stand's north offset and tilt components, and the
  /// bias drift if fitted): names, units, 1σ and the correlation matrix.
  std::vector<std::string> parameter_names, parameter_units;
  std::vector<double> parameter_sigma;
  Eigen::MatrixXd correlation;
  UncertainValue tilt_arcmin, tilt_direction_deg, north_offset_deg;
  std::vector<FlaggedObservation> flagged;
  bool flagged_accepted = false;
  /// With a calibration over temperature: the coefficients above are those at its reference
  /// temperature, and correction.temperature is computed from it.
  std::optional<FileTemperatureModel> temperature;
  wire::coeff::Correction correction;
  std::string content_sha256;  // lower-case hex; set by coefficient_file_json, checked by parse

  /// The coefficients as a model::CoefficientSet (from the engineering values).
  model::CoefficientSet coefficient_set() const;
  /// The covariance of the parameters, diag(σ) · correlation · diag(σ), in parameter_units.
  Eigen::MatrixXd covariance() const;
};

/// What the probe applies, computed from the coefficients: k0, A = (diag(Ka)·Ua)⁻¹, Kg, d0, Dg,
/// G = Ug⁻¹ (docs/coefficient-file.md §Correction).
wire::coeff::Correction correction_of(const model::CoefficientSet& c);

/// The correction's six arrays in the file's order, each with its key in the file's `correction`
/// object and its label as `fogcal inspect` prints it (docs/coefficient-file.md §Correction):
/// calls `f(key, label, c.array...)` for each, over one or more corrections side by side.
template <class F, class... C>
void for_each_correction_array(F&& f, C&... c) {
  f("accel_bias_counts_per_s", "k0 accel bias [counts/s]", c.accel_bias...);
  f("accel_matrix_m_per_s2_per_count_per_s", "A accel matrix [m/s^2 per count/s]", c.accel_matrix...);
  f("gyro_scale_counts_per_rad", "Kg gyro scale [counts/rad]", c.gyro_scale...);
  f("gyro_bias_rad_per_s", "d0 gyro bias [rad/s]", c.gyro_bias...);
  f("gyro_g_sensitivity_rad_per_s_per_m_per_s2", "Dg gyro g-sensitivity [rad/s per m/s^2]", c.gyro_g_sensitivity...);
  f("gyro_axis_matrix", "G gyro axis matrix [1]", c.gyro_axis_matrix...);
}

/// The temperature section of the image (wire::coeff::TemperatureCorrection) for coefficients
/// `at_reference` (those at the model's reference temperature) and `model`, calibrated over
/// [min_degc, max_degc]: the polynomials of accelerometer bias and scale error and gyro bias and
/// scale error in the probe's own terms (docs/coefficient-file.md §Temperature section). Throws
/// std::invalid_argument when the model has a polynomial on another coefficient (the image cannot
/// carry it) or is not valid.
wire::coeff::TemperatureCorrection temperature_correction_of(const model::CoefficientSet& at_reference,
                                                             const model::TemperatureModel& model, double min_degc,
                                                             double max_degc);

/// Mean, min and max of the gyro- and accelerometer-block temperatures over the frames of every
/// completed step's summarised attempt (read from a store by bench::calibration_temperatures,
/// fogcal/bench/calibration_temperatures.hpp). Frames: how many.
struct CalibrationTemperatures {
  TemperatureRange gyro, accel;
  std::uint64_t frames = 0;
};

/// Everything export needs to build the file.
struct CoefficientFileSources {
  RunHeader run;
  SavedSolution solution;
  CalibrationTemperatures temperatures;
  std::string created_utc;       // when empty: now
  bool accept_flagged = false;   // the operator accepts observations flagged beyond 4σ
};
/// Builds the file. Throws InputError when the run's fit flagged observations and
/// `accept_flagged` is false (naming them), or when the run's bench file does not read.
CoefficientFile make_coefficient_file(const CoefficientFileSources& sources);

/// The JSON text (indented, numbers to 17 significant digits) with its content_sha256, which
/// it also stores in `file`.
std::string coefficient_file_json(CoefficientFile& file);
/// Reads and verifies a JSON coefficient file: JSON syntax, schema_version, content_sha256 over
/// the canonical form, every field. Throws InputError "SOURCE: what" (one line).
CoefficientFile parse_coefficient_file(std::string_view text, const std::string& source);
/// The canonical form of a JSON coefficient file's text (its content_sha256 removed), the bytes
/// content_sha256 is computed over. Throws InputError for text that is not a JSON object.
std::string canonical_coefficient_json(std::string_view text, const std::string& source);

/// The firmware image of a file (wire::coeff::encode of its correction and identity).
wire::coeff::Image image_of(const CoefficientFile& file);
std::vector<std::uint8_t> encode_image(const CoefficientFile& file);

/// A coefficient file as given to inspect or upload: JSON (verified, with the image generated from
/// it) or an image (verified). Throws InputError "PATH: what".
struct LoadedCoefficientFile {
  std::string path;
  bool is_json = false;
  std::optional<CoefficientFile> json;  // when is_json
  wire::coeff::Image image;
  std::vector<std::uint8_t> image_bytes;
};
LoadedCoefficientFile load_coefficient_file(const std::string& path);

/// "2024-05-01T12:00:00Z" → seconds since 1970 UTC; nullopt when not that form.
std::optional<std::int64_t> parse_utc_seconds(std::string_view iso);
/// Seconds since 1970 → "2024-05-01T12:00:00Z".
std::string format_utc_seconds(std::int64_t seconds);

}  // namespace fogcal::bench
