#pragma once
// Link URIs, one parser for all of them (docs/bench-file.md §Link URIs):
//   tcp://HOST:PORT                                          the stand (Modbus TCP), the probe (a
//                                                            serial-to-Ethernet converter), fogcal-sim's
//                                                            control port (also plain HOST:PORT)
//   rtu:///dev/DEVICE?baud=115200&parity=N&data=8&stop=1     the stand, the chamber (Modbus RTU)
//   serial:///dev/DEVICE?baud=115200&parity=N&data=8&stop=1  the probe (a serial line)

#include <cstdint>
#include <string>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

/// What a link is for: each accepts its own schemes.
enum class LinkRole {
  Stand,       // tcp:// or rtu://
  Chamber,     // tcp:// or rtu:// (a thermal chamber's Modbus controller)
  Probe,       // tcp:// or serial://
  SimControl,  // tcp:// or HOST:PORT
};

struct LinkUri {
  enum class Scheme { Tcp, Rtu, Serial };
  Scheme scheme = Scheme::Tcp;
  // tcp://
  std::string host;            // an IPv4 address (dotted quad) or a host name
  std::uint16_t port = 0;      // 1 … 65535
  // rtu:// and serial://
  std::string device;          // an absolute path
  int baud = 115200;           // a standard serial speed (kStandardBauds)
  char parity = 'N';           // 'N', 'E' or 'O'
  int data_bits = 8;           // 5 … 8
  int stop_bits = 1;           // 1 or 2

  /// The canonical text: `tcp://HOST:PORT`, or the device with every line parameter
  /// (`rtu:///dev/ttyUSB0?baud=115200&parity=N&data=8&stop=1`). Parses back to an equal LinkUri.
  std::string text() const;
  bool is_tcp() const { return scheme == Scheme::Tcp; }
  friend bool operator==(const LinkUri&, const LinkUri&) = default;
};

/// The serial speeds a line may be set to (termios' and libmodbus's; another would silently
/// become 9600 in libmodbus 3.1.6).
inline constexpr int kStandardBauds[] = {300,     600,     1200,    2400,    4800,    9600,    19200,
                                         38400,   57600,   115200,  230400,  460800,  500000,  576000,
                                         921600,  1000000, 1152000, 1500000, 2000000, 2500000, 3000000,
                                         3500000, 4000000};

/// Parses `uri` for `role`. Throws InputError, one line naming the URI and the field:
/// `'tcp://127.0.0.1:99999': port: must be a number from 1 to 65535, got '99999'`.
LinkUri parse_link_uri(const std::string& uri, LinkRole role);

/// A tcp:// link's host as an IPv4 address (a host name resolved; libmodbus 3.1.6 and the
/// simulator's control client take no names). Throws InputError naming the URI.
std::string ipv4_address(const LinkUri& link);

}  // namespace fogcal::bench
