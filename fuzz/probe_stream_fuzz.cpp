// Fuzz target: the probe's stream decoder, wire::probe::StreamDecoder (docs/probe-protocol.md
// §Decoding). Input: byte 0 chooses how the stream is cut into reads, the rest is the stream.
//
// Properties, against a reference decoder written here from the protocol page alone:
//  1. The decoder returns exactly the reference's packets, in order, and its counters (packets,
//     data frames, CRC errors, malformed, bytes discarded, bytes still buffered) are the
//     reference's: fed whole, and fed in reads of arbitrary sizes with packets taken out between
//     the reads, as a probe link does.
//  2. Every returned packet is, byte for byte, a packet of the input whose CRC (computed here by
//     a second, table-driven CRC-16) is right: a corrupted packet is never returned. Each one
//     re-encodes (encode_packet) to those same bytes.
//  3. Nothing good is lost after garbage: a good data frame appended after the input, followed by
//     enough non-sync padding for any candidate before it to complete, is returned, unless a
//     packet of the input with a good CRC covers its first byte; afterwards nothing is left
//     buffered.
//  4. Each data frame returned decodes, and encode_data gives back its bytes.
#include <array>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <vector>

#include "fogcal/wire/probe_protocol.hpp"
#include "fuzz_check.hpp"

namespace probe = fogcal::wire::probe;

namespace {

std::uint16_t table_crc16(std::span<const std::uint8_t> bytes) {  // CRC-16/CCITT-FALSE, table-driven
  static const auto table = [] {
    std::array<std::uint16_t, 256> t{};
    for (unsigned i = 0; i < 256; ++i) {
      unsigned c = i << 8;
      for (int k = 0; k < 8; ++k) c = (c & 0x8000u) ? (c << 1) ^ 0x1021u : c << 1;
      t[i] = static_cast<std::uint16_t>(c);
    }
    return t;
  }();
  unsigned crc = 0xFFFF;
  for (std::uint8_t b : bytes) crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFFu]) & 0xFFFFu;
  return static_cast<std::uint16_t>(crc);
}

struct Found {
  std::size_t at;  // offset of the packet's first sync byte in the input
  probe::Packet packet;
};

struct Reference {
  std::vector<Found> packets;
  std::vector<std::size_t> good_crc_starts, good_crc_ends;  // every packet with a good CRC, malformed too
  std::uint64_t data_frames = 0, crc_errors = 0, malformed = 0, discarded = 0;
  std::size_t buffered = 0;
};

// The protocol page's decoding rules, applied to the whole input at once: search the sync
// pattern (a lone 0xA5 at the very end may be the start of one), wait for the whole packet, on a
// bad CRC drop one byte and search again, drop a data frame of the wrong length.
Reference reference_decode(std::span<const std::uint8_t> in) {
  Reference r;
  const std::size_t n = in.size();
  std::size_t i = 0;
  for (;;) {
    std::size_t s = i;
    while (s + 1 < n && !(in[s] == 0xA5 && in[s + 1] == 0x5A)) ++s;
    if (s + 1 >= n) {
      const std::size_t keep = (s < n && in[s] == 0xA5) ? s : n;
      r.discarded += keep - i;
      r.buffered = n - keep;
      return r;
    }
    r.discarded += s - i;
    i = s;
    if (n - i < 4) {
      r.buffered = n - i;
      return r;
    }
    const std::size_t length = in[i + 3];
    if (n - i < 6 + length) {
      r.buffered = n - i;
      return r;
    }
    const std::uint16_t crc = static_cast<std::uint16_t>(in[i + 4 + length] | (in[i + 5 + length] << 8));
    if (table_crc16(in.subspan(i + 2, 2 + length)) != crc) {
      ++r.crc_errors;
      ++r.discarded;
      ++i;
      continue;
    }
    r.good_crc_starts.push_back(i);
    r.good_crc_ends.push_back(i + 6 + length);
    probe::Packet p;
    p.type = in[i + 2];
    p.payload.assign(in.begin() + static_cast<std::ptrdiff_t>(i + 4),
                     in.begin() + static_cast<std::ptrdiff_t>(i + 4 + length));
    if (p.type == static_cast<std::uint8_t>(probe::Type::Data)) {
      if (length != probe::kDataPayloadSize) {
        ++r.malformed;
        i += 6 + length;
        continue;
      }
      ++r.data_frames;
    }
    r.packets.push_back({i, std::move(p)});
    i += 6 + length;
  }
}

struct Decoded {
  std::vector<probe::Packet> packets;
  probe::DecoderStats stats;
  std::size_t buffered = 0;
};

