#pragma once
// The probe's serial protocol, docs/probe-protocol.md: framed packets with a CRC, streamed data
// frames and host commands. One codec for the application, the simulator and the tests.
//
//   0xA5 0x5A | type u8 | length u8 | payload (length bytes) | CRC-16 u16 (little-endian)
//
// The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) over type,
// length and payload. Every multi-byte field is little-endian.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace fogcal::wire::probe {

inline constexpr std::uint8_t kSync0 = 0xA5;
inline constexpr std::uint8_t kSync1 = 0x5A;
inline constexpr std::size_t kHeaderSize = 4;   // sync, sync, type, length
inline constexpr std::size_t kTrailerSize = 2;  // CRC
inline constexpr std::size_t kMaxPayload = 255;
inline constexpr std::uint8_t kProtocolVersion = 1;

enum class Type : std::uint8_t {
  // probe -> host
  Data = 0x01,
  Attitude = 0x02,     // the probe's own corrected attitude over its averaging window
  Ack = 0x80,          // u8 command type, u8 Result
  Identity = 0x90,     // reply to Identify
  CoeffData = 0xA2,    // reply to CoeffRead: u32 offset, bytes
  // host -> probe
  Identify = 0x10,
  StartStream = 0x11,
  StopStream = 0x12,
  SetRate = 0x13,      // u16 output rate, Hz
  CoeffWrite = 0x20,   // u32 offset, bytes (at most kCoeffChunkMax)
  CoeffCommit = 0x21,  // u32 total length, u32 CRC-32 of the file
  CoeffRead = 0x22,    // u32 offset, u8 count
};

enum class Result : std::uint8_t { Ok = 0, BadLength = 1, BadValue = 2, Unsupported = 3, Busy = 4, BadCrc = 5 };

/// CRC-16/CCITT-FALSE; crc16("123456789") == 0x29B1.
std::uint16_t crc16(std::span<const std::uint8_t> bytes, std::uint16_t crc = 0xFFFF);
/// CRC-32 (IEEE 802.3, reflected, init and xorout 0xFFFFFFFF): zlib's crc32;
/// crc32("123456789") == 0xCBF43926.
std::uint32_t crc32(std::span<const std::uint8_t> bytes);

struct Packet {
  std::uint8_t type = 0;
  std::vector<std::uint8_t> payload;
};

/// The whole packet on the wire. Throws std::length_error for a payload over 255 bytes.
std::vector<std::uint8_t> encode_packet(std::uint8_t type, std::span<const std::uint8_t> payload);
inline std::vector<std::uint8_t> encode_packet(Type type, std::span<const std::uint8_t> payload = {}) {
  return encode_packet(static_cast<std::uint8_t>(type), payload);
}

/// One streamed sample period: counts accumulated over the period (integers on the wire).
struct DataFrame {
  std::uint32_t sequence = 0;         // +1 per sample period, wraps at 2^32
  std::uint64_t time_us = 0;          // probe clock at the end of the period, µs
  std::array<std::int32_t, 3> gyro{};   // gyro counts in the period (x, y, z)
  std::array<std::int32_t, 3> accel{};  // accelerometer counts in the period
  std::int16_t gyro_temperature_cdeg = 0;   // 0.01 °C
  std::int16_t accel_temperature_cdeg = 0;  // 0.01 °C
  std::uint16_t status = 0;           // DataStatus bits
  bool operator==(const DataFrame&) const = default;

  /// The temperature channels in °C. The gyro block's is the one a point, a turn and the probe's
  /// own correction take (docs/probe-protocol.md); the block's, their mean, is what a soak follows.
  double gyro_temperature_degc() const { return 0.01 * gyro_temperature_cdeg; }
  double accel_temperature_degc() const { return 0.01 * accel_temperature_cdeg; }
  double block_temperature_degc() const { return 0.5 * (gyro_temperature_degc() + accel_temperature_degc()); }
};
inline constexpr std::size_t kDataPayloadSize = 42;

