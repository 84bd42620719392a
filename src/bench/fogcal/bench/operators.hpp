#pragma once
// The two operators of `fogcal run --operator console|auto` (docs/sequencer.md).

#include <atomic>
#include <chrono>
#include <iosfwd>
#include <memory>
#include <string>

#include "fogcal/bench/sequencer.hpp"

namespace fogcal::bench {

/// A person at a terminal: prompts on `out`, reads the answer from `in` (Enter = done / retry,
/// "q" = stop). End of input counts as "q".
class ConsoleOperator : public Operator {
 public:
  /// With `in_fd` (the descriptor behind `in`) and `cancel`, a question is given up (as a "q")
  /// as soon as `cancel` is set, e.g. by a SIGINT handler, instead of waiting for a line.
  ConsoleOperator(std::istream& in, std::ostream& out, int in_fd = -1, const std::atomic<bool>* cancel = nullptr)
      : in_(in), out_(out), in_fd_(in_fd), cancel_(cancel) {}
  bool request_flip(model::UpAxis up, const std::string& instructions) override;
  bool request_recovery(const std::string& problem) override;

 private:
  bool ask(const std::string& prompt);
  std::istream& in_;
  std::ostream& out_;
  int in_fd_;
  const std::atomic<bool>* cancel_;
};

/// A script for tests and demos against fogcal-sim: flips the fixture through the simulator's
/// control port ("flip +X", docs/turntable-modbus.md) after `flip_time` (a person takes a moment;
/// the bench must not mistake frames from before the flip for the new position), and agrees to
/// `max_recoveries` recoveries (waiting `backoff` before each), then stops the run.
class SimulatorOperator : public Operator {
 public:
  /// `control` is "HOST:PORT" (or "tcp://HOST:PORT") of fogcal-sim's control port; may be empty
  /// on a 3-axis stand (no flips). Throws InputError for a malformed address (parse_link_uri).
  SimulatorOperator(std::string control, int max_recoveries, std::chrono::milliseconds backoff,
                    std::chrono::milliseconds flip_time = std::chrono::milliseconds(0));
  ~SimulatorOperator() override;
  bool request_flip(model::UpAxis up, const std::string& instructions) override;
  bool request_recovery(const std::string& problem) override;

 private:
  std::string command(const std::string& line);
  std::string host_;
  int port_ = 0;
  int fd_ = -1;
  int recoveries_left_;
  std::chrono::milliseconds backoff_;
  std::chrono::milliseconds flip_time_;
};

}  // namespace fogcal::bench
