// Wire codecs: 32-bit register values in every word order, probe packets, the streaming decoder.
#include <gtest/gtest.h>

#include <cstring>

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string_view>
#include <utility>
#include <vector>

#include "fogcal/wire/probe_protocol.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"

namespace fogcal::wire {
namespace {

using probe::DataFrame;
using probe::StreamDecoder;

std::span<const std::uint8_t> bytes_of(std::string_view s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

TEST(Word32, FixedVectorsFloat) {
  // 123456.0f = 0x47F12000
  EXPECT_EQ(encode_f32(123456.0f, WordOrder::ABCD), (RegisterPair{0x47F1, 0x2000}));
  EXPECT_EQ(encode_f32(123456.0f, WordOrder::CDAB), (RegisterPair{0x2000, 0x47F1}));
  EXPECT_EQ(encode_f32(123456.0f, WordOrder::BADC), (RegisterPair{0xF147, 0x0020}));
  EXPECT_EQ(encode_f32(123456.0f, WordOrder::DCBA), (RegisterPair{0x0020, 0xF147}));
  EXPECT_EQ(decode_f32({0x47F1, 0x2000}, WordOrder::ABCD), 123456.0f);
  EXPECT_EQ(decode_f32({0x0020, 0xF147}, WordOrder::DCBA), 123456.0f);
  // -1.5f = 0xBFC00000
  EXPECT_EQ(encode_f32(-1.5f, WordOrder::ABCD), (RegisterPair{0xBFC0, 0x0000}));
  EXPECT_EQ(encode_f32(-1.5f, WordOrder::DCBA), (RegisterPair{0x0000, 0xC0BF}));
}

TEST(Word32, FixedVectorsInt) {
  // -1000 = 0xFFFFFC18
  EXPECT_EQ(encode_i32(-1000, WordOrder::ABCD), (RegisterPair{0xFFFF, 0xFC18}));
  EXPECT_EQ(encode_i32(-1000, WordOrder::CDAB), (RegisterPair{0xFC18, 0xFFFF}));
  EXPECT_EQ(encode_i32(-1000, WordOrder::BADC), (RegisterPair{0xFFFF, 0x18FC}));
  EXPECT_EQ(encode_i32(-1000, WordOrder::DCBA), (RegisterPair{0x18FC, 0xFFFF}));
  EXPECT_EQ(encode_u32(0x12345678u, WordOrder::ABCD), (RegisterPair{0x1234, 0x5678}));
  EXPECT_EQ(encode_u32(0x12345678u, WordOrder::CDAB), (RegisterPair{0x5678, 0x1234}));
  EXPECT_EQ(encode_u32(0x12345678u, WordOrder::BADC), (RegisterPair{0x3412, 0x7856}));
  EXPECT_EQ(encode_u32(0x12345678u, WordOrder::DCBA), (RegisterPair{0x7856, 0x3412}));
  EXPECT_EQ(decode_i32({0xFFFF, 0xFC18}, WordOrder::ABCD), -1000);
  EXPECT_EQ(decode_i32({0x18FC, 0xFFFF}, WordOrder::DCBA), -1000);
}

TEST(Word32, RoundTripEveryOrder) {
  std::mt19937 rng(7);
  for (WordOrder o : {WordOrder::ABCD, WordOrder::CDAB, WordOrder::BADC, WordOrder::DCBA}) {
    for (int k = 0; k < 1000; ++k) {
      const auto u = static_cast<std::uint32_t>(rng());
      EXPECT_EQ(decode_u32(encode_u32(u, o), o), u);
      const auto i = static_cast<std::int32_t>(u);
      EXPECT_EQ(decode_i32(encode_i32(i, o), o), i);
    }
    EXPECT_TRUE(std::isnan(decode_f32(encode_f32(std::numeric_limits<float>::quiet_NaN(), o), o)));
    EXPECT_EQ(decode_f32(encode_f32(-359.99f, o), o), -359.99f);
  }
}

TEST(Word32, ParseWordOrder) {
  EXPECT_EQ(parse_word_order("cdab"), WordOrder::CDAB);
  EXPECT_EQ(parse_word_order("DCBA"), WordOrder::DCBA);
  EXPECT_FALSE(parse_word_order("ABDC"));
  EXPECT_STREQ(to_string(WordOrder::BADC), "BADC");
}

TEST(StandRegisters, FaultCodesHaveTheNamesOfTheRegisterMap) {
  using stand::fault_code_name;
  EXPECT_STREQ(fault_code_name(0), "none");
  EXPECT_STREQ(fault_code_name(1), "settle timeout");
  EXPECT_STREQ(fault_code_name(2), "soft limit");
  EXPECT_STREQ(fault_code_name(3), "watchdog");
  EXPECT_STREQ(fault_code_name(4), "e-stop");
  for (std::uint16_t c = 5; c < 16; ++c) EXPECT_STREQ(fault_code_name(c), "reserved") << c;
  for (int c : {16, 17, 255, 65535}) EXPECT_STREQ(fault_code_name(static_cast<std::uint16_t>(c)), "drive fault") << c;
}

TEST(ProbeCrc, CheckValues) {
  EXPECT_EQ(probe::crc16(bytes_of("123456789")), 0x29B1);
  EXPECT_EQ(probe::crc32(bytes_of("123456789")), 0xCBF43926u);
}

DataFrame sample_frame(std::uint32_t seq) {
  DataFrame f;
  f.sequence = seq;
  f.time_us = 100000ull * (seq + 1ull);
  f.gyro = {151, -72000, 3};
  f.accel = {-9999, 10001, static_cast<std::int32_t>(seq)};
  f.gyro_temperature_cdeg = 2501;
  f.accel_temperature_cdeg = -40;
  f.status = probe::data_status::kGyroOverrange;
  return f;
}

TEST(ProbeFrame, FixedLayout) {
  DataFrame f;
  f.sequence = 0x01020304;
  f.time_us = 0x1122334455667788ull;
  f.gyro = {-1, 0, 0};
  const auto bytes = probe::encode_data(f);
  ASSERT_EQ(bytes.size(), probe::kHeaderSize + probe::kDataPayloadSize + probe::kTrailerSize);
  EXPECT_EQ(bytes[0], 0xA5);
  EXPECT_EQ(bytes[1], 0x5A);
  EXPECT_EQ(bytes[2], 0x01);
  EXPECT_EQ(bytes[3], 42);
  EXPECT_EQ(bytes[4], 0x04);  // little-endian sequence
  EXPECT_EQ(bytes[7], 0x01);
  EXPECT_EQ(bytes[8], 0x88);  // little-endian time
  EXPECT_EQ(bytes[16], 0xFF);  // gyro x = -1
  EXPECT_EQ(bytes[19], 0xFF);
  const std::uint16_t crc = probe::crc16(std::span(bytes).subspan(2, 44));
  EXPECT_EQ(bytes[46], crc & 0xFF);
  EXPECT_EQ(bytes[47], crc >> 8);
}

TEST(ProbeFrame, RoundTrip) {
  StreamDecoder d;
  const DataFrame f = sample_frame(41);
  d.feed(probe::encode_data(f));
  const auto p = d.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(probe::decode_data(*p), f);
  EXPECT_FALSE(d.next());
}

// A protocol 1.0 identity (nothing appended).
probe::Identity identity(std::uint16_t base, std::uint16_t rate, std::string serial, std::string firmware) {
  probe::Identity id;
  id.base_rate_hz = base;
  id.sample_rate_hz = rate;
  id.serial_number = std::move(serial);
  id.firmware = std::move(firmware);
  return id;
}

TEST(ProbeFrame, IdentityAndAckRoundTrip) {
  const probe::Identity id = identity(100, 10, "FOG-0042", "sim 0.1.0");
  StreamDecoder d;
  d.feed(probe::encode_identity(id));
  d.feed(probe::encode_ack(0x11, probe::Result::Unsupported));
  auto p = d.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(probe::decode_identity(*p), id);
  p = d.next();
  ASSERT_TRUE(p);
  const auto ack = probe::decode_ack(*p);
  ASSERT_TRUE(ack);
  EXPECT_EQ(ack->command, 0x11);
  EXPECT_EQ(ack->result, probe::Result::Unsupported);
}

// Found by fuzz/probe_packets_fuzz.cpp (corpus: identity-serial-over-64-bytes): the decoder took
// an Identity whose serial number was longer than the 64 bytes the protocol allows and the
// encoder refuses.
TEST(ProbeFrame, IdentityStringsOver64BytesAreRefused) {
  const probe::Identity id = identity(100, 10, std::string(64, 'S'), std::string(64, 'F'));
  const auto wire = probe::encode_identity(id);
  probe::Packet p{static_cast<std::uint8_t>(probe::Type::Identity), {wire.begin() + 4, wire.end() - 2}};
  EXPECT_EQ(probe::decode_identity(p), id);  // 64 bytes each: the longest allowed
  std::vector<std::uint8_t> serial_65 = {1, 100, 0, 10, 0, 65};
  serial_65.insert(serial_65.end(), 65, 'S');
  serial_65.push_back(0);
  EXPECT_FALSE(probe::decode_identity({static_cast<std::uint8_t>(probe::Type::Identity), serial_65}));
  std::vector<std::uint8_t> firmware_65 = {1, 100, 0, 10, 0, 0, 65};
  firmware_65.insert(firmware_65.end(), 65, 'F');
  EXPECT_FALSE(probe::decode_identity({static_cast<std::uint8_t>(probe::Type::Identity), firmware_65}));
}

// Protocol 1.1 appends the stored coefficient file to Identity; a 1.0 reply (nothing appended)
// still decodes, and so does a reply of a later minor that appends more.
TEST(ProbeFrame, IdentityOfProtocol1_1AndCompatibility) {
  probe::Identity id = identity(50, 10, "SIM-9", "fogcal-sim 0.1.0");
  id.protocol_minor = 1;
  probe::StoredCoefficientFile f;
  f.valid = true;
  f.length = 424;
  f.crc32 = 0xDEADBEEF;
  f.image_major = 1;
  f.image_minor = 0;
  for (std::size_t i = 0; i < 32; ++i) f.source_sha256[i] = static_cast<std::uint8_t>(7 * i + 1);
  id.coefficient_file = f;
  StreamDecoder d;
  const auto bytes = probe::encode_identity(id);
  d.feed(bytes);
  auto p = d.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(p->payload.size(), 5u + 1 + 5 + 1 + 16 + 1 + probe::kStoredCoefficientFileSize);
  EXPECT_EQ(probe::decode_identity(*p), id);
  // Field offsets after the firmware string, as docs/probe-protocol.md gives them.
  const std::size_t at = 5 + 1 + 5 + 1 + 16;
  EXPECT_EQ(p->payload[at], 1);                      // minor
  EXPECT_EQ(p->payload[at + 1], 1);                  // valid
  EXPECT_EQ(probe::get_u32(&p->payload[at + 2]), 424u);
  EXPECT_EQ(probe::get_u32(&p->payload[at + 6]), 0xDEADBEEFu);
  EXPECT_EQ(probe::get_u16(&p->payload[at + 10]), 1u);
  EXPECT_EQ(probe::get_u16(&p->payload[at + 12]), 0u);
  EXPECT_EQ(p->payload[at + 14], 1);                 // source_sha256[0]
  // A 1.0 reply: the old fields, minor 0, no file.
  const probe::Identity old = identity(50, 10, "SIM-9", "fogcal-sim 0.1.0");
  d.feed(probe::encode_identity(old));
  p = d.next();
  ASSERT_TRUE(p);
  const auto back = probe::decode_identity(*p);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->protocol_minor, 0);
  EXPECT_FALSE(back->coefficient_file);
  EXPECT_EQ(back->serial_number, "SIM-9");
  // A later minor appends more: the fields known here still read, the rest is ignored (minor 3
  // after 1.2's probe type, "not known": 71 zero bytes).
  probe::Packet later = probe::Packet{static_cast<std::uint8_t>(probe::Type::Identity), {}};
  later.payload.assign(bytes.begin() + 4, bytes.end() - 2);
  later.payload[at] = 3;
  later.payload.insert(later.payload.end(), probe::kReportedProbeTypeSize, 0);
  later.payload.insert(later.payload.end(), {0xAB, 0xCD, 0xEF});
  const auto newer = probe::decode_identity(later);
  ASSERT_TRUE(newer);
  EXPECT_EQ(newer->protocol_minor, 3);
  EXPECT_EQ(newer->coefficient_file, f);
  ASSERT_TRUE(newer->probe_type);
  EXPECT_FALSE(newer->probe_type->known);
  EXPECT_EQ(newer->firmware, "fogcal-sim 0.1.0");
  // Cut inside the appended fields: malformed.
  later.payload.resize(at + 10);
  EXPECT_FALSE(probe::decode_identity(later));
}

// Protocol 1.2 appends the probe's type: per channel its scale and its signed probe axis, and the
// temperature scale, at the offsets docs/probe-protocol.md gives; a 1.1 reply still decodes
// (without a type), and what is not a type is malformed.
TEST(ProbeFrame, IdentityOfProtocol1_2CarriesTheProbeType) {
  probe::Identity id = identity(50, 10, "SIM-9", "fogcal-sim 0.1.0");
  id.protocol_minor = 2;
  id.coefficient_file = probe::StoredCoefficientFile{};
  probe::ReportedProbeType t;
  t.known = true;
  t.gyro_counts_per_rad = {1.0e6, 2062648.0624709637, 1.0e6};
  t.accel_counts_per_m_per_s2_s = {20000.0, 20000.0, 10000.0};
  t.gyro_axes = {0x02, 0x81, 0x00};   // +z, -y, +x
  t.accel_axes = {0x01, 0x00, 0x82};  // +y, +x, -z
  t.temperature_degc_per_count = 1.0 / 256.0;
  t.temperature_offset_degc = -40.0;
  id.probe_type = t;
  const auto bytes = probe::encode_identity(id);
  StreamDecoder d;
  d.feed(bytes);
  auto p = d.next();
  ASSERT_TRUE(p);
  const std::size_t b = 5 + 1 + 5 + 1 + 16 + 1 + probe::kStoredCoefficientFileSize;
  ASSERT_EQ(p->payload.size(), b + probe::kReportedProbeTypeSize);
  EXPECT_EQ(probe::decode_identity(*p), id);
  EXPECT_EQ(p->payload[b], 1);
  const auto f64 = [&](std::size_t at) {
    double v = 0.0;
    const std::uint64_t bits = probe::get_u64(&p->payload[at]);
    std::memcpy(&v, &bits, sizeof v);
    return v;
  };
  EXPECT_EQ(f64(b + 1), 1.0e6);
  EXPECT_EQ(f64(b + 9), 2062648.0624709637);
  EXPECT_EQ(f64(b + 41), 10000.0);
  EXPECT_EQ(p->payload[b + 49], 0x02);
  EXPECT_EQ(p->payload[b + 50], 0x81);
  EXPECT_EQ(p->payload[b + 54], 0x82);
  EXPECT_EQ(f64(b + 55), 1.0 / 256.0);
  EXPECT_EQ(f64(b + 63), -40.0);
  // The longest identity (64-byte strings) still fits a packet.
  probe::Identity longest = id;
  longest.serial_number.assign(64, 'S');
  longest.firmware.assign(64, 'F');
  EXPECT_EQ(probe::encode_identity(longest).size(), probe::kHeaderSize + 252 + probe::kTrailerSize);
  // Malformed: an axis byte with another bit, axis 3, a scale of 0 or NaN, a temperature scale of
  // 0, a flag of 2, a non-zero byte in an unknown type, a reply cut inside the type.
  const probe::Packet good{static_cast<std::uint8_t>(probe::Type::Identity),
                           std::vector<std::uint8_t>(bytes.begin() + 4, bytes.end() - 2)};
  const auto broken = [&](auto change) {
    probe::Packet q = good;
    change(q.payload);
    return !probe::decode_identity(q);
  };
  EXPECT_TRUE(broken([&](auto& v) { v[b + 49] = 0x42; }));
  EXPECT_TRUE(broken([&](auto& v) { v[b + 52] = 0x03; }));
  EXPECT_TRUE(broken([&](auto& v) { std::fill_n(v.begin() + static_cast<std::ptrdiff_t>(b + 1), 8, 0); }));
  EXPECT_TRUE(broken([&](auto& v) { v[b + 39] = 0xF8; v[b + 40] = 0x7F; }));  // the 2nd accel scale: a NaN
  EXPECT_TRUE(broken([&](auto& v) { std::fill_n(v.begin() + static_cast<std::ptrdiff_t>(b + 55), 8, 0); }));
  EXPECT_TRUE(broken([&](auto& v) { v[b] = 2; }));
  EXPECT_TRUE(broken([&](auto& v) { v[b] = 0; }));  // "not known" with fields
  EXPECT_TRUE(broken([&](auto& v) { v.resize(b + 70); }));
  EXPECT_FALSE(broken([&](auto& v) { v.push_back(0x55); }));  // a later minor's bytes: ignored
  // A 1.1 reply decodes with no type.
  probe::Identity v11 = id;
  v11.protocol_minor = 1;
  const auto back = probe::decode_identity(probe::Packet{static_cast<std::uint8_t>(probe::Type::Identity), [&] {
    const auto e = probe::encode_identity(v11);
    return std::vector<std::uint8_t>(e.begin() + 4, e.end() - 2);
  }()});
  ASSERT_TRUE(back);
  EXPECT_FALSE(back->probe_type);
  EXPECT_EQ(back->protocol_minor, 1);
}

TEST(StreamDecoder, ByteAtATimeAndGarbage) {
  StreamDecoder d;
  std::vector<std::uint8_t> stream = {0x00, 0xA5, 0x13, 0xA5, 0xA5};  // garbage, false syncs
  for (std::uint32_t s = 0; s < 5; ++s) {
    const auto b = probe::encode_data(sample_frame(s));
    stream.insert(stream.end(), b.begin(), b.end());
  }
  std::vector<DataFrame> out;
  for (std::uint8_t b : stream) {
    d.feed(std::span(&b, 1));
    while (auto p = d.next()) out.push_back(*probe::decode_data(*p));
  }
  ASSERT_EQ(out.size(), 5u);
  for (std::uint32_t s = 0; s < 5; ++s) EXPECT_EQ(out[s], sample_frame(s));
  EXPECT_EQ(d.stats().crc_errors, 0u);
  EXPECT_EQ(d.stats().bytes_discarded, 5u);
  EXPECT_EQ(d.stats().sequence_gaps, 0u);
}

TEST(StreamDecoder, CorruptedFramesCountedNeverDecoded) {
  // Corrupt one byte (anywhere after the sync, the length byte included) in every third frame.
  std::mt19937 rng(3);
  StreamDecoder d;
  std::vector<std::uint8_t> stream;
  int corrupted = 0;
  const std::uint32_t n = 300;
  for (std::uint32_t s = 0; s < n; ++s) {
    auto b = probe::encode_data(sample_frame(s));
    if (s % 3 == 1) {
      const std::size_t at = 2 + rng() % (b.size() - 2);
      b[at] = static_cast<std::uint8_t>(b[at] ^ (1 + rng() % 255));
      ++corrupted;
    }
    stream.insert(stream.end(), b.begin(), b.end());
  }
  // Feed in irregular chunks.
  std::size_t at = 0;
  std::vector<DataFrame> out;
  while (at < stream.size()) {
    const std::size_t chunk = std::min<std::size_t>(1 + rng() % 97, stream.size() - at);
    d.feed(std::span(stream).subspan(at, chunk));
    at += chunk;
    while (auto p = d.next()) out.push_back(*probe::decode_data(*p));
  }
  ASSERT_EQ(out.size(), n - static_cast<std::uint32_t>(corrupted));
  for (const DataFrame& f : out) {
    EXPECT_NE(f.sequence % 3, 1u);
    EXPECT_EQ(f, sample_frame(f.sequence));  // never a corrupted number
  }
  EXPECT_GE(d.stats().crc_errors, static_cast<std::uint64_t>(corrupted));
  EXPECT_EQ(d.stats().frames_missing, static_cast<std::uint64_t>(corrupted));
  EXPECT_EQ(d.stats().sequence_gaps, static_cast<std::uint64_t>(corrupted));
}

TEST(StreamDecoder, TruncatedFrameThenGoodFrame) {
  StreamDecoder d;
  auto a = probe::encode_data(sample_frame(0));
  a.resize(20);  // the line dropped the rest
  const auto b = probe::encode_data(sample_frame(1));
  d.feed(a);
  d.feed(b);
  auto p = d.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(probe::decode_data(*p), sample_frame(1));
  EXPECT_GE(d.stats().crc_errors, 1u);
}

TEST(StreamDecoder, SequenceGapsAndWrap) {
  StreamDecoder d;
  for (std::uint32_t s : {0xFFFFFFFEu, 0xFFFFFFFFu, 0u, 1u, 5u, 6u}) d.feed(probe::encode_data(sample_frame(s)));
  int n = 0;
  while (d.next()) ++n;
  EXPECT_EQ(n, 6);
  EXPECT_EQ(d.stats().sequence_gaps, 1u);
  EXPECT_EQ(d.stats().frames_missing, 3u);
  d.reset_sequence();
  d.feed(probe::encode_data(sample_frame(100)));
  EXPECT_TRUE(d.next());
  EXPECT_EQ(d.stats().sequence_gaps, 1u);
}

TEST(StreamDecoder, WrongLengthDataFrameIsMalformed) {
  StreamDecoder d;
  const std::uint8_t payload[10] = {};
  d.feed(probe::encode_packet(probe::Type::Data, payload));
  d.feed(probe::encode_data(sample_frame(9)));
  auto p = d.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(probe::decode_data(*p), sample_frame(9));
  EXPECT_EQ(d.stats().malformed, 1u);
}

// ------------------------------------------------------------------ attitude frames (type 0x02)
probe::AttitudeFrame sample_attitude(std::uint32_t seq) {
  probe::AttitudeFrame a;
  a.sequence = seq;
  a.time_us = 100000ull * (seq + 1ull);
  a.frames = 1200;
  a.status = probe::attitude_status::kNearVertical;
  a.inclination_udeg = 180'000'000;
  a.azimuth_udeg = 359'999'999;
  a.toolface_udeg = 0;
  a.gyro_toolface_udeg = 123'456'789;
  a.specific_force_ug = {-1, 1'000'000, -2'000'000'000};
  a.rate_1e4_deg_per_h = {150'400, -7, 2'147'483'647};
  return a;
}

TEST(AttitudeFrame, FixedLayout) {
  probe::AttitudeFrame a = sample_attitude(0x01020304);
  a.time_us = 0x1122334455667788ull;
  const auto bytes = probe::encode_attitude(a);
  ASSERT_EQ(bytes.size(), probe::kHeaderSize + probe::kAttitudePayloadSize + probe::kTrailerSize);
  EXPECT_EQ(bytes[2], 0x02);
  EXPECT_EQ(bytes[3], 56);
  EXPECT_EQ(bytes[4], 0x04);   // sequence, little-endian
  EXPECT_EQ(bytes[8], 0x88);   // time
  EXPECT_EQ(bytes[16], 1200 & 0xFF);  // frames at offset 12
  EXPECT_EQ(bytes[17], 1200 >> 8);
  EXPECT_EQ(bytes[18], 0x08);  // status at 14
  // inclination 180 000 000 = 0x0ABA9500 at offset 16
  EXPECT_EQ(bytes[20], 0x00);
  EXPECT_EQ(bytes[21], 0x95);
  EXPECT_EQ(bytes[22], 0xBA);
  EXPECT_EQ(bytes[23], 0x0A);
  EXPECT_EQ(bytes[36], 0xFF);  // specific force x = −1 at offset 32
  EXPECT_EQ(bytes[39], 0xFF);
  const std::uint16_t crc = probe::crc16(std::span(bytes).subspan(2, 58));
  EXPECT_EQ(bytes[60], crc & 0xFF);
  EXPECT_EQ(bytes[61], crc >> 8);
}

TEST(AttitudeFrame, RoundTripInterleavedWithDataFrames) {
  std::mt19937_64 rng(12);
  StreamDecoder d;
  std::vector<probe::AttitudeFrame> sent;
  for (int k = 0; k < 200; ++k) {
    probe::AttitudeFrame a;
    a.sequence = static_cast<std::uint32_t>(rng());
    a.time_us = rng();
    a.frames = static_cast<std::uint16_t>(1 + rng() % 65535);
    a.status = static_cast<std::uint16_t>(rng() % 32) & ~probe::attitude_status::kNoEstimate;
    a.inclination_udeg = static_cast<std::int32_t>(rng() % 180'000'001);
    a.azimuth_udeg = static_cast<std::int32_t>(rng() % 360'000'000);
    a.toolface_udeg = static_cast<std::int32_t>(rng() % 360'000'000);
    a.gyro_toolface_udeg = static_cast<std::int32_t>(rng() % 360'000'000);
    for (auto& v : a.specific_force_ug) v = static_cast<std::int32_t>(rng());
    for (auto& v : a.rate_1e4_deg_per_h) v = static_cast<std::int32_t>(rng());
    sent.push_back(a);
    d.feed(probe::encode_data(sample_frame(static_cast<std::uint32_t>(k))));
    d.feed(probe::encode_attitude(a));
  }
  probe::AttitudeFrame none;  // what a probe without a valid coefficient file sends
  none.sequence = 7;
  none.time_us = 800000;
  none.status = probe::attitude_status::kNoCoefficients;
  sent.push_back(none);
  d.feed(probe::encode_attitude(none));
  std::size_t data = 0, k = 0;
  while (auto p = d.next()) {
    if (probe::decode_data(*p)) {
      ++data;
      continue;
    }
    const auto a = probe::decode_attitude(*p);
    ASSERT_TRUE(a);
    ASSERT_LT(k, sent.size());
    EXPECT_EQ(*a, sent[k++]);
  }
  EXPECT_EQ(data, 200u);
  EXPECT_EQ(k, sent.size());
  EXPECT_EQ(d.stats().attitude_frames, sent.size());
  EXPECT_EQ(d.stats().attitude_refused, 0u);
  EXPECT_EQ(d.stats().sequence_gaps, 0u);  // attitude frames are not data frames
  EXPECT_EQ(d.stats().data_frames, 200u);
}

TEST(AttitudeFrame, RefusedWhenMalformedOrOutOfRange) {
  const auto good = sample_attitude(5);
  auto refused = [](const probe::AttitudeFrame& a) {
    StreamDecoder d;
    d.feed(probe::encode_attitude(a));
    d.feed(probe::encode_data(sample_frame(6)));  // the next packet is still found
    const auto p = d.next();
    EXPECT_TRUE(p && probe::decode_data(*p));
    return d.stats().attitude_refused == 1 && d.stats().attitude_frames == 0;
  };
  {
    StreamDecoder d;
    d.feed(probe::encode_attitude(good));
    const auto p = d.next();
    ASSERT_TRUE(p);
    ASSERT_TRUE(probe::decode_attitude(*p));
    probe::Packet shorter = *p;
    shorter.payload.pop_back();
    EXPECT_FALSE(probe::decode_attitude(shorter));
    probe::Packet as_data = *p;
    as_data.type = static_cast<std::uint8_t>(probe::Type::Data);
    EXPECT_FALSE(probe::decode_attitude(as_data));
    EXPECT_FALSE(probe::decode_data(*p));  // nor is an attitude frame a data frame
  }
  // The good frame with one thing wrong.
  using Spoil = std::function<void(probe::AttitudeFrame&)>;
  const std::vector<std::pair<const char*, Spoil>> spoilt = {
      {"inclination above 180°", [](probe::AttitudeFrame& a) { a.inclination_udeg = 180'000'001; }},
      {"negative inclination", [](probe::AttitudeFrame& a) { a.inclination_udeg = -1; }},
      {"azimuth of a whole turn", [](probe::AttitudeFrame& a) { a.azimuth_udeg = 360'000'000; }},
      {"negative toolface", [](probe::AttitudeFrame& a) { a.toolface_udeg = -5; }},
      {"gyro toolface beyond a turn", [](probe::AttitudeFrame& a) { a.gyro_toolface_udeg = 400'000'000; }},
      {"reserved status bit 5", [](probe::AttitudeFrame& a) { a.status = 0x0020; }},
      {"an estimate over no frames", [](probe::AttitudeFrame& a) { a.frames = 0; }},
      {"no coefficient file, yet numbers",
       [](probe::AttitudeFrame& a) {
         a.status = probe::attitude_status::kNoCoefficients;
         a.frames = 0;
       }},
      {"moving: no estimate, yet a frame count",
       [](probe::AttitudeFrame& a) {
         a.status = probe::attitude_status::kMoving;
         a.inclination_udeg = a.azimuth_udeg = a.toolface_udeg = a.gyro_toolface_udeg = 0;
         a.specific_force_ug = a.rate_1e4_deg_per_h = {0, 0, 0};
       }},
  };
  for (const auto& [what, spoil] : spoilt) {
    auto a = good;
    spoil(a);
    EXPECT_TRUE(refused(a)) << what;
  }
  // A wrong length with a good CRC.
  StreamDecoder d;
  const std::uint8_t payload[55] = {};
  d.feed(probe::encode_packet(probe::Type::Attitude, payload));
  EXPECT_FALSE(d.next());
  EXPECT_EQ(d.stats().attitude_refused, 1u);
  EXPECT_EQ(d.stats().malformed, 0u);  // not a data frame: the link's data health is untouched
}

// The wire's rounding: angles to the nearest µdeg (a full turn wraps to 0, the inclination is
// clamped to [0, 180°]), the specific force to µg, the rate to 1e-4 °/h.
TEST(AttitudeFrame, MakeRoundsToTheWiresResolution) {
  constexpr double deg = 3.14159265358979323846 / 180.0;
  const auto a = probe::make_attitude_frame(3, 400000, 10, 0, 30.0000004 * deg, 359.9999996 * deg, -90.0000006 * deg,
                                            720.0000014 * deg, {9.80665e-6 * 2.5, -9.80665, 0.0},
                                            {1e-4 * deg / 3600.0 * 0.49, -15.0 * deg / 3600.0, 0.0});
  EXPECT_EQ(a.inclination_udeg, 30'000'000);
  EXPECT_EQ(a.azimuth_udeg, 0);
  EXPECT_EQ(a.toolface_udeg, 269'999'999);
  EXPECT_EQ(a.gyro_toolface_udeg, 1);
  EXPECT_EQ(a.specific_force_ug[0], 2);  // 2.5 rounds to even
  EXPECT_EQ(a.specific_force_ug[1], -1'000'000);
  EXPECT_EQ(a.rate_1e4_deg_per_h[0], 0);
  EXPECT_EQ(a.rate_1e4_deg_per_h[1], -150'000);
  EXPECT_EQ(probe::make_attitude_frame(0, 1, 1, 0, 180.2 * deg, 0, 0, 0, {}, {}).inclination_udeg, 180'000'000);
  EXPECT_NEAR(probe::udeg_to_rad(90'000'000), 90.0 * deg, 1e-15);
  EXPECT_THROW(probe::make_attitude_frame(0, 1, 1, 0, std::nan(""), 0, 0, 0, {}, {}), std::invalid_argument);
  EXPECT_THROW(probe::make_attitude_frame(0, 1, 1, 0, 0, 0, 0, 0, {1e6, 0, 0}, {}), std::invalid_argument);
}

}  // namespace
}  // namespace fogcal::wire
