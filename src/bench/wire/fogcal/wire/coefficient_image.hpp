#pragma once
// The coefficient image: the binary file the probe stores and applies (docs/coefficient-file.md
// §The firmware image). Generated from the JSON master file, never edited by hand; decoded with
// this same code by the application (`fogcal inspect`, `fogcal upload`) and by fogcal-sim's probe.
//
//   header (H bytes: magic "FGCI", major.minor, lengths, CRC-32, probe serial, source hash,
//           run, time)
//   payload (P bytes: the correction, IEEE 754 binary64)
//
// The CRC-32 (zlib's crc32) covers the whole image with its own 4 bytes taken as zero. (It sits
// in the header, not at the end: a CRC appended to what it covers would make the CRC-32 of every
// whole image the same constant, 0x2144DF1C, and CoeffCommit's CRC would no longer tell files
// apart.)
//
// Everything little-endian. A newer minor only appends fields to the header or the payload (H
// and P grow); a decoder reads the fields it knows and skips the rest. An unknown major is
// refused. No Eigen here: plain arrays, so that firmware-like code (the simulated probe) links it.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace fogcal::wire::coeff {

inline constexpr std::array<std::uint8_t, 4> kMagic = {'F', 'G', 'C', 'I'};
inline constexpr std::uint16_t kMajor = 1;
inline constexpr std::uint16_t kMinor = 1;  // 1.1: the temperature model (written only when there is one)
inline constexpr std::size_t kFixedSize = 20;     // magic, major, minor, H, flags, P, CRC: read first
inline constexpr std::size_t kCrcOffset = 16;     // the CRC-32 field
inline constexpr std::size_t kHeaderSize = 136;   // H of version 1.0
inline constexpr std::size_t kPayloadSize = 288;  // P of version 1.0
inline constexpr std::size_t kTemperatureSize = 320;  // the temperature section 1.1 appends to the payload
inline constexpr std::size_t kSerialMax = 64;
inline constexpr std::size_t kImageMax = 65536;   // the probe's store (wire::probe::kCoeffFileMax)

namespace flags {
/// The calibration's fit flagged observations beyond 4σ and the operator accepted them
/// (`fogcal export --accept-flagged`).
inline constexpr std::uint16_t kFlaggedAccepted = 1u << 0;
/// The payload carries the temperature section (format ≥ 1.1). Set by encode from
/// Correction::temperature; a 1.0 reader ignores it and applies the coefficients at T0.
inline constexpr std::uint16_t kTemperatureModel = 1u << 1;
}  // namespace flags

/// The temperature model as the probe applies it (format 1.1, docs/coefficient-file.md
/// §Temperature section). With dt = T − T0 (T the block temperature, °C) and, for axis j,
/// poly(c, dt) = c[3j]·dt + c[3j+1]·dt² + c[3j+2]·dt³:
///   r_a = 1 + poly(accel_scale, dt),   r_g = 1 + poly(gyro_scale, dt)   (scale at T over scale at T0)
///   k0(T) = r_a ∘ (k0 + poly(accel_bias, dt)),   A(T) = A · diag(1 / r_a)
///   Kg(T) = Kg ∘ r_g,                            d0(T) = d0 + poly(gyro_bias, dt)
/// (Correction's k0, A, Kg, d0 are those at T0; Dg and G do not depend on temperature).
struct TemperatureCorrection {
  double reference_temperature = 25.0;  // T0, °C
  double min_temperature = 25.0;        // the calibrated range, °C: outside it attitude frames are flagged
  double max_temperature = 25.0;
  std::array<double, 9> accel_bias{};   // counts/s per °C^k (at T0's scale)
  std::array<double, 9> accel_scale{};  // per °C^k (relative)
  std::array<double, 9> gyro_bias{};    // rad/s per °C^k
  std::array<double, 9> gyro_scale{};   // per °C^k (relative)
  bool operator==(const TemperatureCorrection&) const = default;
};

