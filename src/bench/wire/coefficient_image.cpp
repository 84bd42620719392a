// The coefficient image codec (docs/coefficient-file.md §The firmware image).
#include "fogcal/wire/coefficient_image.hpp"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>

#include "fogcal/wire/probe_protocol.hpp"  // little-endian field helpers

namespace fogcal::wire::coeff {

namespace {

using probe::get_u16;
using probe::get_u32;
using probe::get_u64;
using probe::put_u16;
using probe::put_u32;
using probe::put_u64;

// Header offsets (version 1.0).
constexpr std::size_t kOffMajor = 4, kOffMinor = 6, kOffHeaderLength = 8, kOffFlags = 10, kOffPayloadLength = 12,
                      kOffSerialLength = 20, kOffSerial = 24, kOffSourceSha = 88, kOffRun = 120, kOffCreated = 128;
// Payload offsets (version 1.0), from the payload's start.
constexpr std::size_t kOffAccelBias = 0, kOffAccelMatrix = 24, kOffGyroScale = 96, kOffGyroBias = 120,
                      kOffGyroGSens = 144, kOffGyroAxes = 216;

// The temperature section (1.1), from the payload's start.
constexpr std::size_t kOffTemperature = kPayloadSize, kOffTempAccelBias = kOffTemperature + 32,
                      kOffTempAccelScale = kOffTempAccelBias + 72, kOffTempGyroBias = kOffTempAccelScale + 72,
                      kOffTempGyroScale = kOffTempGyroBias + 72;

static_assert(kOffTempGyroScale + 72 == kPayloadSize + kTemperatureSize);
static_assert(kOffCreated + 8 == kHeaderSize);
static_assert(kOffGyroAxes + 72 == kPayloadSize);
static_assert(kHeaderSize + kPayloadSize <= kImageMax);
static_assert(kCrcOffset + 4 == kFixedSize && kFixedSize <= kOffSerialLength);

template <std::size_t N>
void put_doubles(std::vector<std::uint8_t>& out, const std::array<double, N>& v, const char* what) {
  for (double x : v) {
    if (!std::isfinite(x)) throw std::invalid_argument(std::string("coefficient image: ") + what + " is not finite");
    put_u64(out, std::bit_cast<std::uint64_t>(x));
  }
}

template <std::size_t N>
void get_doubles(const std::uint8_t* p, std::array<double, N>& v, const char* what) {
  for (std::size_t i = 0; i < N; ++i) {
    v[i] = std::bit_cast<double>(get_u64(p + 8 * i));
    if (!std::isfinite(v[i]))
      throw ImageError(ImageError::Kind::Malformed, std::string("coefficient image: ") + what + "[" +
                                                        std::to_string(i) + "] is not a finite number");
  }
}

double poly(const std::array<double, 9>& c, int j, double dt) {
  return dt * (c[3 * j] + dt * (c[3 * j + 1] + dt * c[3 * j + 2]));
}

// Why a temperature section cannot be applied, or empty.
std::string temperature_problem(const TemperatureCorrection& t) {
  for (double v : {t.reference_temperature, t.min_temperature, t.max_temperature})
    if (!std::isfinite(v)) return "a temperature of the temperature section is not finite";
  if (!(t.min_temperature <= t.max_temperature)) return "the calibrated temperature range is empty (min above max)";
  for (const auto* c : {&t.accel_bias, &t.accel_scale, &t.gyro_bias, &t.gyro_scale})
    for (double v : *c)
      if (!std::isfinite(v)) return "a temperature term is not finite";
  for (double temperature : {t.min_temperature, t.max_temperature})
    for (int j = 0; j < 3; ++j) {
      const double dt = temperature - t.reference_temperature;
      if (!(1.0 + poly(t.accel_scale, j, dt) > 0.0) || !(1.0 + poly(t.gyro_scale, j, dt) > 0.0))
        return "a scale ratio of the temperature section is not positive in the calibrated range";
    }
  return {};
}

std::string hex32(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08x", v);
  return buf;
}

}  // namespace

CorrectedSample apply(const Correction& c, const std::array<double, 3>& na, const std::array<double, 3>& ng) {
  CorrectedSample out;
  std::array<double, 3> a{};
  for (int i = 0; i < 3; ++i) a[i] = na[i] - c.accel_bias[i];
  for (int i = 0; i < 3; ++i)
    out.specific_force[i] = c.accel_matrix[3 * i] * a[0] + c.accel_matrix[3 * i + 1] * a[1] + c.accel_matrix[3 * i + 2] * a[2];
  std::array<double, 3> w{};
  const auto& f = out.specific_force;
  for (int i = 0; i < 3; ++i)
    w[i] = ng[i] / c.gyro_scale[i] - c.gyro_bias[i] -
           (c.gyro_g_sensitivity[3 * i] * f[0] + c.gyro_g_sensitivity[3 * i + 1] * f[1] + c.gyro_g_sensitivity[3 * i + 2] * f[2]);
  for (int i = 0; i < 3; ++i)
    out.rate[i] = c.gyro_axis_matrix[3 * i] * w[0] + c.gyro_axis_matrix[3 * i + 1] * w[1] + c.gyro_axis_matrix[3 * i + 2] * w[2];
  return out;
}

Correction at_temperature(const Correction& c, double degc) {
  if (!c.temperature) return c;
  const TemperatureCorrection& t = *c.temperature;
  const double dt = degc - t.reference_temperature;
  Correction out = c;
  for (int j = 0; j < 3; ++j) {
    const double ra = 1.0 + poly(t.accel_scale, j, dt), rg = 1.0 + poly(t.gyro_scale, j, dt);
    out.accel_bias[j] = ra * (c.accel_bias[j] + poly(t.accel_bias, j, dt));
    for (int i = 0; i < 3; ++i) out.accel_matrix[3 * i + j] = c.accel_matrix[3 * i + j] / ra;  // column j
    out.gyro_scale[j] = c.gyro_scale[j] * rg;
    out.gyro_bias[j] = c.gyro_bias[j] + poly(t.gyro_bias, j, dt);
  }
  return out;
}

bool within_calibrated_range(const Correction& c, double degc) {
  return !c.temperature || (degc >= c.temperature->min_temperature && degc <= c.temperature->max_temperature);
}

std::uint32_t file_crc32(std::span<const std::uint8_t> bytes) { return probe::crc32(bytes); }

std::uint32_t image_crc32(std::span<const std::uint8_t> image) {
  if (image.size() < kFixedSize) throw std::invalid_argument("coefficient image: shorter than its fixed header");
  static constexpr std::uint8_t kZero[4] = {0, 0, 0, 0};
  uLong crc = ::crc32(0L, Z_NULL, 0);
  crc = ::crc32(crc, image.data(), static_cast<uInt>(kCrcOffset));
  crc = ::crc32(crc, kZero, 4);
  crc = ::crc32(crc, image.data() + kFixedSize, static_cast<uInt>(image.size() - kFixedSize));  // ≤ 64 KiB
  return static_cast<std::uint32_t>(crc);
}

bool has_magic(std::span<const std::uint8_t> bytes) {
  return bytes.size() >= kMagic.size() && std::equal(kMagic.begin(), kMagic.end(), bytes.begin());
}

std::vector<std::uint8_t> encode(const Image& image) {
  const std::string& serial = image.probe_serial;
  if (serial.empty() || serial.size() > kSerialMax)
    throw std::invalid_argument("coefficient image: the probe serial must have 1 to 64 bytes, not " +
                                std::to_string(serial.size()));
  if (serial.find('\0') != std::string::npos)
    throw std::invalid_argument("coefficient image: the probe serial holds a NUL byte");
  const std::optional<TemperatureCorrection>& temperature = image.correction.temperature;
  if (temperature)
    if (const std::string why = temperature_problem(*temperature); !why.empty())
      throw std::invalid_argument("coefficient image: " + why);
  const std::size_t payload = kPayloadSize + (temperature ? kTemperatureSize : 0);
  std::vector<std::uint8_t> out;
  out.reserve(kHeaderSize + payload);
  out.insert(out.end(), kMagic.begin(), kMagic.end());
  put_u16(out, kMajor);
  put_u16(out, temperature ? kMinor : 0);
  put_u16(out, static_cast<std::uint16_t>(kHeaderSize));
  put_u16(out, static_cast<std::uint16_t>(temperature ? image.flags | flags::kTemperatureModel
                                                      : image.flags & ~flags::kTemperatureModel));
  put_u32(out, static_cast<std::uint32_t>(payload));
  put_u32(out, 0);  // the CRC-32, filled in last
  out.push_back(static_cast<std::uint8_t>(serial.size()));
  out.resize(kOffSerial, 0);  // reserved
  out.insert(out.end(), serial.begin(), serial.end());
  out.resize(kOffSourceSha, 0);  // the serial's zero padding
  out.insert(out.end(), image.source_sha256.begin(), image.source_sha256.end());
  put_u64(out, std::bit_cast<std::uint64_t>(image.run_id));
  put_u64(out, std::bit_cast<std::uint64_t>(image.created_unix_s));
  const Correction& c = image.correction;
  put_doubles(out, c.accel_bias, "accelerometer bias");
  put_doubles(out, c.accel_matrix, "accelerometer correction matrix");
  put_doubles(out, c.gyro_scale, "gyro scale");
  put_doubles(out, c.gyro_bias, "gyro bias");
  put_doubles(out, c.gyro_g_sensitivity, "gyro g-sensitivity");
  put_doubles(out, c.gyro_axis_matrix, "gyro axis correction matrix");
  if (temperature) {
    const TemperatureCorrection& t = *temperature;
    put_doubles(out, std::array<double, 4>{t.reference_temperature, t.min_temperature, t.max_temperature, 0.0},
                "temperature range");
    put_doubles(out, t.accel_bias, "accelerometer bias temperature terms");
    put_doubles(out, t.accel_scale, "accelerometer scale temperature terms");
    put_doubles(out, t.gyro_bias, "gyro bias temperature terms");
    put_doubles(out, t.gyro_scale, "gyro scale temperature terms");
  }
  const std::uint32_t crc = image_crc32(out);
  for (std::size_t i = 0; i < 4; ++i) out[kCrcOffset + i] = static_cast<std::uint8_t>(crc >> (8 * i));
  return out;
}

Image decode(std::span<const std::uint8_t> b, std::optional<std::string_view> expected_serial) {
  using Kind = ImageError::Kind;
  if (b.size() < kFixedSize)
    throw ImageError(Kind::Truncated, "truncated coefficient image: " + std::to_string(b.size()) +
                                          " bytes, less than its 20-byte fixed header");
  if (!has_magic(b)) throw ImageError(Kind::BadMagic, "not a fogcal coefficient image (no \"FGCI\" magic)");
  Image img;
  img.major = get_u16(&b[kOffMajor]);
  img.minor = get_u16(&b[kOffMinor]);
  if (img.major != kMajor)
    throw ImageError(Kind::UnknownMajor, "coefficient image format " + std::to_string(img.major) + "." +
                                             std::to_string(img.minor) + " is not readable here (major version " +
                                             std::to_string(kMajor) + " only)");
  const std::size_t h = get_u16(&b[kOffHeaderLength]), p = get_u32(&b[kOffPayloadLength]);
  if (h < kHeaderSize || p < kPayloadSize)
    throw ImageError(Kind::BadLength, "coefficient image: header length " + std::to_string(h) + " / payload length " +
                                          std::to_string(p) + " below format 1.0's " + std::to_string(kHeaderSize) +
                                          " / " + std::to_string(kPayloadSize) + " bytes");
  const std::size_t total = h + p;
  if (total > kImageMax)
    throw ImageError(Kind::BadLength, "coefficient image: header and payload lengths give " + std::to_string(total) +
                                          " bytes, more than the probe's 65536");
  if (b.size() < total)
    throw ImageError(Kind::Truncated, "truncated coefficient image: " + std::to_string(b.size()) + " of " +
                                          std::to_string(total) + " bytes");
  if (b.size() > total)
    throw ImageError(Kind::BadLength, "coefficient image: " + std::to_string(b.size() - total) +
                                          " bytes more than its lengths give (" + std::to_string(total) + ")");
  const std::uint32_t stored = get_u32(&b[kCrcOffset]), computed = image_crc32(b);
  if (stored != computed)
    throw ImageError(Kind::BadCrc, "coefficient image CRC-32 mismatch: stored " + hex32(stored) + ", computed " +
                                       hex32(computed) + " (the file is damaged)");
  img.flags = get_u16(&b[kOffFlags]);
  const std::size_t n = b[kOffSerialLength];
  if (n == 0 || n > kSerialMax)
    throw ImageError(Kind::Malformed, "coefficient image: serial length " + std::to_string(n) + " (1 to 64)");
  img.probe_serial.assign(reinterpret_cast<const char*>(&b[kOffSerial]), n);
  if (img.probe_serial.find('\0') != std::string::npos ||
      std::any_of(b.begin() + static_cast<std::ptrdiff_t>(kOffSerial + n), b.begin() + kOffSourceSha,
                  [](std::uint8_t c) { return c != 0; }))
    throw ImageError(Kind::Malformed, "coefficient image: the serial field is not a zero-padded string");
  std::copy_n(&b[kOffSourceSha], img.source_sha256.size(), img.source_sha256.begin());
  img.run_id = std::bit_cast<std::int64_t>(get_u64(&b[kOffRun]));
  img.created_unix_s = std::bit_cast<std::int64_t>(get_u64(&b[kOffCreated]));
  const std::uint8_t* q = &b[h];
  Correction& c = img.correction;
  get_doubles(q + kOffAccelBias, c.accel_bias, "accelerometer bias");
  get_doubles(q + kOffAccelMatrix, c.accel_matrix, "accelerometer correction matrix");
  get_doubles(q + kOffGyroScale, c.gyro_scale, "gyro scale");
  get_doubles(q + kOffGyroBias, c.gyro_bias, "gyro bias");
  get_doubles(q + kOffGyroGSens, c.gyro_g_sensitivity, "gyro g-sensitivity");
  get_doubles(q + kOffGyroAxes, c.gyro_axis_matrix, "gyro axis correction matrix");
  for (double k : c.gyro_scale)
    if (k == 0.0) throw ImageError(Kind::Malformed, "coefficient image: a gyro scale of 0");
  if (img.flags & flags::kTemperatureModel) {
    if (p < kPayloadSize + kTemperatureSize)
      throw ImageError(Kind::Malformed, "coefficient image: the temperature-model flag is set but the payload (" +
                                            std::to_string(p) + " bytes) has no temperature section (" +
                                            std::to_string(kPayloadSize + kTemperatureSize) + ")");
    TemperatureCorrection t;
    std::array<double, 4> range{};
    get_doubles(q + kOffTemperature, range, "temperature range");
    t.reference_temperature = range[0];
    t.min_temperature = range[1];
    t.max_temperature = range[2];
    get_doubles(q + kOffTempAccelBias, t.accel_bias, "accelerometer bias temperature terms");
    get_doubles(q + kOffTempAccelScale, t.accel_scale, "accelerometer scale temperature terms");
    get_doubles(q + kOffTempGyroBias, t.gyro_bias, "gyro bias temperature terms");
    get_doubles(q + kOffTempGyroScale, t.gyro_scale, "gyro scale temperature terms");
    if (const std::string why = temperature_problem(t); !why.empty())
      throw ImageError(Kind::Malformed, "coefficient image: " + why);
    c.temperature = t;
  }
  if (expected_serial && *expected_serial != img.probe_serial)
    throw ImageError(Kind::WrongSerial, "coefficient image is made for probe '" + img.probe_serial + "', not '" +
                                            std::string(*expected_serial) + "'");
  return img;
}

}  // namespace fogcal::wire::coeff
