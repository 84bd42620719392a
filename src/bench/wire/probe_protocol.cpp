#include "fogcal/wire/probe_protocol.hpp"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <numbers>
#include <stdexcept>

namespace fogcal::wire::probe {

std::uint16_t crc16(std::span<const std::uint8_t> bytes, std::uint16_t crc) {
  for (std::uint8_t b : bytes) {
    crc = static_cast<std::uint16_t>(crc ^ (static_cast<std::uint16_t>(b) << 8));
    for (int i = 0; i < 8; ++i)
      crc = static_cast<std::uint16_t>((crc & 0x8000u) ? (crc << 1) ^ 0x1021u : (crc << 1));
  }
  return crc;
}

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
  // zlib's crc32 takes at most a uInt per call; the probe's files are far smaller, but be exact.
  uLong crc = ::crc32(0L, Z_NULL, 0);
  for (std::size_t at = 0; at < bytes.size();) {
    const std::size_t n = std::min<std::size_t>(bytes.size() - at, 1u << 30);
    crc = ::crc32(crc, bytes.data() + at, static_cast<uInt>(n));
    at += n;
  }
  return static_cast<std::uint32_t>(crc);
}

void put_u16(std::vector<std::uint8_t>& out, std::uint16_t v) {
  out.push_back(static_cast<std::uint8_t>(v & 0xFF));
  out.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_u32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
}
void put_u64(std::vector<std::uint8_t>& out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
}
void put_f64(std::vector<std::uint8_t>& out, double v) {  // IEEE 754 binary64, little-endian
  std::uint64_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  put_u64(out, bits);
}
std::uint16_t get_u16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t get_u32(const std::uint8_t* p) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
std::uint64_t get_u64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

double get_f64(const std::uint8_t* p) {
  const std::uint64_t bits = get_u64(p);
  double v = 0.0;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}

std::vector<std::uint8_t> encode_packet(std::uint8_t type, std::span<const std::uint8_t> payload) {
  if (payload.size() > kMaxPayload) throw std::length_error("probe packet payload over 255 bytes");
  std::vector<std::uint8_t> out;
  out.reserve(kHeaderSize + payload.size() + kTrailerSize);
  out.push_back(kSync0);
  out.push_back(kSync1);
  out.push_back(type);
  out.push_back(static_cast<std::uint8_t>(payload.size()));
  out.insert(out.end(), payload.begin(), payload.end());
  put_u16(out, crc16(std::span(out).subspan(2)));
  return out;
}

namespace {

/// A signed field as its two's-complement bits.
void put_i32(std::vector<std::uint8_t>& out, std::int32_t v) { put_u32(out, std::bit_cast<std::uint32_t>(v)); }

/// The start of a streamed frame's payload, a data or an attitude frame's: its sequence number,
/// then the probe's time (docs/probe-protocol.md), with room for the `size` bytes of the whole.
std::vector<std::uint8_t> stream_payload(std::size_t size, std::uint32_t sequence, std::uint64_t time_us) {
  std::vector<std::uint8_t> p;
  p.reserve(size);
  put_u32(p, sequence);
  put_u64(p, time_us);
  return p;
}

}  // namespace

std::vector<std::uint8_t> encode_data(const DataFrame& f) {
  std::vector<std::uint8_t> p = stream_payload(kDataPayloadSize, f.sequence, f.time_us);
  for (std::int32_t v : f.gyro) put_i32(p, v);
  for (std::int32_t v : f.accel) put_i32(p, v);
  put_u16(p, std::bit_cast<std::uint16_t>(f.gyro_temperature_cdeg));
  put_u16(p, std::bit_cast<std::uint16_t>(f.accel_temperature_cdeg));
  put_u16(p, f.status);
  return encode_packet(Type::Data, p);
}

