// Link URIs: one parser for tcp://, rtu:// and serial://. Every accepted URI prints back to an
// equal one (property test over random URIs, fixed seed); every bad field is refused with one
// line naming the URI and the field.
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "fogcal/bench/link_uri.hpp"
#include "input_error_of.hpp"

namespace fogcal {
namespace {

using bench::InputError;
using bench::LinkRole;
using bench::LinkUri;
using bench::parse_link_uri;

std::string error_of(const std::string& uri, LinkRole role) {
  return test::input_error_of([&] { parse_link_uri(uri, role); }, uri);
}

/// The message names the URI and the field: "'URI': FIELD: …".
void expect_refused(const std::string& uri, LinkRole role, const std::string& field) {
  const std::string m = error_of(uri, role);
  EXPECT_EQ(m.rfind("'" + uri + "': " + field + ": ", 0), 0u) << uri << " -> " << m;
}

// ---------------------------------------------------------------- random valid URIs

struct Generated {
  std::string text;
  LinkUri expected;
  LinkRole role;
};

class UriGenerator {
 public:
  explicit UriGenerator(std::uint64_t seed) : rng_(seed) {}

  Generated next() {
    switch (pick(4)) {
      case 0: return tcp(LinkRole::Stand);
      case 1: return tcp(pick(2) ? LinkRole::Probe : LinkRole::SimControl);
      case 2: return line(LinkUri::Scheme::Rtu);
      default: return line(LinkUri::Scheme::Serial);
    }
  }

 private:
  int pick(int n) { return std::uniform_int_distribution<int>(0, n - 1)(rng_); }

  std::string host_name() {
    static const std::string chars = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    std::string h;
    const int labels = 1 + pick(3);
    for (int l = 0; l < labels; ++l) {
      if (l) h += '.';
      const int n = 1 + pick(8);
      for (int i = 0; i < n; ++i) {
        const bool edge = i == 0 || i == n - 1;
        h += (!edge && pick(6) == 0) ? '-' : chars[static_cast<std::size_t>(pick(static_cast<int>(chars.size())))];
      }
    }
    if (h.find_first_not_of("0123456789.") == std::string::npos) h += "x";  // not a (bad) IPv4 address
    return h;
  }

  Generated tcp(LinkRole role) {
    Generated g;
    g.role = role;
    g.expected.scheme = LinkUri::Scheme::Tcp;
    g.expected.host = pick(2) ? std::to_string(pick(256)) + "." + std::to_string(pick(256)) + "." +
                                    std::to_string(pick(256)) + "." + std::to_string(pick(256))
                              : host_name();
    g.expected.port = static_cast<std::uint16_t>(1 + pick(65535));
    std::string port = std::to_string(g.expected.port);
    while (port.size() < 5 && pick(4) == 0) port = "0" + port;  // leading zeros are the same port
    const bool bare = role == LinkRole::SimControl && pick(2);
    g.text = (bare ? "" : "tcp://") + g.expected.host + ":" + port;
    return g;
  }

  Generated line(LinkUri::Scheme scheme) {
    Generated g;
    g.role = scheme == LinkUri::Scheme::Rtu ? LinkRole::Stand : LinkRole::Probe;
    LinkUri& e = g.expected;
    e.scheme = scheme;
    e.device = pick(2) ? "/dev/ttyUSB" + std::to_string(pick(10)) : "/dev/serial/by-id/usb-FTDI_" + std::to_string(pick(1000));
    std::vector<std::string> items;
    if (pick(2)) {
      e.baud = bench::kStandardBauds[pick(static_cast<int>(std::size(bench::kStandardBauds)))];
      items.push_back("baud=" + std::to_string(e.baud));
    }
    if (pick(2)) {
      static const std::vector<std::pair<std::string, char>> spellings = {
          {"N", 'N'}, {"n", 'N'}, {"none", 'N'}, {"None", 'N'}, {"E", 'E'}, {"e", 'E'},
          {"even", 'E'}, {"EVEN", 'E'}, {"O", 'O'}, {"o", 'O'}, {"odd", 'O'}, {"Odd", 'O'}};
      const auto& [text, parity] = spellings[static_cast<std::size_t>(pick(static_cast<int>(spellings.size())))];
      e.parity = parity;
      items.push_back("parity=" + text);
    }
    if (pick(2)) {
      e.data_bits = 5 + pick(4);
      items.push_back("data=" + std::to_string(e.data_bits));
    }
    if (pick(2)) {
      e.stop_bits = 1 + pick(2);
      items.push_back("stop=" + std::to_string(e.stop_bits));
    }
    std::shuffle(items.begin(), items.end(), rng_);
    g.text = std::string(scheme == LinkUri::Scheme::Rtu ? "rtu://" : "serial://") + e.device;
    if (!items.empty() || pick(4) == 0) g.text += "?";
    for (std::size_t i = 0; i < items.size(); ++i) g.text += (i ? (pick(5) == 0 ? "&&" : "&") : "") + items[i];
    return g;
  }

