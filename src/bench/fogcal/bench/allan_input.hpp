#pragma once
// Static records for the Allan analysis: one column of a text/CSV file (docs/allan-input.md),
// turned into phase with bounded memory (spilled to an unnamed temporary file when long).

#include <cstdint>
#include <cstdio>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fogcal/calib/allan.hpp"

namespace fogcal::bench {

/// Doubles appended once, then read at random: in memory up to `memory_values`, else in an
/// unnamed temporary file (deleted when closed). Memory O(memory_values).
class SpillStore final : public calib::PhaseSource {
 public:
  explicit SpillStore(std::int64_t memory_values = std::int64_t{1} << 21);
  ~SpillStore() override;
  SpillStore(const SpillStore&) = delete;
  SpillStore& operator=(const SpillStore&) = delete;
  void append(double v);
  void finish();  // flush; no appends after
  std::int64_t size() const override { return size_; }
  const double* data() const override { return file_ ? nullptr : memory_.data(); }
  void read(std::int64_t first, std::span<double> out) const override;
  bool spilled() const { return file_ != nullptr; }

 private:
  void flush();
  std::int64_t limit_;
  std::int64_t size_ = 0;
  std::vector<double> memory_;  // all values, or the pending ones when spilled
  std::FILE* file_ = nullptr;
};

enum class AllanInputKind { rate, counts };

struct AllanInputOptions {
  AllanInputKind kind = AllanInputKind::rate;
  double sample_period = 1.0;  // s
  double scale = 1.0;          // rate: rad/s per input unit; counts: rad per count
  std::string channel;         // column name (header) or empty for a one-column file
  std::int64_t memory_values = std::int64_t{1} << 21;
};

struct AllanInput {
  std::unique_ptr<SpillStore> phase;  // counts (exact integers) or rad
  double phase_scale = 1.0;           // rad per phase unit
  std::int64_t samples = 0;
  std::string column;                 // name, or "1"
};

/// Reads and checks a record. Throws InputError ("FILE:LINE: what is wrong").
AllanInput load_allan_input(const std::string& path, const AllanInputOptions& options);

/// A static record as a stream of one channel's integer counts per frame, in frame order: the
/// hook for run-store input (`fogcal allan STORE.db`, a record step's frames) and any other
/// frame source. Memory stays bounded: the counts are summed as they arrive.
class CountStream {
 public:
  virtual ~CountStream() = default;
  /// The next counts into out; returns how many were written, 0 at the end of the record.
  virtual std::size_t next(std::span<std::int64_t> out) = 0;
  /// Names the record in messages ("run.db: record 'noise' gz").
  virtual std::string name() const = 0;
};

/// Builds the phase of a count stream exactly: the 64-bit cumulative sum, its integer trend
/// round(mean)·i removed (docs/allan.md §Precision). `options.memory_values` bounds the memory;
/// `options.scale` is rad per count. Throws InputError naming the stream.
AllanInput allan_input_from_counts(CountStream& stream, const AllanInputOptions& options);

}  // namespace fogcal::bench