namespace data_status {
inline constexpr std::uint16_t kGyroOverrange = 1u << 0;
inline constexpr std::uint16_t kAccelOverrange = 1u << 1;
inline constexpr std::uint16_t kCoefficientsInvalid = 1u << 2;
}  // namespace data_status

std::vector<std::uint8_t> encode_data(const DataFrame& frame);
/// Refuses (nullopt) anything but a Data packet of exactly kDataPayloadSize bytes.
std::optional<DataFrame> decode_data(const Packet& packet);

inline constexpr std::size_t kIdentityTextMax = 64;  // bytes of the serial number, of the firmware

/// The probe's own attitude (docs/probe-protocol.md §Attitude frame): its stored coefficients
/// applied to its raw counts, averaged over a window of data frames at rest, as inclination,
/// azimuth (gyrocompassing), high-side toolface and gyro toolface. Angles on the wire are whole
/// µdeg (1e-6°, rounded to nearest), the mean specific force whole µg (9.80665e-6 m/s²), the
/// mean rate whole 1e-4 °/h; decode gives them back in those units (integers), and the helpers
/// below in SI.
struct AttitudeFrame {
  std::uint32_t sequence = 0;        // the data frame that ends the window
  std::uint64_t time_us = 0;         // its probe time (the end of the window), µs
  std::uint16_t frames = 0;          // data frames averaged (0: no estimate)
  std::uint16_t status = 0;          // AttitudeStatus bits
  std::int32_t inclination_udeg = 0;     // 0 … 180 000 000
  std::int32_t azimuth_udeg = 0;         // 0 … 359 999 999
  std::int32_t toolface_udeg = 0;        // high-side, 0 … 359 999 999
  std::int32_t gyro_toolface_udeg = 0;   // A + T, 0 … 359 999 999
  std::array<std::int32_t, 3> specific_force_ug{};      // mean over the window, body x, y, z
  std::array<std::int32_t, 3> rate_1e4_deg_per_h{};     // mean over the window, body x, y, z
  bool operator==(const AttitudeFrame&) const = default;
  /// The sequence number of the window's first data frame (sequence − frames + 1, modulo 2³²).
  std::uint32_t first_sequence() const { return sequence - frames + 1u; }
};
inline constexpr std::size_t kAttitudePayloadSize = 56;
inline constexpr std::int32_t kMicroDegreesPerTurn = 360'000'000;

namespace attitude_status {
inline constexpr std::uint16_t kNoCoefficients = 1u << 0;  // no valid coefficient file: frames 0, every field after status 0
inline constexpr std::uint16_t kMoving = 1u << 1;          // turning, or at rest for less than 1 s: frames 0, fields 0
inline constexpr std::uint16_t kWindowFilling = 1u << 2;   // fewer frames than the full window since the probe came to rest
inline constexpr std::uint16_t kNearVertical = 1u << 3;    // inclination below 1° (or above 179°): azimuth and toolface not defined
/// A frame of the window was outside the coefficient file's calibrated temperature range: its
/// temperature model was extrapolated (docs/coefficient-file.md §Temperature section).
inline constexpr std::uint16_t kOutsideCalibratedTemperature = 1u << 4;
inline constexpr std::uint16_t kKnown = kNoCoefficients | kMoving | kWindowFilling | kNearVertical | kOutsideCalibratedTemperature;
inline constexpr std::uint16_t kNoEstimate = kNoCoefficients | kMoving;
}  // namespace attitude_status

/// Angles in rad (wrapped into [0, 2π) for the three that turn; inclination clamped to [0, π])
/// and vectors in SI, rounded to the wire's resolution. Throws std::invalid_argument for a
/// non-finite value or a vector component beyond the field's range.
AttitudeFrame make_attitude_frame(std::uint32_t sequence, std::uint64_t time_us, std::uint16_t frames,
                                  std::uint16_t status, double inclination, double azimuth, double toolface,
                                  double gyro_toolface, const std::array<double, 3>& specific_force,
                                  const std::array<double, 3>& rate);
