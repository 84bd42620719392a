// Fuzz target: the probe's packet decoders (decode_data, decode_identity, decode_ack,
// decode_coeff_data; docs/probe-protocol.md). Input: byte 0 is the packet type, the rest (at
// most 255 bytes) the payload.
//
// Properties:
//  1. Each decoder accepts exactly the packets the protocol page describes for its type, and
//     nothing of another type.
//  2. Whatever a decoder accepts, its encoder turns back into the same packet, byte for byte
//     (encode(decode(x)) == x), without throwing; for an Identity of a later protocol minor, the
//     fields this decoder knows, byte for byte.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "fogcal/wire/probe_protocol.hpp"
#include "fuzz_check.hpp"

namespace probe = fogcal::wire::probe;
using probe::Type;

namespace {

bool is(const probe::Packet& p, Type t) { return p.type == static_cast<std::uint8_t>(t); }

// Identity: u8 version, u16 base rate, u16 output rate, u8 n + n bytes, u8 m + m bytes (n, m ≤ 64),
// the end for protocol 1.0; protocol 1.1 appends u8 minor (not 0) and 45 bytes of the stored
// file, whose first (valid) is 0 or 1; whatever follows is a later minor's and ignored. Returns
// the bytes a decoder reads (0: malformed).
std::size_t identity_known_bytes(const std::vector<std::uint8_t>& p) {
  if (p.size() < 7) return 0;
  const std::size_t n = p[5];
  if (n > 64 || 6 + n >= p.size()) return 0;
  const std::size_t m = p[6 + n];
  const std::size_t end_1_0 = 7 + n + m;
  if (m > 64 || end_1_0 > p.size()) return 0;
  if (end_1_0 == p.size()) return end_1_0;
  const std::size_t end_1_1 = end_1_0 + 1 + probe::kStoredCoefficientFileSize;
  if (p[end_1_0] == 0 || end_1_1 > p.size() || p[end_1_0 + 1] > 1) return 0;
  if (p[end_1_0] < 2) return end_1_1;
  // Minor 2 on: the probe type, 71 bytes (docs/probe-protocol.md §Commands, Identity 1.2).
  const std::size_t end_1_2 = end_1_1 + probe::kReportedProbeTypeSize;
  if (end_1_2 > p.size()) return 0;
  const std::uint8_t* t = &p[end_1_1];
  if (t[0] > 1) return 0;
  if (t[0] == 0) {  // not known: every byte after the flag 0
    for (std::size_t k = 1; k < probe::kReportedProbeTypeSize; ++k)
      if (t[k] != 0) return 0;
    return end_1_2;
  }
  const auto f64 = [&](std::size_t at) {
    std::uint64_t bits = 0;
    for (int i = 7; i >= 0; --i) bits = (bits << 8) | t[at + static_cast<std::size_t>(i)];
    double v = 0.0;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  };
  for (std::size_t c = 0; c < 6; ++c)
    if (!(std::isfinite(f64(1 + 8 * c)) && f64(1 + 8 * c) > 0.0)) return 0;
  for (std::size_t c = 0; c < 6; ++c)
    if ((t[49 + c] & 0x7C) != 0 || (t[49 + c] & 0x03) > 2) return 0;
  if (!std::isfinite(f64(55)) || f64(55) == 0.0 || !std::isfinite(f64(63))) return 0;
  return end_1_2;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  probe::Packet p;
  p.type = data[0];
  p.payload.assign(data + 1, data + std::min<std::size_t>(size, 1 + probe::kMaxPayload));
  const std::vector<std::uint8_t> wire = probe::encode_packet(p.type, p.payload);

  const auto frame = probe::decode_data(p);
  FUZZ_CHECK(frame.has_value() == (is(p, Type::Data) && p.payload.size() == probe::kDataPayloadSize));
  if (frame) FUZZ_CHECK(probe::encode_data(*frame) == wire);

  const auto identity = probe::decode_identity(p);
  const std::size_t known = identity_known_bytes(p.payload);
  FUZZ_CHECK(identity.has_value() == (is(p, Type::Identity) && known > 0));
  if (identity) {  // re-encoded: the fields it knows, as they came
    const std::vector<std::uint8_t> fields(p.payload.begin(), p.payload.begin() + static_cast<std::ptrdiff_t>(known));
    FUZZ_CHECK(probe::encode_identity(*identity) == probe::encode_packet(p.type, fields));
  }

  const auto ack = probe::decode_ack(p);
  FUZZ_CHECK(ack.has_value() == (is(p, Type::Ack) && p.payload.size() == 2 &&
                                 p.payload[1] <= static_cast<std::uint8_t>(probe::Result::BadCrc)));
  if (ack) FUZZ_CHECK(probe::encode_ack(ack->command, ack->result) == wire);

  const auto coeff = probe::decode_coeff_data(p);
  FUZZ_CHECK(coeff.has_value() == (is(p, Type::CoeffData) && p.payload.size() >= 4));
  if (coeff) FUZZ_CHECK(probe::encode_coeff_data(*coeff) == wire);
  return 0;
}
