#pragma once
// The run store: one SQLite file per bench (or per campaign) holding every run, its steps and
// every raw frame acquired, committed before the sequencer advances (docs/run-store.md).
// WAL mode, synchronous=FULL: a crash loses at most the frames not yet handed to append_frames.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "fogcal/calib/full_fit.hpp"
#include "fogcal/calib/observations.hpp"
#include "fogcal/calib/temperature_fit.hpp"
#include "fogcal/model/probe_type.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

/// Any store failure; the message is one line naming the file and what is wrong.
/// Steps are numbered from 1 in messages, as `fogcal run` numbers them; the API's indices are 0-based.
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A run's status as stored. `Running` is also what a run killed while running still says: the
/// store cannot tell the two apart, the run's lock can (bench::RunSession, `fogcal runs`).
enum class RunStatus { Running, Held, Aborted, Complete };
/// "running", "held", "aborted", "complete": the on-disk form (docs/run-store.md).
const char* to_string(RunStatus status);
std::optional<RunStatus> parse_run_status(std::string_view text);

struct RunHeader {
  std::int64_t id = 0;               // assigned by begin_run
  RunStatus status = RunStatus::Running;
  std::string started_at;            // ISO 8601 UTC, set by begin_run when empty
  std::string software_version;
  std::string probe_serial;
  std::string probe_firmware;
  std::string plan_name;
  std::string plan_text;             // the plan file as read
  std::string plan_hash;             // SHA-256 of plan_text, hex
  std::string bench_text;            // the bench file as read
  std::string turntable;             // Turntable::describe()
  std::string probe_link;            // ProbeLink::describe()
  model::Site site;
  model::ProbeType probe_type;       // [probe.type]: the frames are stored in its probe frame
  double sample_rate = 0.0;          // Hz, the probe's output rate during the run
  std::size_t step_count = 0;        // steps in the plan
  int stand_axes = 3;                // 3: full stand; 1: table, the fixture flipped by hand
};

/// A completed step: its summary (what the solver uses) and the acquisition's health.
struct StepRecord {
  std::size_t index = 0;             // plan step index, 0-based
  int attempt = 0;                   // which attempt's frames the summary came from
  std::variant<calib::StaticPoint, calib::RateTurn> summary;
  /// A plan's record step (a static record for the noise analysis): the summary is its static
  /// point (means, spreads), kept for the record but not an observation for the solvers.
  bool noise_record = false;
  /// A verification station (docs/verification.md): the plan's stand angles. The summary is its
  /// static point (means, spreads, encoder angles), kept but not an observation for the solvers.
  std::optional<calib::StandAngles> station;
  std::uint64_t first_sequence = 0;  // probe sequence numbers of the summarised frames
  std::uint64_t last_sequence = 0;
  std::uint64_t crc_errors = 0;      // during this attempt
  std::uint64_t frames_missing = 0;  // sequence gaps during this attempt
  std::string completed_at;          // ISO 8601 UTC, set by complete_step when empty
};

/// A full-fit solution of a run, kept so that export and report read what solve computed
/// (docs/run-store.md §solutions). A run may have several (each `fogcal solve` adds one); the
/// latest is the one that counts.
/// What a fit over temperature (calib::fit_over_temperature) found beside its joint fit: the
/// calibrated range, the degree chosen for each dependent coefficient and the per-temperature
/// full fits (the diagnostic, docs/model.md §Temperature model).
struct SavedTemperatureFit {
  double min_temperature = 0.0, max_temperature = 0.0;  // °C, over every observation
  std::vector<calib::DegreeChoice> degrees;
  std::vector<calib::SetPointFit> set_points;
  int fits = 0;  // joint fits run to choose the degrees
};