std::optional<DataFrame> decode_data(const Packet& packet) {
  if (packet.type != static_cast<std::uint8_t>(Type::Data) || packet.payload.size() != kDataPayloadSize)
    return std::nullopt;
  const std::uint8_t* p = packet.payload.data();
  DataFrame f;
  f.sequence = get_u32(p);
  f.time_us = get_u64(p + 4);
  for (int i = 0; i < 3; ++i) f.gyro[i] = std::bit_cast<std::int32_t>(get_u32(p + 12 + 4 * i));
  for (int i = 0; i < 3; ++i) f.accel[i] = std::bit_cast<std::int32_t>(get_u32(p + 24 + 4 * i));
  f.gyro_temperature_cdeg = std::bit_cast<std::int16_t>(get_u16(p + 36));
  f.accel_temperature_cdeg = std::bit_cast<std::int16_t>(get_u16(p + 38));
  f.status = get_u16(p + 40);
  return f;
}

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kStandardGravity = 9.80665;                       // m/s² per g (µg = 1e-6 of it)
constexpr double kRadPerSTo1e4DegPerH = kRadToDeg * 3600.0 * 1e4;  // rad/s → 1e-4 °/h

std::int32_t whole(double v, const char* what) {
  const double r = std::nearbyint(v);
  if (!std::isfinite(r) || r < -2147483648.0 || r > 2147483647.0)
    throw std::invalid_argument(std::string("attitude frame: ") + what + " is not finite or beyond its field");
  return static_cast<std::int32_t>(r);
}

/// A turning angle (rad) as whole µdeg in [0, 360e6): rounded, then wrapped (360e6 is 0).
std::int32_t turn_udeg(double rad, const char* what) {
  if (!std::isfinite(rad)) throw std::invalid_argument(std::string("attitude frame: ") + what + " is not finite");
  const double turns = rad / (2.0 * std::numbers::pi);
  auto u = static_cast<std::int64_t>(std::nearbyint((turns - std::floor(turns)) * kMicroDegreesPerTurn));
  u %= kMicroDegreesPerTurn;
  if (u < 0) u += kMicroDegreesPerTurn;
  return static_cast<std::int32_t>(u);
}

}  // namespace

double udeg_to_rad(std::int32_t udeg) { return static_cast<double>(udeg) * 1e-6 / kRadToDeg; }

AttitudeFrame make_attitude_frame(std::uint32_t sequence, std::uint64_t time_us, std::uint16_t frames, std::uint16_t status,
                                  double inclination, double azimuth, double toolface, double gyro_toolface,
                                  const std::array<double, 3>& specific_force, const std::array<double, 3>& rate) {
  AttitudeFrame a;
  a.sequence = sequence;
  a.time_us = time_us;
  a.frames = frames;
  a.status = status;
  if (!std::isfinite(inclination)) throw std::invalid_argument("attitude frame: inclination is not finite");
  a.inclination_udeg = whole(std::clamp(inclination * kRadToDeg, 0.0, 180.0) * 1e6, "inclination");
  a.azimuth_udeg = turn_udeg(azimuth, "azimuth");
  a.toolface_udeg = turn_udeg(toolface, "toolface");
  a.gyro_toolface_udeg = turn_udeg(gyro_toolface, "gyro toolface");
  for (std::size_t i = 0; i < 3; ++i) {
    a.specific_force_ug[i] = whole(specific_force[i] / kStandardGravity * 1e6, "specific force");
    a.rate_1e4_deg_per_h[i] = whole(rate[i] * kRadPerSTo1e4DegPerH, "rate");
  }
  return a;
}

std::vector<std::uint8_t> encode_attitude(const AttitudeFrame& a) {
  std::vector<std::uint8_t> p = stream_payload(kAttitudePayloadSize, a.sequence, a.time_us);
  put_u16(p, a.frames);
  put_u16(p, a.status);
  for (std::int32_t v : {a.inclination_udeg, a.azimuth_udeg, a.toolface_udeg, a.gyro_toolface_udeg}) put_i32(p, v);
  for (std::int32_t v : a.specific_force_ug) put_i32(p, v);
  for (std::int32_t v : a.rate_1e4_deg_per_h) put_i32(p, v);
  return encode_packet(Type::Attitude, p);
}