  std::mt19937_64 rng_;
};

TEST(LinkUri, EveryAcceptedUriPrintsBackToAnEqualOne) {
  UriGenerator gen(20240501);
  for (int k = 0; k < 5000; ++k) {
    const Generated g = gen.next();
    SCOPED_TRACE(g.text);
    const LinkUri parsed = parse_link_uri(g.text, g.role);
    EXPECT_EQ(parsed, g.expected);
    const std::string canonical = parsed.text();
    const LinkUri again = parse_link_uri(canonical, g.role);
    EXPECT_EQ(again, parsed) << canonical;
    EXPECT_EQ(again.text(), canonical);
  }
}

TEST(LinkUri, CanonicalFormGivesEveryLineParameter) {
  EXPECT_EQ(parse_link_uri("rtu:///dev/ttyUSB0", LinkRole::Stand).text(),
            "rtu:///dev/ttyUSB0?baud=115200&parity=N&data=8&stop=1");
  EXPECT_EQ(parse_link_uri("serial:///dev/ttyS1?parity=even&baud=9600", LinkRole::Probe).text(),
            "serial:///dev/ttyS1?baud=9600&parity=E&data=8&stop=1");
  EXPECT_EQ(parse_link_uri("tcp://127.0.0.1:01502", LinkRole::Stand).text(), "tcp://127.0.0.1:1502");
  EXPECT_EQ(parse_link_uri("127.0.0.1:4003", LinkRole::SimControl).text(), "tcp://127.0.0.1:4003");
}

// ---------------------------------------------------------------- refusals

TEST(LinkUri, BadPortsAreRefusedNamingThePort) {
  for (const std::string port : {"0", "65536", "99999", "12ab", "", "-1", "+80", "1502 ", "100000", "0x10"})
    for (LinkRole role : {LinkRole::Stand, LinkRole::Probe, LinkRole::SimControl})
      expect_refused("tcp://127.0.0.1:" + port, role, "port");
  expect_refused("tcp://127.0.0.1", LinkRole::Stand, "port");
  EXPECT_EQ(error_of("tcp://127.0.0.1:99999", LinkRole::Stand),
            "'tcp://127.0.0.1:99999': port: must be a number from 1 to 65535, got '99999'");
}

TEST(LinkUri, BadHostsAreRefusedNamingTheHost) {
  for (const std::string host : {"[::1]", "::1", "[fe80::1%eth0]", "", "256.1.1.1", "1.2.3", "1.2.3.4.5", "a..b",
                                 "-a.b", "a-.b", "a_b", "a b", "1.2.3.4:"})
    expect_refused("tcp://" + host + ":1502", LinkRole::Stand, "host");
  EXPECT_EQ(error_of("tcp://[::1]:1502", LinkRole::Probe),
            "'tcp://[::1]:1502': host: IPv6 addresses are not supported; give an IPv4 address or a host name");
}

TEST(LinkUri, BadLineParametersAreRefusedNamingTheField) {
  for (const std::string scheme : {"rtu", "serial"}) {
    const LinkRole role = scheme == "rtu" ? LinkRole::Stand : LinkRole::Probe;
    const std::string dev = scheme + ":///dev/ttyS0?";
    for (const std::string baud : {"12345", "fast", "", "115200.0", "-9600", "9600 ", "99999999"})
      expect_refused(dev + "baud=" + baud, role, "baud");
    for (const std::string parity : {"mark", "space", "X", "", "nonee", "1"})
      expect_refused(dev + "parity=" + parity, role, "parity");
    for (const std::string data : {"4", "9", "", "eight", "08"}) expect_refused(dev + "data=" + data, role, "data");
    for (const std::string stop : {"0", "3", "1.5", "", "one"}) expect_refused(dev + "stop=" + stop, role, "stop");
    expect_refused(dev + "baud=9600&baud=19200", role, "baud");  // given twice
    expect_refused(dev + "speed=9600", role, "parameters");
    expect_refused(dev + "baud", role, "parameters");
    expect_refused(scheme + "://dev/ttyS0", role, "device");
    expect_refused(scheme + ":///", role, "device");
    expect_refused(scheme + "://?baud=9600", role, "device");
  }
  EXPECT_EQ(error_of("rtu:///dev/ttyS0?parity=mark", LinkRole::Stand),
            "'rtu:///dev/ttyS0?parity=mark': parity: must be N, E or O (none, even, odd), got 'mark'");
  expect_refused("tcp://127.0.0.1:1502?baud=9600", LinkRole::Stand, "parameters");
}

TEST(LinkUri, EachLinkTakesItsOwnSchemes) {
  expect_refused("serial:///dev/ttyS0", LinkRole::Stand, "scheme");
  expect_refused("rtu:///dev/ttyS0", LinkRole::Probe, "scheme");
  expect_refused("rtu:///dev/ttyS0", LinkRole::SimControl, "scheme");
  expect_refused("udp://127.0.0.1:1502", LinkRole::Stand, "scheme");
  expect_refused("127.0.0.1:1502", LinkRole::Stand, "scheme");  // the scheme is required but for the control port
  expect_refused("", LinkRole::Probe, "scheme");
  EXPECT_NO_THROW(parse_link_uri("tcp://localhost:1502", LinkRole::Stand));
  EXPECT_EQ(bench::ipv4_address(parse_link_uri("tcp://localhost:1502", LinkRole::Stand)), "127.0.0.1");
}

}  // namespace
}  // namespace fogcal