std::vector<std::uint8_t> encode_attitude(const AttitudeFrame& frame);
/// Refuses (nullopt) anything but an Attitude packet of exactly kAttitudePayloadSize bytes whose
/// fields are in range: angles within the ranges above, no reserved status bit; with kNoEstimate
/// bits frames 0 and every field after status 0, else frames ≥ 1.
std::optional<AttitudeFrame> decode_attitude(const Packet& packet);
/// A wire angle (µdeg) in rad.
double udeg_to_rad(std::int32_t udeg);

/// The protocol's minor version: 1 appends the stored coefficient file to the Identity reply,
/// 2 the probe's type (its channels' nominal scales and mapping, its temperature scale).
inline constexpr std::uint8_t kProtocolMinor = 2;

/// Which coefficient file the probe runs (Identity, protocol 1.1 and later).
struct StoredCoefficientFile {
  bool valid = false;                // a valid image for this probe is stored (status bit 2 clear)
  std::uint32_t length = 0;          // bytes of the stored file; 0: none
  std::uint32_t crc32 = 0;           // CRC-32 of the stored file (what CoeffCommit took); 0: none
  std::uint16_t image_major = 0;     // the image's format version (docs/coefficient-file.md)
  std::uint16_t image_minor = 0;
  std::array<std::uint8_t, 32> source_sha256{};  // content_sha256 of the JSON file it was made from
  bool operator==(const StoredCoefficientFile&) const = default;
};
inline constexpr std::size_t kStoredCoefficientFileSize = 45;  // its bytes in the Identity payload

/// A channel's probe axis as Identity 1.2 carries it: bits 0–1 the axis (0 x, 1 y, 2 z), bit 7
/// set: the channel counts positive along the negative axis; bits 2–6 are 0.
inline constexpr std::uint8_t kChannelAxisMask = 0x03;
inline constexpr std::uint8_t kChannelNegative = 0x80;

/// The probe's type as it reports it (Identity, protocol 1.2 and later; docs/probe-protocol.md):
/// per data-frame channel 0, 1, 2 its nominal scale and its probe axis, and the temperature
/// fields' scale. `known` false: the probe does not know its type (the fields are sent as 0).
struct ReportedProbeType {
  bool known = false;
  std::array<double, 3> gyro_counts_per_rad{};
  std::array<double, 3> accel_counts_per_m_per_s2_s{};
  std::array<std::uint8_t, 3> gyro_axes{};   // kChannelAxisMask / kChannelNegative
  std::array<std::uint8_t, 3> accel_axes{};
  double temperature_degc_per_count = 0.0;
  double temperature_offset_degc = 0.0;
  bool operator==(const ReportedProbeType&) const = default;
};
inline constexpr std::size_t kReportedProbeTypeSize = 71;  // its bytes in the Identity payload

struct Identity {
  std::uint8_t protocol_version = kProtocolVersion;
  std::uint16_t base_rate_hz = 0;     // internal sample rate; output rates divide it
  std::uint16_t sample_rate_hz = 0;   // current output rate
  std::string serial_number;          // ≤ kIdentityTextMax bytes
  std::string firmware;               // ≤ kIdentityTextMax bytes
  /// Appended fields (protocol 1.1 on; a 1.0 probe sends none and decodes as minor 0, no file).
  std::uint8_t protocol_minor = 0;
  std::optional<StoredCoefficientFile> coefficient_file;  // present from minor 1 on
  std::optional<ReportedProbeType> probe_type;            // present from minor 2 on
  bool operator==(const Identity&) const = default;
};
/// From minor 1 on, appends the minor and the stored file (an absent one is sent as "none");
/// from minor 2 on, the probe type (an absent one is sent as "not known").
/// Throws std::length_error for a string over kIdentityTextMax bytes.
std::vector<std::uint8_t> encode_identity(const Identity& identity);
/// Reads the 1.0 fields, and the appended ones when present; bytes after the fields it knows are
/// ignored (a later minor appends more). Refuses (nullopt) strings over kIdentityTextMax bytes.
std::optional<Identity> decode_identity(const Packet& packet);

