#pragma once
// The link to the probe: serial (termios) or TCP (a serial-to-Ethernet converter), one interface.
// Frames are decoded by wire::probe::StreamDecoder (docs/probe-protocol.md).

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "fogcal/bench/device_error.hpp"
#include "fogcal/bench/input_error.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

class ProbeLinkError : public DeviceError {
 public:
  enum class Kind { Timeout, ConnectionLost, Refused, Protocol };
  ProbeLinkError(Kind kind, const std::string& what, std::optional<wire::probe::Result> result = {})
      : DeviceError(what), kind_(kind), result_(result) {}
  Kind kind() const { return kind_; }
  /// Refused: the probe's Ack result.
  std::optional<wire::probe::Result> result() const { return result_; }

 private:
  Kind kind_;
  std::optional<wire::probe::Result> result_;
};

class ProbeLink {
 public:
  virtual ~ProbeLink() = default;

  /// "tcp://127.0.0.1:4001" or "serial:///dev/pts/6?baud=115200", for messages and the header.
  virtual std::string describe() const = 0;
  /// Opens (or reopens) the link. Throws ProbeLinkError.
  virtual void open() = 0;
  virtual void close() = 0;

  /// Commands, each confirmed by the probe's reply within `timeout`. Throw ProbeLinkError
  /// (Refused carries the probe's Result).
  virtual wire::probe::Identity identify(std::chrono::milliseconds timeout) = 0;
  virtual void set_rate(std::uint16_t rate_hz, std::chrono::milliseconds timeout) = 0;
  virtual void start_stream(std::chrono::milliseconds timeout) = 0;
  virtual void stop_stream(std::chrono::milliseconds timeout) = 0;

  /// The next well-formed data frame, or nullopt if none came within `timeout` (a stall).
  /// Throws ProbeLinkError::ConnectionLost when the link drops.
  virtual std::optional<wire::probe::DataFrame> next_frame(std::chrono::milliseconds timeout) = 0;

  /// The probe's attitude frames (docs/probe-protocol.md §Attitude frame) the link has read since
  /// the last call, in the order received. They are not data frames: the link keeps them aside
  /// while it reads data frames and command replies (the latest 4096; older ones are counted as
  /// dropped). A link without them (the in-process test doubles) has none.
  virtual std::vector<wire::probe::AttitudeFrame> take_attitude_frames() { return {}; }

  /// Counters since open(): CRC errors, malformed packets, sequence gaps, missing frames.
  virtual wire::probe::DecoderStats stats() const = 0;

  /// The coefficient-file commands (docs/probe-protocol.md §The coefficient file), each confirmed
  /// by its reply within `timeout`; they throw ProbeLinkError like the commands above (Refused
  /// with the probe's result: BadCrc for a commit whose CRC does not match what was written,
  /// BadValue for a file the probe will not run). A link without them (the in-process test
  /// doubles) throws Refused with result Unsupported. Whole-file transfers:
  /// fogcal/bench/coefficient_transfer.hpp.
  virtual void coeff_write(std::uint32_t offset, std::span<const std::uint8_t> data, std::chrono::milliseconds timeout);
  virtual void coeff_commit(std::uint32_t length, std::uint32_t crc32, std::chrono::milliseconds timeout);
  /// Up to `count` (1–251) bytes of the stored file from `offset`; fewer at its end.
  virtual wire::probe::CoeffData coeff_read(std::uint32_t offset, std::uint8_t count, std::chrono::milliseconds timeout);
};

/// `tcp://HOST:PORT` or `serial:///dev/ttyX?baud=115200&parity=N&data=8&stop=1`
/// (bench::parse_link_uri; `rtu://` is the stand's). Throws InputError naming the URI and the field.
std::unique_ptr<ProbeLink> make_probe_link(const std::string& uri);

}  // namespace fogcal::bench
