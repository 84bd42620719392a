#pragma once
// Runs the fogcal binary (FOGCAL_BINARY) from a test: its exit code and what it printed on stdout
// (append " 2>&1" to the arguments for stderr too).
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace fogcal::test {

struct CliResult {
  int exit_code = -1;
  std::string out;
};

inline CliResult run_fogcal(const std::string& args) {
  const std::string cmd = std::string(FOGCAL_BINARY) + " " + args;
  CliResult r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace fogcal::test