std::optional<AttitudeFrame> decode_attitude(const Packet& packet) {
  if (packet.type != static_cast<std::uint8_t>(Type::Attitude) || packet.payload.size() != kAttitudePayloadSize)
    return std::nullopt;
  const std::uint8_t* p = packet.payload.data();
  auto i32 = [&](std::size_t at) { return std::bit_cast<std::int32_t>(get_u32(p + at)); };
  AttitudeFrame a;
  a.sequence = get_u32(p);
  a.time_us = get_u64(p + 4);
  a.frames = get_u16(p + 12);
  a.status = get_u16(p + 14);
  a.inclination_udeg = i32(16);
  a.azimuth_udeg = i32(20);
  a.toolface_udeg = i32(24);
  a.gyro_toolface_udeg = i32(28);
  for (std::size_t i = 0; i < 3; ++i) a.specific_force_ug[i] = i32(32 + 4 * i);
  for (std::size_t i = 0; i < 3; ++i) a.rate_1e4_deg_per_h[i] = i32(44 + 4 * i);
  if (a.status & ~attitude_status::kKnown) return std::nullopt;
  if (a.status & attitude_status::kNoEstimate) {
    if (!std::all_of(packet.payload.begin() + 16, packet.payload.end(), [](std::uint8_t b) { return b == 0; }) || a.frames != 0)
      return std::nullopt;
    return a;
  }
  if (a.frames == 0) return std::nullopt;
  if (a.inclination_udeg < 0 || a.inclination_udeg > 180'000'000) return std::nullopt;
  for (std::int32_t v : {a.azimuth_udeg, a.toolface_udeg, a.gyro_toolface_udeg})
    if (v < 0 || v >= kMicroDegreesPerTurn) return std::nullopt;
  return a;
}

std::vector<std::uint8_t> encode_identity(const Identity& id) {
  if (id.serial_number.size() > kIdentityTextMax || id.firmware.size() > kIdentityTextMax)
    throw std::length_error("probe identity strings are limited to 64 bytes");
  std::vector<std::uint8_t> p;
  p.push_back(id.protocol_version);
  put_u16(p, id.base_rate_hz);
  put_u16(p, id.sample_rate_hz);
  p.push_back(static_cast<std::uint8_t>(id.serial_number.size()));
  p.insert(p.end(), id.serial_number.begin(), id.serial_number.end());
  p.push_back(static_cast<std::uint8_t>(id.firmware.size()));
  p.insert(p.end(), id.firmware.begin(), id.firmware.end());
  if (id.protocol_minor >= 1) {  // protocol 1.1: the minor, then the stored coefficient file
    const StoredCoefficientFile f = id.coefficient_file.value_or(StoredCoefficientFile{});
    p.push_back(id.protocol_minor);
    p.push_back(f.valid ? 1 : 0);
    put_u32(p, f.length);
    put_u32(p, f.crc32);
    put_u16(p, f.image_major);
    put_u16(p, f.image_minor);
    p.insert(p.end(), f.source_sha256.begin(), f.source_sha256.end());
  }
  if (id.protocol_minor >= 2) {  // protocol 1.2: the probe type
    const ReportedProbeType t = id.probe_type.value_or(ReportedProbeType{});
    p.push_back(t.known ? 1 : 0);
    for (double v : t.gyro_counts_per_rad) put_f64(p, t.known ? v : 0.0);
    for (double v : t.accel_counts_per_m_per_s2_s) put_f64(p, t.known ? v : 0.0);
    for (std::uint8_t a : t.gyro_axes) p.push_back(t.known ? a : 0);
    for (std::uint8_t a : t.accel_axes) p.push_back(t.known ? a : 0);
    put_f64(p, t.known ? t.temperature_degc_per_count : 0.0);
    put_f64(p, t.known ? t.temperature_offset_degc : 0.0);
  }
  if (p.size() > kMaxPayload) throw std::length_error("probe identity longer than a packet's 255 bytes");
  return encode_packet(Type::Identity, p);
}