struct Ack {
  std::uint8_t command = 0;
  Result result = Result::Ok;
};
std::vector<std::uint8_t> encode_ack(std::uint8_t command, Result result);
std::optional<Ack> decode_ack(const Packet& packet);

std::vector<std::uint8_t> encode_set_rate(std::uint16_t rate_hz);

// The coefficient file (docs/probe-protocol.md): written in chunks into the probe's staging
// buffer, committed with its length and CRC-32, read back in chunks from the committed file.
inline constexpr std::size_t kCoeffChunkMax = kMaxPayload - 4;  // 251 data bytes per packet
inline constexpr std::uint32_t kCoeffFileMax = 65536;           // the probe's file capacity, bytes
/// Throws std::length_error for more than kCoeffChunkMax bytes.
std::vector<std::uint8_t> encode_coeff_write(std::uint32_t offset, std::span<const std::uint8_t> data);
std::vector<std::uint8_t> encode_coeff_commit(std::uint32_t length, std::uint32_t crc);
std::vector<std::uint8_t> encode_coeff_read(std::uint32_t offset, std::uint8_t count);
struct CoeffData {
  std::uint32_t offset = 0;
  std::vector<std::uint8_t> bytes;  // fewer than asked (or none) at the end of the file
  bool operator==(const CoeffData&) const = default;
};
std::vector<std::uint8_t> encode_coeff_data(const CoeffData& data);
/// Refuses (nullopt) anything but a CoeffData packet of 4 to 255 bytes.
std::optional<CoeffData> decode_coeff_data(const Packet& packet);

// Little-endian field helpers.
void put_u16(std::vector<std::uint8_t>& out, std::uint16_t v);
void put_u32(std::vector<std::uint8_t>& out, std::uint32_t v);
void put_u64(std::vector<std::uint8_t>& out, std::uint64_t v);
std::uint16_t get_u16(const std::uint8_t* p);
std::uint32_t get_u32(const std::uint8_t* p);
std::uint64_t get_u64(const std::uint8_t* p);
void put_f64(std::vector<std::uint8_t>& out, double v);  // IEEE 754 binary64, little-endian
double get_f64(const std::uint8_t* p);

struct DecoderStats {
  std::uint64_t packets = 0;          // packets with a good CRC
  std::uint64_t data_frames = 0;      // well-formed data frames among them
  std::uint64_t crc_errors = 0;       // candidate packets whose CRC failed
  std::uint64_t malformed = 0;        // good CRC but a data frame of the wrong length
  std::uint64_t bytes_discarded = 0;  // bytes skipped while searching for a sync
  std::uint64_t sequence_gaps = 0;    // data frames whose sequence was not the previous + 1
  std::uint64_t frames_missing = 0;   // sample periods lost in forward gaps
  std::uint64_t attitude_frames = 0;  // well-formed attitude frames (type 0x02)
  std::uint64_t attitude_refused = 0; // attitude packets with a good CRC that decode_attitude refuses
};

/// Streaming decoder: feed it bytes as they arrive, take packets out. After garbage, a bad CRC
/// or a truncated packet it resynchronises on the next sync pattern, dropping one byte at a
/// time so that a good packet right after a bad one is never lost. Corrupted packets are
/// counted, never returned.
class StreamDecoder {
 public:
  void feed(std::span<const std::uint8_t> bytes);
  std::optional<Packet> next();
  /// Forget the last sequence number (after StartStream, or after a reconnect).
  void reset_sequence() { have_sequence_ = false; }
  const DecoderStats& stats() const { return stats_; }
  std::size_t buffered() const { return buffer_.size() - start_; }

 private:
  std::vector<std::uint8_t> buffer_;
  std::size_t start_ = 0;
  DecoderStats stats_;
  bool have_sequence_ = false;
  std::uint32_t last_sequence_ = 0;
};

}  // namespace fogcal::wire::probe
