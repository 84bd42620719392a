#pragma once
// What every fuzz target shares (docs/reliability.md §Fuzzing and sanitizers): a property check
// that aborts with a one-line reason, so that libFuzzer keeps the input as a crash.

#include <cstdio>
#include <cstdlib>
#include <string>

namespace fogcal::fuzz {

[[noreturn]] inline void violated(const char* file, int line, const std::string& what) {
  std::fprintf(stderr, "%s:%d: fuzz property violated: %s\n", file, line, what.c_str());
  std::abort();
}

}  // namespace fogcal::fuzz

/// Checks a property of the code under test; on failure prints the expression (and an optional
/// detail) and aborts.
#define FUZZ_CHECK(cond, ...)                                                                    \
  do {                                                                                           \
    if (!(cond))                                                                                 \
      ::fogcal::fuzz::violated(__FILE__, __LINE__,                                               \
                               std::string(#cond) __VA_OPT__(+": " + std::string(__VA_ARGS__))); \
  } while (0)
