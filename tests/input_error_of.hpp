#pragma once
// The message of the InputError a bad input raises (a file, a URI, an option's value), for the
// tests that check it word for word: one line naming the source and what is wrong
// (docs/errors.md).
#include <gtest/gtest.h>

#include <string>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::test {

/// What `parse` throws as bench::InputError, checked to be one line. If it throws nothing, a test
/// failure naming `input` (what was parsed) and "".
template <class F>
std::string input_error_of(F&& parse, const std::string& input = "") {
  try {
    parse();
  } catch (const bench::InputError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    return m;
  }
  ADD_FAILURE() << "accepted, no InputError: " << input;
  return {};
}

}  // namespace fogcal::test
