#pragma once
// The error of every bad input (a file, a URI, an option's value): the message is one line that
// names the source and what is wrong; `fogcal` prints it and exits 2 (docs/errors.md).

#include <stdexcept>
#include <string>
#include <string_view>

namespace fogcal::bench {

/// Control characters in the message, which can only have come from the input (a newline inside
/// a quoted value, a carriage return), are shown escaped (\n, \r, \xHH), so it stays one line
/// whatever the input held.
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

}  // namespace fogcal::bench