struct SavedSolution {
  std::int64_t id = 0;              // assigned by save_solution
  std::int64_t run = 0;
  std::string solved_at;            // ISO 8601 UTC, set by save_solution when empty
  std::string software_version;     // the fogcal that solved it
  std::string git_commit;
  std::string method = "full";      // the only method kept (the closed form has no uncertainties)
  std::string noise_source;         // where the weighting noise model came from; empty: sample spreads
  calib::FullFitResult fit;         // weighting: fit.noise_model_weights
  /// A fit over temperature: `fit` is its joint fit (fit.temperature_model holds the polynomials),
  /// this the rest of calib::TemperatureFitResult.
  std::optional<SavedTemperatureFit> over_temperature;
  /// "noise model" or "sample spread", as `fogcal solve --json` says.
  std::string weighting() const { return fit.noise_model_weights ? "noise model" : "sample spread"; }
};

/// One `fogcal upload` of a coefficient file to a probe, whatever came of it.
struct UploadRecord {
  std::int64_t id = 0;                  // assigned by record_upload
  std::optional<std::int64_t> run;      // the run the file was made from, when it is in this store
  std::string at;                       // ISO 8601 UTC, set by record_upload when empty
  std::string file;                     // the path given to fogcal upload
  std::string source_sha256;            // content_sha256 of the JSON master (also in the image)
  std::string image_sha256;             // SHA-256 of the image bytes written
  std::uint32_t image_crc32 = 0;        // the CRC-32 committed
  std::uint64_t image_bytes = 0;
  std::string probe_uri;
  std::string probe_serial;             // as the probe identified itself ("" if it never did)
  std::string result;                   // "ok", "refused" (by fogcal or the probe) or "failed"
  std::string detail;                   // one line
};

/// A `fogcal verify` of a coefficient file at a run's stations (docs/verification.md), its whole
/// result kept as the JSON the command prints.
struct VerificationRecord {
  std::int64_t id = 0;                          // assigned by save_verification
  std::int64_t run = 0;                         // the run whose stations were verified
  std::optional<std::int64_t> calibration_run;  // the run the file was made from, when this store holds it
  std::string verified_at;                      // ISO 8601 UTC, set by save_verification when empty
  std::string software_version, git_commit;
  std::string coefficient_file;                 // the path given to fogcal verify
  std::string coefficients_sha256;              // the file's content_sha256
  std::string coefficients_json;                // the file's text as read (the certificate's table)
  std::size_t stations = 0;
  bool specification = false;                   // the paper's specification met at every station
  bool target = false;                          // our target met
  std::string result;                           // the JSON of `fogcal verify --json`
};

/// Frames read back in order, a chunk at a time (memory does not grow with the record).
class FrameReader {
 public:
  virtual ~FrameReader() = default;
  /// Up to out.size() frames into `out`; 0 at the end.
  virtual std::size_t read(std::span<wire::probe::DataFrame> out) = 0;
  /// The same frames' sequences and one gyro axis's counts (0 x, 1 y, 2 z) alone, up to the
  /// smaller span's size; 0 at the end. A reader of `columns` chunks (docs/run-store.md) inflates
  /// those two columns only. A reader is read with read() or with read_gyro(), not both.
  virtual std::size_t read_gyro(std::size_t axis, std::span<std::uint32_t> sequence, std::span<std::int32_t> counts);
  /// The next frames' counts of the gyro axis alone, from where read_gyro stopped (the same axis),
  /// up to counts.size(); 0 at the end. A reader of `columns` chunks inflates that one column of
  /// the chunks still to come. read_gyro is not called after it.
  virtual std::size_t read_gyro_counts(std::size_t axis, std::span<std::int32_t> counts);
  /// Threads read_gyro may use to inflate chunks (1 unless set; the counts are the same).
  virtual void set_threads(int threads) { (void)threads; }
};

class RunStore {
 public:
  /// Opens or creates the store. Throws StoreError naming `path` (not a fogcal store, newer
  /// schema, unwritable, locked).
  static std::unique_ptr<RunStore> open(const std::string& path);
  /// Opens a store that must already exist (the offline commands): a missing or empty file is
  /// refused with StoreError instead of being created.
  static std::unique_ptr<RunStore> open_existing(const std::string& path);
  virtual ~RunStore() = default;

