#pragma once
// Verification of a coefficient file at the stations of a run (docs/verification.md): each
// station's summary and frames read from the run store, the attitude computed from the raw counts
// with the file's coefficients (calib::check_station), the probe's own attitude frames compared
// with the same computation over the probe's window, the verdicts, and the result as JSON (what
// `fogcal verify --json` prints and the run store keeps).

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/verification.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

/// The calibration's knowledge in a coefficient file: its 33 coefficients, the stand's north
/// offset and tilt (north and east components, from `stand`), and the joint covariance of all 36
/// (`correlation`). Throws InputError naming `source` when the file's parameters are not the
/// fit's first 36 in its units.
calib::CalibrationKnowledge knowledge_of(const CoefficientFile& file, const std::string& source);
/// The same at the probe's block temperature `temperature_degc` (°C): with the file's temperature
/// model, each coefficient v(T) = v(T0) + Σ a_k (T − T0)^k and the covariance of the 36 propagated
/// through that linear map from the covariance of every parameter (the terms' included); a file
/// without one: knowledge_of. Throws InputError when a term of the model is not among the file's
/// parameters.
calib::CalibrationKnowledge knowledge_at(const CoefficientFile& file, const std::string& source, double temperature_degc);

/// The probe's own attitude at a station: its attitude frame whose window lies in the dwell (the
/// longest), judged like fogcal's with the uncertainty of its window, and fogcal's computation
/// over the same frames.
struct ProbeAttitudeCheck {
  wire::probe::AttitudeFrame frame;
  calib::StationCheck check;
  calib::ToolAngles fogcal;          // fogcal over the probe's window, unrounded
  double largest_difference = 0.0;   // max over the four angles of |probe − fogcal|, rad
  bool agrees = false;               // within the wire's rounding (kAgreement)
};
/// The wire's rounding of an angle is half its 1 µdeg resolution; the two computations (the
/// probe's per-frame correction averaged, fogcal's averaged counts corrected once) differ by
/// floating-point rounding, far below 1e-3 µdeg (docs/verification.md §The probe's own attitude).
inline constexpr double kAgreementMicroDegrees = 0.5 + 1e-3;

struct StationResult {
  std::size_t step = 0;              // plan step index
  calib::StandAngles set;            // the plan's stand angles
  calib::StaticPoint point;          // the dwell's summary (means, spreads, encoders)
  /// With a file's temperature model: the coefficients were taken at the dwell's mean block
  /// temperature (point.temperature); `extrapolated` when it is outside the calibrated range.
  bool temperature_model = false;
  bool extrapolated = false;
  double encoder_resolution = 0.0;   // rad
  calib::StationCheck check;         // fogcal, over the whole dwell
  std::optional<ProbeAttitudeCheck> probe;
  std::string probe_note;            // why there is no probe attitude to compare, when none
};

struct VerificationResult {
  std::int64_t run = 0;
  std::string probe_serial, bench_name;
  std::string coefficient_file, coefficients_sha256;
  std::int64_t calibration_run = 0;   // the file's run.id
  std::string noise_source;           // where the stations' own noise came from
  double encoder_resolution = 0.0;    // rad per count; 0: the stand does not say
  std::vector<StationResult> stations;
  calib::Verdicts verdicts;           // fogcal's attitude over the dwells
  std::optional<calib::Verdicts> probe_verdicts;  // the probe's own, where it streamed them
  std::size_t probe_compared = 0;     // stations with a probe attitude frame compared
  bool probe_agrees = true;           // every compared frame within the rounding
  double probe_largest_difference = 0.0;  // rad
};

struct VerificationInputs {
  const RunStore* store = nullptr;
  std::int64_t run = 0;
  const CoefficientFile* file = nullptr;
  std::string file_path;
  /// The probe's noise model (the bench file's [probe.noise]); without one, each station's
  /// sample spreads (white noise only) give its noise.
  std::optional<calib::ProbeNoiseModel> noise;
  std::string noise_source;
  double encoder_resolution = 0.0;    // rad per encoder count; 0: not known
};

/// Every completed station step of the run. Throws InputError when the run has no stations or the
/// file is for another probe than the run's.
VerificationResult verify_stations(const VerificationInputs& in);

/// The result as the JSON of docs/verification.md §Result (indented).
std::string verification_json(const VerificationResult& result);

}  // namespace fogcal::bench
