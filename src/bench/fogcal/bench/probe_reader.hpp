#pragma once
// Reads the probe's frames as they arrive and stamps each with the host time it was received
// (docs/sequencer.md §Time). Threaded, the probe is read on a thread of its own, so nothing the
// sequencer waits for (a stand reply timing out, a slow RS-485 line, the operator) ever stops the
// probe being read; the frames queue, in order, until the sequencer takes them. Inline (for
// in-process test doubles whose world advances as frames are read), the link is read on the
// caller's thread in next().

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "fogcal/bench/probe_link.hpp"
#include "fogcal/model/probe_type.hpp"

namespace fogcal::bench {

/// Seconds on the host's monotonic clock (any origin); the stamps of frames and stand replies.
using HostClock = std::function<double()>;
/// std::chrono::steady_clock in seconds.
HostClock steady_host_clock();

struct ReceivedFrame {
  wire::probe::DataFrame frame;      // in the probe frame (bench::to_probe_frame)
  double received = 0.0;             // host time it was read off the link, s
  wire::probe::DecoderStats stats;   // the link's counters right after it (CRC errors before it…)
  /// The probe's attitude frames read since the data frame before this one (so they came before
  /// it: an attitude frame follows the data frame that ends its window).
  std::vector<wire::probe::AttitudeFrame> attitude;
};

class ProbeReader {
 public:
  /// `stall_timeout`: no frame for this long is a stall (a ProbeLinkError::Timeout, in order).
  /// Every frame is handed on in the probe frame of `type` (bench::to_probe_frame).
  ProbeReader(ProbeLink& link, HostClock clock, std::chrono::milliseconds stall_timeout, bool threaded,
              model::ProbeType type = {});
  ~ProbeReader();
  ProbeReader(const ProbeReader&) = delete;
  ProbeReader& operator=(const ProbeReader&) = delete;

  /// Starts reading (after the probe was told to stream).
  void start();
  /// Stops reading and returns once the link is no longer touched (before any command is sent on
  /// it). Frames already read stay queued for next(), and so does an error that ended reading.
  void stop();
  /// After stop(): the frames read and not yet taken, in order; forgets an error that ended
  /// reading (the caller is recovering from something anyway).
  std::deque<ReceivedFrame> drain();
  /// After stop(): attitude frames read after the last data frame (none came after them).
  std::vector<wire::probe::AttitudeFrame> drain_attitude();

  /// The next frame in the order received. Waits up to `wait` for one (threaded; inline it reads
  /// until a frame comes or the stall timeout) and returns nullopt if none came. Once the frames
  /// read before it are taken, throws the error that ended reading (stall, hang-up). Threaded and
  /// stopped with nothing queued, throws ProbeLinkError::ConnectionLost (nothing will come).
  std::optional<ReceivedFrame> next(std::chrono::milliseconds wait);
  /// Frames read and not yet taken.
  std::size_t queued() const;

 private:
  void loop();

  ProbeLink& link_;
  HostClock clock_;
  std::chrono::milliseconds stall_timeout_;
  bool threaded_;
  model::ProbeType type_;
  mutable std::mutex mutex_;
  std::condition_variable arrived_;
  std::deque<ReceivedFrame> queue_;
  std::vector<wire::probe::AttitudeFrame> attitude_;  // read, waiting for the next data frame
  std::exception_ptr error_;  // what ended reading, after the queued frames
  bool stop_ = false;
  bool running_ = false;
  std::thread thread_;
};

}  // namespace fogcal::bench