std::optional<Identity> decode_identity(const Packet& packet) {
  if (packet.type != static_cast<std::uint8_t>(Type::Identity)) return std::nullopt;
  const auto& p = packet.payload;
  if (p.size() < 6) return std::nullopt;
  Identity id;
  id.protocol_version = p[0];
  id.base_rate_hz = get_u16(&p[1]);
  id.sample_rate_hz = get_u16(&p[3]);
  std::size_t at = 5;
  const std::size_t serial_len = p[at++];
  if (serial_len > kIdentityTextMax || at + serial_len + 1 > p.size()) return std::nullopt;
  id.serial_number.assign(p.begin() + static_cast<std::ptrdiff_t>(at),
                          p.begin() + static_cast<std::ptrdiff_t>(at + serial_len));
  at += serial_len;
  const std::size_t fw_len = p[at++];
  if (fw_len > kIdentityTextMax || at + fw_len > p.size()) return std::nullopt;
  id.firmware.assign(p.begin() + static_cast<std::ptrdiff_t>(at),
                     p.begin() + static_cast<std::ptrdiff_t>(at + fw_len));
  at += fw_len;
  if (at == p.size()) return id;  // protocol 1.0: nothing appended
  id.protocol_minor = p[at++];
  if (id.protocol_minor == 0) return std::nullopt;  // a 1.0 probe appends nothing
  if (at + kStoredCoefficientFileSize > p.size()) return std::nullopt;
  StoredCoefficientFile f;
  if (p[at] > 1) return std::nullopt;
  f.valid = p[at] == 1;
  f.length = get_u32(&p[at + 1]);
  f.crc32 = get_u32(&p[at + 5]);
  f.image_major = get_u16(&p[at + 9]);
  f.image_minor = get_u16(&p[at + 11]);
  std::copy_n(p.begin() + static_cast<std::ptrdiff_t>(at + 13), f.source_sha256.size(), f.source_sha256.begin());
  id.coefficient_file = f;
  at += kStoredCoefficientFileSize;
  if (id.protocol_minor < 2) return id;  // bytes after these: fields of a later minor, ignored
  if (at + kReportedProbeTypeSize > p.size()) return std::nullopt;
  ReportedProbeType t;
  if (p[at] > 1) return std::nullopt;
  t.known = p[at] == 1;
  const std::uint8_t* q = &p[at + 1];
  for (std::size_t c = 0; c < 3; ++c) t.gyro_counts_per_rad[c] = get_f64(q + 8 * c);
  for (std::size_t c = 0; c < 3; ++c) t.accel_counts_per_m_per_s2_s[c] = get_f64(q + 24 + 8 * c);
  for (std::size_t c = 0; c < 3; ++c) t.gyro_axes[c] = q[48 + c];
  for (std::size_t c = 0; c < 3; ++c) t.accel_axes[c] = q[51 + c];
  t.temperature_degc_per_count = get_f64(q + 54);
  t.temperature_offset_degc = get_f64(q + 62);
  if (t.known) {  // what a type can be: positive finite scales, axes 0–2 and the sign bit only
    for (double v : t.gyro_counts_per_rad)
      if (!(std::isfinite(v) && v > 0.0)) return std::nullopt;
    for (double v : t.accel_counts_per_m_per_s2_s)
      if (!(std::isfinite(v) && v > 0.0)) return std::nullopt;
    for (const auto* axes : {&t.gyro_axes, &t.accel_axes})
      for (std::uint8_t a : *axes)
        if ((a & ~(kChannelAxisMask | kChannelNegative)) != 0 || (a & kChannelAxisMask) > 2) return std::nullopt;
    if (!std::isfinite(t.temperature_degc_per_count) || t.temperature_degc_per_count == 0.0 ||
        !std::isfinite(t.temperature_offset_degc))
      return std::nullopt;
  } else {  // not known: sent as zeros
    for (std::size_t k = 1; k < kReportedProbeTypeSize; ++k)
      if (p[at + k] != 0) return std::nullopt;
  }
  id.probe_type = t;
  return id;  // bytes after these: fields of a later minor, ignored
}

std::vector<std::uint8_t> encode_ack(std::uint8_t command, Result result) {
  const std::uint8_t p[2] = {command, static_cast<std::uint8_t>(result)};
  return encode_packet(Type::Ack, p);
}

std::optional<Ack> decode_ack(const Packet& packet) {
  if (packet.type != static_cast<std::uint8_t>(Type::Ack) || packet.payload.size() != 2) return std::nullopt;
  if (packet.payload[1] > static_cast<std::uint8_t>(Result::BadCrc)) return std::nullopt;
  return Ack{packet.payload[0], static_cast<Result>(packet.payload[1])};
}

std::vector<std::uint8_t> encode_set_rate(std::uint16_t rate_hz) {
  std::vector<std::uint8_t> p;
  put_u16(p, rate_hz);
  return encode_packet(Type::SetRate, p);
}

std::vector<std::uint8_t> encode_coeff_write(std::uint32_t offset, std::span<const std::uint8_t> data) {
  if (data.size() > kCoeffChunkMax)
    throw std::length_error("coefficient chunk of " + std::to_string(data.size()) + " bytes (at most " +
                            std::to_string(kCoeffChunkMax) + ")");
  std::vector<std::uint8_t> p;
  put_u32(p, offset);
  p.insert(p.end(), data.begin(), data.end());
  return encode_packet(Type::CoeffWrite, p);
}

