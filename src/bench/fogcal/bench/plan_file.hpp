#pragma once
// Plan files (TOML), docs/plan-format.md.

#include <stdexcept>
#include <string>

#include "fogcal/calib/plan.hpp"

namespace fogcal::bench {

/// A bad input file: the message is one line naming the file, line and field.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Reads and checks a plan. Throws InputError.
calib::Plan load_plan(const std::string& path);
calib::Plan parse_plan(const std::string& text, const std::string& source_name);

}  // namespace fogcal::bench
