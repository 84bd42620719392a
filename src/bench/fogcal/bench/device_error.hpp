#pragma once
// What a bench device's driver throws when the device or its link fails: the stand's
// TurntableError, the probe's ProbeLinkError, the chamber's ChamberError, each with its own kind
// of failure. Whoever handles any of them alike (the sequencer holds the run and asks the
// operator) catches this.

#include <stdexcept>

namespace fogcal::bench {

class DeviceError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace fogcal::bench
