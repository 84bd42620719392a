// One parser for every link URI (docs/bench-file.md §Link URIs).
#include "fogcal/bench/link_uri.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>

#include <algorithm>
#include <initializer_list>
#include <cctype>
#include <optional>
#include <set>
#include <string_view>

namespace fogcal::bench {

namespace {

/// The pieces joined (by appends: GCC 12 warns falsely on chains of string + string_view).
std::string cat(std::initializer_list<std::string_view> parts) {
  std::string out;
  for (std::string_view p : parts) out.append(p);
  return out;
}

class Parser {
 public:
  explicit Parser(const std::string& uri) : uri_(uri) {}

  [[noreturn]] void fail(std::string_view field, std::string_view what) const {
    throw InputError(cat({"'", uri_, "': ", field, ": ", what}));
  }

  /// Digits only, at most `max_digits`, as an integer; nullopt otherwise.
  static std::optional<long> number(std::string_view text, std::size_t max_digits) {
    if (text.empty() || text.size() > max_digits) return std::nullopt;
    long v = 0;
    for (char c : text) {
      if (c < '0' || c > '9') return std::nullopt;
      v = v * 10 + (c - '0');
    }
    return v;
  }

  void host(std::string_view text, LinkUri& out) const {
    if (text.empty()) fail("host", "missing (tcp://HOST:PORT)");
    if (text.front() == '[' || text.find(':') != std::string_view::npos)
      fail("host", "IPv6 addresses are not supported; give an IPv4 address or a host name");
    const bool numeric = text.find_first_not_of("0123456789.") == std::string_view::npos;
    std::size_t labels = 0;
    for (std::size_t at = 0; at <= text.size();) {
      const std::size_t dot = std::min(text.find('.', at), text.size());
      const std::string_view label = text.substr(at, dot - at);
      ++labels;
      if (numeric) {
        const auto v = number(label, 3);
        if (!v || *v > 255) fail("host", cat({"'", text, "' is not an IPv4 address (four numbers 0 to 255)"}));
      } else if (label.empty() || label.front() == '-' || label.back() == '-' ||
                 !std::all_of(label.begin(), label.end(), [](char c) {
                   return std::isalnum(static_cast<unsigned char>(c)) || c == '-';
                 })) {
        fail("host", cat({"'", text, "' is not a host name (letters, digits, '-' and '.') or an IPv4 address"}));
      }
      at = dot + 1;
    }
    if (numeric && labels != 4) fail("host", cat({"'", text, "' is not an IPv4 address (four numbers 0 to 255)"}));
    out.host = std::string(text);
  }

  void tcp(std::string_view rest, LinkUri& out) const {
    out.scheme = LinkUri::Scheme::Tcp;
    if (const std::size_t q = rest.find('?'); q != std::string_view::npos)
      fail("parameters", cat({"tcp:// takes none, got '", rest.substr(q + 1), "'"}));
    if (!rest.empty() && rest.front() == '[') host(rest, out);  // an IPv6 address: refused as such
    const std::size_t colon = rest.rfind(':');
    if (colon == std::string_view::npos) fail("port", "missing (tcp://HOST:PORT, e.g. tcp://127.0.0.1:1502)");
    host(rest.substr(0, colon), out);
    const std::string_view port = rest.substr(colon + 1);
    if (port.empty()) fail("port", "missing (tcp://HOST:PORT, e.g. tcp://127.0.0.1:1502)");
    const auto v = number(port, 5);
    if (!v || *v < 1 || *v > 65535) fail("port", cat({"must be a number from 1 to 65535, got '", port, "'"}));
    out.port = static_cast<std::uint16_t>(*v);
  }

