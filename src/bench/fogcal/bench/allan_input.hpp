#pragma once
// Static records for the Allan analysis: one channel of a text/CSV file (docs/allan-input.md), a
// run store's record step, or any stream of integer counts, turned into phase in one pass with
// bounded memory (spilled to an unnamed temporary file when long).

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fogcal/calib/allan.hpp"

namespace fogcal::bench {

/// A record's phase as the deviations read it (a calib::PhaseSource) and where it is kept.
class PhaseStore : public calib::PhaseSource {
 public:
  /// True if the values went to the temporary file (else they are all in memory).
  virtual bool spilled() const = 0;
};

/// Doubles appended once, then read at random: in memory up to `memory_values`, else in an
/// unnamed temporary file in $TMPDIR (or /tmp), deleted when closed. After finish() a spilled
/// store is also mapped read-only: data() is the whole record without a copy, and the pages a
/// reader release()s leave the process's resident memory (they stay in the page cache), so a
/// reader that releases what it has passed keeps its memory bounded. Memory O(memory_values).
/// With `background_writes` the file is written by a thread of its own while appends go on.
class SpillStore final : public PhaseStore {
 public:
  explicit SpillStore(std::int64_t memory_values = std::int64_t{1} << 21, bool background_writes = false);
  ~SpillStore() override;
  SpillStore(const SpillStore&) = delete;
  SpillStore& operator=(const SpillStore&) = delete;
  void append(double v) {
    if (buffer_.size() == buffer_.capacity()) make_room();
    buffer_.push_back(v);
    ++size_;
  }
  void append(std::span<const double> values);
  void finish();  // flush and map; no appends after
  std::int64_t size() const override { return size_; }
  const double* data() const override { return fd_ < 0 ? buffer_.data() : mapped_; }
  void read(std::int64_t first, std::span<double> out) const override;
  void release(std::int64_t first, std::int64_t count) const override;
  bool spilled() const override { return fd_ >= 0; }

 private:
  void make_room();
  void write_all(const std::vector<double>& values);
  void start_writer();     // the background writer's thread, from the first spill on
  void wait_for_writer();  // everything handed over is written (rethrows a write's error)
  void stop_writer();      // the background writer's thread ended
  std::int64_t limit_;
  std::int64_t size_ = 0;
  std::vector<double> buffer_;  // all values, or the pending ones when spilled
  int fd_ = -1;
  const double* mapped_ = nullptr;  // the file, after finish() (nullptr if it could not be mapped)
  struct Writer;                    // the background writer, when there is one
  std::unique_ptr<Writer> writer_;
};

/// The exact integer phase of counts (|x| < 2^53), appended once, then read at random through
/// read() (data() is nullptr). Stored compactly (docs/allan.md §Memory): in blocks of kBlock
/// values, each with an exact 64-bit checkpoint (its first value), an integer slope t and the
/// residual steps x_{k+1} − x_k − t at the narrowest width that holds them all (1, 2 or 4 bytes;
/// else the values themselves, 8 bytes). read() decodes a window by an integer prefix sum from the
/// checkpoint: the same doubles, bit for bit, as a SpillStore of the same values. Up to
/// 8·memory_values bytes of blocks stay in memory, the rest goes to an unnamed temporary file in
/// $TMPDIR (or /tmp), read back with pread (nothing mapped): memory O(memory_values + N/kBlock).
class CountPhaseStore final : public PhaseStore {
 public:
  static constexpr std::int64_t kBlock = 4096;
  explicit CountPhaseStore(std::int64_t memory_values = std::int64_t{1} << 21);
  ~CountPhaseStore() override;
  CountPhaseStore(const CountPhaseStore&) = delete;
  CountPhaseStore& operator=(const CountPhaseStore&) = delete;
  /// x must be within ±2^53 (else std::range_error).
  void append(std::int64_t x) {
    pending_[static_cast<std::size_t>(size_ % kBlock)] = x;
    if (++size_ % kBlock == 0) encode_block(kBlock);
  }
  void append(std::span<const std::int64_t> values);
  void finish();  // the last block stored; no appends after
  std::int64_t size() const override { return size_; }
  void read(std::int64_t first, std::span<double> out) const override;
  bool spilled() const override { return fd_ >= 0; }
  /// Bytes a value of block b takes (1, 2, 4 or 8), and the blocks' bytes in all.
  int width(std::int64_t block) const { return blocks_[static_cast<std::size_t>(block)].width; }
  std::int64_t stored_bytes() const { return stored_; }

 private:
  struct Block {
    std::int64_t first = 0, slope = 0;  // x at the block's start; t
    std::int64_t at = 0;                // where its bytes begin
    int width = 8;
  };
  void encode_block(std::int64_t n);
  void flush_bytes();
  std::int64_t limit_;                  // bytes kept in memory before the file is used
  std::int64_t size_ = 0, stored_ = 0;  // values; bytes of blocks (memory and file)
  std::vector<std::int64_t> pending_;   // the block being filled
  std::vector<Block> blocks_;
  std::vector<std::uint8_t> bytes_;     // all blocks' bytes, or those not yet written when spilled
  int fd_ = -1;
};

enum class AllanInputKind { rate, counts };

struct AllanInputOptions {
  AllanInputKind kind = AllanInputKind::rate;
  double sample_period = 1.0;  // s
  double scale = 1.0;          // rate: rad/s per input unit; counts: rad per count
  std::string channel;         // column name (header) or empty for a one-column or one-line file
  std::int64_t memory_values = std::int64_t{1} << 21;
  int threads = 1;             // parsing threads for a long one-value-per-line file (the phase is the same)
};

struct AllanInput {
  std::unique_ptr<PhaseStore> phase;  // counts (exact integers, a CountPhaseStore) or rad
  double phase_scale = 1.0;           // rad per phase unit
  std::int64_t samples = 0;
  std::string column;                 // the column's name, "1" (one column) or "line 1" (one line)
};

/// A number at p inside a line that ends before e, as a record's lines are read: what
/// std::from_chars reads, the same double bit for bit, with an exact fast path for common decimals
/// (≤ 19 digits making an integer ≤ 2^53, times 10^k with |k| ≤ 22). [p, e) must end in a byte that
/// cannot continue a number (the line's '\n'): the fast path reads up to that byte without checking
/// e, and eight digits at a time where eight bytes remain before e. Returns the end of the number,
/// or nullptr if there is none.
const char* read_decimal_in_line(const char* p, const char* e, double& v);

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

/// Builds the phase of a count stream exactly in one pass: the 64-bit cumulative sum less an
/// integer trend t·i (t the rounded mean of the first counts; docs/allan.md §Precision).
/// `options.memory_values` bounds the memory; `options.scale` is rad per count. Throws
/// InputError naming the stream.
AllanInput allan_input_from_counts(CountStream& stream, const AllanInputOptions& options);

}  // namespace fogcal::bench