std::vector<std::uint8_t> encode_coeff_commit(std::uint32_t length, std::uint32_t crc) {
  std::vector<std::uint8_t> p;
  put_u32(p, length);
  put_u32(p, crc);
  return encode_packet(Type::CoeffCommit, p);
}

std::vector<std::uint8_t> encode_coeff_read(std::uint32_t offset, std::uint8_t count) {
  std::vector<std::uint8_t> p;
  put_u32(p, offset);
  p.push_back(count);
  return encode_packet(Type::CoeffRead, p);
}

std::vector<std::uint8_t> encode_coeff_data(const CoeffData& data) {
  if (data.bytes.size() > kCoeffChunkMax)
    throw std::length_error("coefficient chunk of " + std::to_string(data.bytes.size()) + " bytes (at most " +
                            std::to_string(kCoeffChunkMax) + ")");
  std::vector<std::uint8_t> p;
  put_u32(p, data.offset);
  p.insert(p.end(), data.bytes.begin(), data.bytes.end());
  return encode_packet(Type::CoeffData, p);
}

std::optional<CoeffData> decode_coeff_data(const Packet& packet) {
  if (packet.type != static_cast<std::uint8_t>(Type::CoeffData) || packet.payload.size() < 4) return std::nullopt;
  CoeffData d;
  d.offset = get_u32(packet.payload.data());
  d.bytes.assign(packet.payload.begin() + 4, packet.payload.end());
  return d;
}

void StreamDecoder::feed(std::span<const std::uint8_t> bytes) {
  if (start_ > 0 && start_ >= buffer_.size() / 2) {  // compact now and then, amortised O(1)
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(start_));
    start_ = 0;
  }
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

std::optional<Packet> StreamDecoder::next() {
  for (;;) {
    // Find a sync pattern.
    std::size_t i = start_;
    while (i + 1 < buffer_.size() && !(buffer_[i] == kSync0 && buffer_[i + 1] == kSync1)) ++i;
    if (i + 1 >= buffer_.size() && !(i < buffer_.size() && buffer_[i] == kSync0)) i = buffer_.size();
    stats_.bytes_discarded += i - start_;
    start_ = i;
    if (buffer_.size() - start_ < kHeaderSize) return std::nullopt;
    const std::size_t length = buffer_[start_ + 3];
    const std::size_t total = kHeaderSize + length + kTrailerSize;
    if (buffer_.size() - start_ < total) return std::nullopt;
    const std::span<const std::uint8_t> covered(buffer_.data() + start_ + 2, 2 + length);
    const std::uint16_t crc = get_u16(buffer_.data() + start_ + kHeaderSize + length);
    if (crc16(covered) != crc) {
      ++stats_.crc_errors;
      ++start_;  // drop one byte: the next sync may start inside this candidate
      ++stats_.bytes_discarded;
      continue;
    }
    Packet packet;
    packet.type = buffer_[start_ + 2];
    packet.payload.assign(buffer_.begin() + static_cast<std::ptrdiff_t>(start_ + kHeaderSize),
                          buffer_.begin() + static_cast<std::ptrdiff_t>(start_ + kHeaderSize + length));
    start_ += total;
    ++stats_.packets;
    if (packet.type == static_cast<std::uint8_t>(Type::Data)) {
      const auto frame = decode_data(packet);
      if (!frame) {
        ++stats_.malformed;
        continue;
      }
      ++stats_.data_frames;
      if (have_sequence_) {
        const std::uint32_t expected = last_sequence_ + 1u;
        if (frame->sequence != expected) {
          ++stats_.sequence_gaps;
          const std::uint32_t skipped = frame->sequence - expected;
          if (skipped < 0x80000000u) stats_.frames_missing += skipped;
        }
      }
      have_sequence_ = true;
      last_sequence_ = frame->sequence;
    } else if (packet.type == static_cast<std::uint8_t>(Type::Attitude)) {
      if (!decode_attitude(packet)) {
        ++stats_.attitude_refused;
        continue;
      }
      ++stats_.attitude_frames;
    }
    return packet;
  }
}

}  // namespace fogcal::wire::probe