  void line(LinkUri::Scheme scheme, std::string_view rest, LinkUri& out) const {
    out.scheme = scheme;
    const std::size_t q = rest.find('?');
    const std::string_view device = rest.substr(0, q);
    const std::string example = scheme == LinkUri::Scheme::Rtu ? "rtu:///dev/ttyUSB0" : "serial:///dev/ttyUSB1";
    if (device.size() < 2 || device.front() != '/')
      fail("device", cat({"must be an absolute path such as /dev/ttyUSB0 (", example, "), got '", device, "'"}));
    out.device = std::string(device);
    if (q == std::string_view::npos) return;
    std::set<std::string, std::less<>> seen;
    std::string_view query = rest.substr(q + 1);
    while (!query.empty()) {
      const std::size_t amp = query.find('&');
      const std::string_view item = query.substr(0, amp);
      query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
      if (item.empty()) continue;  // "a=1&&b=2"
      const std::size_t eq = item.find('=');
      if (eq == std::string_view::npos || eq == 0)
        fail("parameters", cat({"'", item, "' is not KEY=VALUE"}));
      const std::string key(item.substr(0, eq));
      const std::string_view value = item.substr(eq + 1);
      if (!seen.insert(key).second) fail(key, "given twice");
      if (key == "baud") {
        const auto v = number(value, 7);
        if (!v || std::find(std::begin(kStandardBauds), std::end(kStandardBauds), *v) == std::end(kStandardBauds))
          fail("baud", cat({"must be a standard serial speed (300, 1200 … 115200 … 4000000), got '", value, "'"}));
        out.baud = static_cast<int>(*v);
      } else if (key == "parity") {
        std::string p(value);
        std::transform(p.begin(), p.end(), p.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
        if (p == "n" || p == "none") out.parity = 'N';
        else if (p == "e" || p == "even") out.parity = 'E';
        else if (p == "o" || p == "odd") out.parity = 'O';
        else fail("parity", cat({"must be N, E or O (none, even, odd), got '", value, "'"}));
      } else if (key == "data") {
        const auto v = number(value, 1);
        if (!v || *v < 5 || *v > 8) fail("data", cat({"must be 5, 6, 7 or 8 data bits, got '", value, "'"}));
        out.data_bits = static_cast<int>(*v);
      } else if (key == "stop") {
        const auto v = number(value, 1);
        if (!v || *v < 1 || *v > 2) fail("stop", cat({"must be 1 or 2 stop bits, got '", value, "'"}));
        out.stop_bits = static_cast<int>(*v);
      } else {
        fail("parameters", cat({"unknown '", key, "' (baud, parity, data, stop)"}));
      }
    }
  }

 private:
  const std::string& uri_;
};

}  // namespace

std::string LinkUri::text() const {
  if (scheme == Scheme::Tcp) return "tcp://" + host + ":" + std::to_string(port);
  return std::string(scheme == Scheme::Rtu ? "rtu://" : "serial://") + device + "?baud=" + std::to_string(baud) +
         "&parity=" + parity + "&data=" + std::to_string(data_bits) + "&stop=" + std::to_string(stop_bits);
}

LinkUri parse_link_uri(const std::string& uri, LinkRole role) {
  const Parser p(uri);
  LinkUri out;
  const std::size_t sep = uri.find("://");
  const std::string scheme = sep == std::string::npos ? "" : uri.substr(0, sep);
  const std::string_view rest = sep == std::string::npos ? std::string_view(uri) : std::string_view(uri).substr(sep + 3);
  const bool modbus = role == LinkRole::Stand || role == LinkRole::Chamber;
  const char* expected = modbus                    ? "tcp://HOST:PORT or rtu:///dev/DEVICE?baud=…"
                         : role == LinkRole::Probe ? "tcp://HOST:PORT or serial:///dev/DEVICE?baud=…"
                                                   : "HOST:PORT or tcp://HOST:PORT";
  if (uri.empty()) p.fail("scheme", std::string("empty; expected ") + expected);
  if (scheme == "tcp" || (scheme.empty() && role == LinkRole::SimControl)) {
    p.tcp(rest, out);
  } else if (scheme == "rtu" && modbus) {
    p.line(LinkUri::Scheme::Rtu, rest, out);
  } else if (scheme == "serial" && role == LinkRole::Probe) {
    p.line(LinkUri::Scheme::Serial, rest, out);
  } else if (scheme == "rtu" && role == LinkRole::Probe) {
    p.fail("scheme", "rtu:// is the stand's Modbus line; the probe is tcp:// or serial://");
  } else if (scheme == "serial" && modbus) {
    p.fail("scheme", std::string("serial:// is the probe's line; the ") + (role == LinkRole::Stand ? "stand" : "chamber") +
                         " is tcp:// (Modbus TCP) or rtu:// (Modbus RTU)");
  } else {
    p.fail("scheme", (scheme.empty() ? std::string("missing") : "'" + scheme + "://' is not known") + "; expected " +
                         expected);
  }
  return out;
}

std::string ipv4_address(const LinkUri& link) {
  in_addr a{};
  if (::inet_pton(AF_INET, link.host.c_str(), &a) == 1) return link.host;
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  if (const int e = ::getaddrinfo(link.host.c_str(), nullptr, &hints, &res); e != 0 || !res)
    throw InputError("'" + link.text() + "': host: cannot resolve '" + link.host + "' to an IPv4 address: " +
                     ::gai_strerror(e));
  char text[INET_ADDRSTRLEN] = {};
  ::inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(res->ai_addr)->sin_addr, text, sizeof text);
  ::freeaddrinfo(res);
  return text;
}

}  // namespace fogcal::bench