  virtual const std::string& path() const = 0;

  virtual std::int64_t begin_run(RunHeader header) = 0;
  virtual std::vector<RunHeader> runs() const = 0;
  virtual RunHeader run(std::int64_t id) const = 0;          // throws StoreError if none
  virtual std::optional<std::int64_t> latest_run() const = 0;
  virtual void set_status(std::int64_t run, RunStatus status) = 0;

  /// Raw frames of one attempt at a step, in arrival order, committed on return. Every frame
  /// acquired goes here, also those of attempts that are later re-acquired.
  virtual void append_frames(std::int64_t run, std::size_t step, int attempt,
                             std::span<const wire::probe::DataFrame> frames) = 0;
  /// Streams the raw frames of (run, step, attempt) in order; attempt −1: the completed attempt.
  virtual void for_each_frame(std::int64_t run, std::size_t step, int attempt,
                              const std::function<void(const wire::probe::DataFrame&)>& visit) const = 0;
  /// The same frames, pulled: attempt −1 is the completed attempt. Throws StoreError.
  virtual std::unique_ptr<FrameReader> read_frames(std::int64_t run, std::size_t step, int attempt) const = 0;
  /// The number of attempts started at a step (the next attempt's number).
  virtual int attempts(std::int64_t run, std::size_t step) const = 0;

  /// Commits a step's summary atomically. A step is completed at most once: a second call for
  /// the same (run, index) throws StoreError.
  virtual void complete_step(std::int64_t run, const StepRecord& record) = 0;
  virtual std::vector<StepRecord> steps(std::int64_t run) const = 0;  // completed, by index
  /// The first plan step with no completed record (step_count when the run is complete).
  virtual std::size_t first_incomplete_step(std::int64_t run) const = 0;

  /// One line per sequencer transition or operator message, with its time.
  virtual void log_event(std::int64_t run, const std::string& text) = 0;

  /// The completed steps as the solvers' input.
  virtual calib::Observations observations(std::int64_t run) const = 0;

  /// Keeps a full-fit solution of a run (one transaction); returns its id. Throws StoreError
  /// for an unknown run or a method other than "full".
  virtual std::int64_t save_solution(const SavedSolution& solution) = 0;
  /// The latest solution saved for `run`, nullopt when none.
  virtual std::optional<SavedSolution> latest_solution(std::int64_t run) const = 0;
  /// The solution with this id (a coefficient file names the one it was made from), nullopt
  /// when the store has none such.
  virtual std::optional<SavedSolution> solution(std::int64_t id) const;

  /// Records an upload (one transaction); returns its id.
  virtual std::int64_t record_upload(const UploadRecord& upload) = 0;
  /// All uploads in the order recorded.
  virtual std::vector<UploadRecord> uploads() const = 0;

  /// The probe's attitude frames received during an attempt at a step (docs/probe-protocol.md
  /// §Attitude frame), committed on return. A store without them (the in-process test double)
  /// throws StoreError.
  virtual void append_attitude_frames(std::int64_t run, std::size_t step, int attempt,
                                      std::span<const wire::probe::AttitudeFrame> frames);
  /// In arrival order; attempt −1: the completed attempt. None from a store that keeps none.
  virtual std::vector<wire::probe::AttitudeFrame> attitude_frames(std::int64_t run, std::size_t step, int attempt) const;

  /// Keeps a verification (one transaction); returns its id. Throws StoreError for an unknown run.
  virtual std::int64_t save_verification(const VerificationRecord& verification);
  /// All verifications in the order kept.
  virtual std::vector<VerificationRecord> verifications() const;
};

namespace detail {
/// The `steps` table's CREATE statement as schema versions 1 and 2 wrote it (version 3 rebuilt
/// the table): for tests that make an older store to migrate.
std::string_view steps_table_v1();
}  // namespace detail

}  // namespace fogcal::bench
