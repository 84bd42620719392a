#pragma once
// A record step's frames in a run store as one channel's counts (a CountStream): for the Allan
// deviation of a noise record (fogcal allan, the certificate of fogcal report).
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
/// messages.
class StoreRecordStream final : public CountStream {
 public:
  StoreRecordStream(std::unique_ptr<FrameReader> reader, std::size_t channel, std::uint32_t first,
                    std::size_t samples, std::string name)
      : reader_(std::move(reader)), channel_(channel), first_(first), left_(samples), name_(std::move(name)) {}
  std::size_t next(std::span<std::int64_t> out) override {
    std::size_t n = 0;
    while (n < out.size() && left_ > 0) {
      if (at_ == have_) {
        have_ = reader_->read(buffer_);
        at_ = 0;
        if (have_ == 0) throw InputError(name_ + ": the store holds fewer frames than the record's summary");
      }
      const wire::probe::DataFrame& f = buffer_[at_++];
      if (!started_) {
        if (f.sequence != first_) continue;  // the move and settling before the record
        started_ = true;
      }
      out[n++] = f.gyro[channel_];
      --left_;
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
  std::array<wire::probe::DataFrame, 1024> buffer_{};
  std::size_t at_ = 0, have_ = 0;
  bool started_ = false;
};

}  // namespace fogcal::bench