// Feeds `in` in reads whose sizes come from a small generator seeded by `seed` (0: all at once;
// the fuzzer tries both), taking packets out after every read.
Decoded decode(std::span<const std::uint8_t> in, std::uint8_t seed) {
  probe::StreamDecoder d;
  Decoded out;
  std::uint32_t state = seed * 2654435761u + 1u;
  std::size_t at = 0;
  while (at < in.size()) {
    std::size_t take = in.size() - at;
    if (seed != 0) {
      state = state * 1664525u + 1013904223u;
      take = std::min<std::size_t>(take, 1 + (state >> 24) % (seed % 64 + 1));
    }
    d.feed(in.subspan(at, take));
    at += take;
    while (auto p = d.next()) out.packets.push_back(std::move(*p));
  }
  while (auto p = d.next()) out.packets.push_back(std::move(*p));
  out.stats = d.stats();
  out.buffered = d.buffered();
  return out;
}

void check_against_reference(std::span<const std::uint8_t> in, const Decoded& got, const Reference& ref) {
  FUZZ_CHECK(got.packets.size() == ref.packets.size(),
             std::to_string(got.packets.size()) + " packets, the reference finds " + std::to_string(ref.packets.size()));
  for (std::size_t k = 0; k < ref.packets.size(); ++k) {
    const probe::Packet& p = got.packets[k];
    FUZZ_CHECK(p.type == ref.packets[k].packet.type && p.payload == ref.packets[k].packet.payload,
               "packet " + std::to_string(k) + " differs from the reference's");
    const std::vector<std::uint8_t> wire = probe::encode_packet(p.type, p.payload);
    const std::size_t at = ref.packets[k].at;
    FUZZ_CHECK(at + wire.size() <= in.size() && std::memcmp(in.data() + at, wire.data(), wire.size()) == 0,
               "packet " + std::to_string(k) + " is not the input's bytes re-encoded");
  }
  const probe::DecoderStats& s = got.stats;
  FUZZ_CHECK(s.packets == ref.packets.size() + ref.malformed);
  FUZZ_CHECK(s.data_frames == ref.data_frames);
  FUZZ_CHECK(s.crc_errors == ref.crc_errors);
  FUZZ_CHECK(s.malformed == ref.malformed);
  FUZZ_CHECK(s.bytes_discarded == ref.discarded,
             std::to_string(s.bytes_discarded) + " bytes discarded, the reference " + std::to_string(ref.discarded));
  FUZZ_CHECK(got.buffered == ref.buffered);
  for (const probe::Packet& p : got.packets) {
    if (p.type != static_cast<std::uint8_t>(probe::Type::Data)) continue;
    const auto frame = probe::decode_data(p);
    FUZZ_CHECK(frame.has_value(), "a returned data frame does not decode");
    FUZZ_CHECK(probe::encode_data(*frame) == probe::encode_packet(p.type, p.payload));
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::uint8_t seed = data[0];
  const std::span<const std::uint8_t> stream(data + 1, size - 1);

  check_against_reference(stream, decode(stream, seed), reference_decode(stream));

  // A good frame after the input, then padding no candidate can outrun (a packet is at most
  // 4 + 255 + 2 bytes) and that holds no sync byte.
  probe::DataFrame good;
  good.sequence = 0xC0FFEE;
  good.time_us = 123456789;
  good.gyro = {1, -2, 3};
  const std::vector<std::uint8_t> good_wire = probe::encode_data(good);
  std::vector<std::uint8_t> extended(stream.begin(), stream.end());
  const std::size_t good_at = extended.size();
  extended.insert(extended.end(), good_wire.begin(), good_wire.end());
  extended.insert(extended.end(), probe::kHeaderSize + probe::kMaxPayload + probe::kTrailerSize, 0x00);
  const Reference ext_ref = reference_decode(extended);
  const Decoded ext = decode(extended, seed);
  check_against_reference(extended, ext, ext_ref);
  FUZZ_CHECK(ext.buffered == 0, "bytes left buffered after the padding");
  // The reference is the decoder here (checked just above).
  bool returned = false, covered = false;
  for (const Found& f : ext_ref.packets)
    if (f.at == good_at) returned = probe::decode_data(f.packet) == good;
  for (std::size_t k = 0; k < ext_ref.good_crc_starts.size(); ++k)
    covered = covered || (ext_ref.good_crc_starts[k] < good_at && ext_ref.good_crc_ends[k] > good_at);
  FUZZ_CHECK(returned || covered, "a good frame after the input was lost");
  return 0;
}
