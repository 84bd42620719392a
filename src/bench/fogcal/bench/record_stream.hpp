#pragma once
// A record step's frames in a run store as one channel's counts (a CountStream): for the Allan
// deviation of a noise record (fogcal allan, the certificate of fogcal report).
#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/bench/input_error.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

/// One gyro channel of a completed record step, frame by frame from the store (`reader`, the
/// step's attempt): the frames from sequence `first` on, `samples` of them. `name` names it in
/// messages; `threads` inflate the store's chunks (FrameReader::set_threads).
class StoreRecordStream final : public CountStream {
 public:
  StoreRecordStream(std::unique_ptr<FrameReader> reader, std::size_t channel, std::uint32_t first,
                    std::size_t samples, std::string name, int threads = 1)
      : reader_(std::move(reader)), channel_(channel), first_(first), left_(samples), name_(std::move(name)) {
    reader_->set_threads(threads);
  }
  std::size_t next(std::span<std::int64_t> out) override {
    std::size_t n = 0;
    while (n < out.size() && left_ > 0) {
      if (at_ == have_) {
        // The sequences only until the record's first frame is found; then the counts alone
        // (a `columns` chunk's sequence column is not inflated).
        have_ = started_ ? reader_->read_gyro_counts(channel_, counts_) : reader_->read_gyro(channel_, sequence_, counts_);
        at_ = 0;
        if (have_ == 0) throw InputError(name_ + ": the store holds fewer frames than the record's summary");
      }
      if (!started_) {  // the move and settling before the record
        while (at_ < have_ && sequence_[at_] != first_) ++at_;
        if (at_ == have_) continue;
        started_ = true;
      }
      const std::size_t k = std::min({out.size() - n, left_, have_ - at_});
      for (std::size_t i = 0; i < k; ++i) out[n + i] = counts_[at_ + i];
      n += k;
      at_ += k;
      left_ -= k;
    }
    return n;
  }
  std::string name() const override { return name_; }

 private:
  std::unique_ptr<FrameReader> reader_;
  std::size_t channel_;
  std::uint32_t first_;
  std::size_t left_;
  std::string name_;
  std::array<std::uint32_t, 4096> sequence_{};  // one chunk's worth (docs/run-store.md)
  std::array<std::int32_t, 4096> counts_{};
  std::size_t at_ = 0, have_ = 0;
  bool started_ = false;
};

}  // namespace fogcal::bench
