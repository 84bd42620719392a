#pragma once
// The error of every bad input (a file, a URI, an option's value): the message is one line that
// names the source and what is wrong; `fogcal` prints it and exits 2 (docs/errors.md).

#include <stdexcept>

namespace fogcal::bench {

class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace fogcal::bench