/// What the probe applies to each sample, in this order (docs/coefficient-file.md §Correction):
///   n_a = N_a / T,  n_g = N_g / T          counts over the sample period T → count rates
///   f = A · (n_a − k0)                     specific force, m/s²
///   ω = G · (n_g ⊘ Kg − d0 − Dg · f)       angular rate, rad/s
/// Matrices row-major: m[3 * row + column].
struct Correction {
  std::array<double, 3> accel_bias{};           // k0, counts/s
  std::array<double, 9> accel_matrix{};         // A = (diag(Ka)·Ua)⁻¹, m/s² per count/s
  std::array<double, 3> gyro_scale{};           // Kg, counts per rad
  std::array<double, 3> gyro_bias{};            // d0, rad/s
  std::array<double, 9> gyro_g_sensitivity{};   // Dg, rad/s per m/s²
  std::array<double, 9> gyro_axis_matrix{};     // G = Ug⁻¹, dimensionless
  std::optional<TemperatureCorrection> temperature;  // none: the same at every temperature
  bool operator==(const Correction&) const = default;
};

/// The correction at block temperature `degc` by the temperature section's equations (without
/// one: `c` itself); its `temperature` is kept.
Correction at_temperature(const Correction& c, double degc);
/// Whether `degc` lies in the calibrated range (always, without a temperature section).
bool within_calibrated_range(const Correction& c, double degc);

/// Corrected specific force (m/s²) and angular rate (rad/s) in the body frame from one sample's
/// count rates (counts/s), by the equations above: the reference of what firmware computes.
struct CorrectedSample {
  std::array<double, 3> specific_force{};
  std::array<double, 3> rate{};
};
CorrectedSample apply(const Correction& c, const std::array<double, 3>& accel_counts_per_s,
                      const std::array<double, 3>& gyro_counts_per_s);

struct Image {
  std::uint16_t major = kMajor;                   // as decoded; encode writes 1.0, or 1.1 with a temperature section
  std::uint16_t minor = 0;
  std::uint16_t flags = 0;                        // coeff::flags
  std::string probe_serial;                       // 1–64 bytes, as the probe's Identity reports it
  std::array<std::uint8_t, 32> source_sha256{};   // content_sha256 of the JSON master file
  std::int64_t run_id = 0;                        // the run in the bench's run store
  std::int64_t created_unix_s = 0;                // when the JSON master was made, s since 1970 UTC
  Correction correction;
  bool operator==(const Image&) const = default;
};

/// The image's bytes: version 1.0 without a temperature model (byte for byte what 1.0 wrote), 1.1
/// with one (the flag kTemperatureModel set by encode, the section appended to the payload).
/// Throws std::invalid_argument for a serial that is empty, longer than 64 bytes or holds a NUL,
/// a non-finite number, or a calibrated range that is empty or leaves a scale ratio ≤ 0.
std::vector<std::uint8_t> encode(const Image& image);

/// Why an image was refused. Every message is one line without the file's name (the caller
/// prefixes it).
class ImageError : public std::runtime_error {
 public:
  enum class Kind { Truncated, BadMagic, UnknownMajor, BadLength, BadCrc, Malformed, WrongSerial };
  ImageError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

/// Checks and decodes an image, in this order: size of the fixed header, magic, major version,
/// lengths (H ≥ 136, P ≥ 288, total H + P, ≤ 65 536 bytes), CRC-32, fields (serial, finite
/// numbers; with kTemperatureModel: P ≥ 608 and a valid temperature section), and, when
/// `expected_serial` is given, the serial. Throws ImageError.
Image decode(std::span<const std::uint8_t> bytes, std::optional<std::string_view> expected_serial = {});

/// Whether `bytes` start with the image's magic (to tell an image from a JSON file).
bool has_magic(std::span<const std::uint8_t> bytes);

/// The value an image's CRC-32 field must hold: zlib's crc32 of `image` with bytes 16–19 (the
/// field itself) taken as zero. `image` must have at least kFixedSize bytes.
std::uint32_t image_crc32(std::span<const std::uint8_t> image);

/// CRC-32 of the whole file as CoeffCommit takes it (zlib's crc32 of all `bytes`).
std::uint32_t file_crc32(std::span<const std::uint8_t> bytes);

}  // namespace fogcal::wire::coeff
