#pragma once
// Plan files (TOML), docs/plan-format.md.

#include <stdexcept>
#include <string>
#include <string_view>

#include "fogcal/calib/plan.hpp"

namespace fogcal::bench {

/// A bad input file: the message is one line naming the file, line and field. Control
/// characters in it, which can only have come from the input (a newline inside a quoted value, a
/// carriage return), are shown escaped (\n, \r, \xHH), so it stays one line whatever the file held.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(one_line(message)) {}

  static std::string one_line(std::string_view text) {
    static constexpr char kHex[] = "0123456789abcdef";
    std::string out;
    out.reserve(text.size());
    for (const char c : text) {
      const auto u = static_cast<unsigned char>(c);
      if (c == '\n') {
        out += "\\n";
      } else if (c == '\r') {
        out += "\\r";
      } else if ((u < 0x20 && c != '\t') || u == 0x7F) {
        out += "\\x";
        out += kHex[u >> 4];
        out += kHex[u & 0xF];
      } else {
        out += c;
      }
    }
    return out;
  }
};

/// Reads and checks a plan. Throws InputError.
calib::Plan load_plan(const std::string& path);
calib::Plan parse_plan(const std::string& text, const std::string& source_name);

}  // namespace fogcal::bench
