#pragma once
// The link to the probe: serial (termios) or TCP (a serial-to-Ethernet converter), one interface.
// Frames are decoded by wire::probe::StreamDecoder (docs/probe-protocol.md).

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

class ProbeLinkError : public std::runtime_error {
 public:
  enum class Kind { Timeout, ConnectionLost, Refused, Protocol };
  ProbeLinkError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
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

  /// Counters since open(): CRC errors, malformed packets, sequence gaps, missing frames.
  virtual wire::probe::DecoderStats stats() const = 0;
};

/// `tcp://HOST:PORT` or `serial:///dev/ttyX?baud=115200&parity=N&data=8&stop=1`
/// (bench::parse_link_uri; `rtu://` is the stand's). Throws InputError naming the URI and the field.
std::unique_ptr<ProbeLink> make_probe_link(const std::string& uri);

}  // namespace fogcal::bench
