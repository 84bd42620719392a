// The coefficient image codec (docs/coefficient-file.md §The firmware image): the byte layout the
// page gives, random round trips, and every kind of bad image refused with one line.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <random>

#include "fogcal/wire/coefficient_image.hpp"
#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::wire {
namespace {

using coeff::Image;
using coeff::ImageError;
using Kind = coeff::ImageError::Kind;

// Finite doubles over the whole exponent range, signs and a few special finite values.
double random_double(std::mt19937_64& rng) {
  switch (rng() % 8) {
    case 0: return 0.0;
    case 1: return -0.0;
    case 2: return std::numeric_limits<double>::denorm_min();
    case 3: return -std::numeric_limits<double>::max();
    default: {
      std::uint64_t bits;
      do bits = rng();
      while (!std::isfinite(std::bit_cast<double>(bits)));
      return std::bit_cast<double>(bits);
    }
  }
}

Image random_image(std::mt19937_64& rng) {
  Image img;
  const std::size_t n = 1 + rng() % 64;
  for (std::size_t i = 0; i < n; ++i) img.probe_serial.push_back(static_cast<char>(1 + rng() % 255));
  for (auto& b : img.source_sha256) b = static_cast<std::uint8_t>(rng());
  img.flags = static_cast<std::uint16_t>(rng() % 2);
  img.run_id = static_cast<std::int64_t>(rng());
  img.created_unix_s = static_cast<std::int64_t>(rng() % 4000000000ull);
  coeff::Correction& c = img.correction;
  for (auto* a : {&c.accel_bias, &c.gyro_scale, &c.gyro_bias})
    for (double& v : *a) v = random_double(rng);
  for (auto* m : {&c.accel_matrix, &c.gyro_g_sensitivity, &c.gyro_axis_matrix})
    for (double& v : *m) v = random_double(rng);
  for (double& k : c.gyro_scale)
    if (k == 0.0) k = 1.0;  // a zero scale is refused (no division by it)
  return img;
}

template <std::size_t N>
bool same_bits(const std::array<double, N>& a, const std::array<double, N>& b) {
  for (std::size_t i = 0; i < N; ++i)
    if (std::bit_cast<std::uint64_t>(a[i]) != std::bit_cast<std::uint64_t>(b[i])) return false;
  return true;
}

bool same_bits(const coeff::Correction& a, const coeff::Correction& b) {
  return same_bits(a.accel_bias, b.accel_bias) && same_bits(a.accel_matrix, b.accel_matrix) &&
         same_bits(a.gyro_scale, b.gyro_scale) && same_bits(a.gyro_bias, b.gyro_bias) &&
         same_bits(a.gyro_g_sensitivity, b.gyro_g_sensitivity) && same_bits(a.gyro_axis_matrix, b.gyro_axis_matrix);
}

Kind kind_of(std::span<const std::uint8_t> bytes, std::optional<std::string_view> serial, std::string* message) {
  try {
    coeff::decode(bytes, serial);
  } catch (const ImageError& e) {
    if (message) *message = e.what();
    return e.kind();
  }
  ADD_FAILURE() << "decoded";
  return Kind::Malformed;
}

// Recomputes the CRC field, so that a test reaches the checks after it.
void reseal(std::vector<std::uint8_t>& b) {
  const std::uint32_t crc = coeff::image_crc32(b);
  for (std::size_t i = 0; i < 4; ++i) b[16 + i] = static_cast<std::uint8_t>(crc >> (8 * i));
}

TEST(CoefficientImage, LayoutIsTheDocumentedOne) {
  Image img;
  img.probe_serial = "FOG-0042";
  img.flags = coeff::flags::kFlaggedAccepted;
  for (std::size_t i = 0; i < 32; ++i) img.source_sha256[i] = static_cast<std::uint8_t>(i);
  img.run_id = 7;
  img.created_unix_s = 1714564800;  // 2024-05-01T12:00:00Z
  img.correction.accel_bias = {1.5, -2.5, 3.5};
  img.correction.accel_matrix[0] = 1e-4;
  img.correction.gyro_scale = {2062648.0, 2062649.0, 2062650.0};
  img.correction.gyro_axis_matrix = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const auto b = coeff::encode(img);
  ASSERT_EQ(b.size(), 136u + 288u);
  EXPECT_EQ(std::memcmp(b.data(), "FGCI", 4), 0);
  EXPECT_EQ(probe::get_u16(&b[4]), 1u);     // major
  EXPECT_EQ(probe::get_u16(&b[6]), 0u);     // minor
  EXPECT_EQ(probe::get_u16(&b[8]), 136u);   // header length
  EXPECT_EQ(probe::get_u16(&b[10]), 1u);    // flags
  EXPECT_EQ(probe::get_u32(&b[12]), 288u);  // payload length
  // The CRC-32: zlib's crc32 over the image with this field zeroed (docs/coefficient-file.md).
  auto zeroed = b;
  std::fill(zeroed.begin() + 16, zeroed.begin() + 20, 0);
  EXPECT_EQ(probe::get_u32(&b[16]), probe::crc32(zeroed));
  EXPECT_EQ(b[20], 8u);                     // serial length
  for (std::size_t i = 21; i < 24; ++i) EXPECT_EQ(b[i], 0u) << i;
  EXPECT_EQ(std::memcmp(&b[24], "FOG-0042", 8), 0);
  for (std::size_t i = 32; i < 88; ++i) EXPECT_EQ(b[i], 0u) << i;
  EXPECT_EQ(b[88], 0u);
  EXPECT_EQ(b[119], 31u);
  EXPECT_EQ(probe::get_u64(&b[120]), 7u);
  EXPECT_EQ(probe::get_u64(&b[128]), 1714564800u);
  auto f64 = [&](std::size_t at) { return std::bit_cast<double>(probe::get_u64(&b[at])); };
  EXPECT_EQ(f64(136), 1.5);            // k0 x
  EXPECT_EQ(f64(136 + 16), 3.5);       // k0 z
  EXPECT_EQ(f64(136 + 24), 1e-4);      // A[0][0]
  EXPECT_EQ(f64(136 + 96), 2062648.0); // Kg x
  EXPECT_EQ(f64(136 + 216), 1.0);      // G[0][0]
  EXPECT_EQ(f64(136 + 216 + 32), 1.0); // G[1][1]
  EXPECT_EQ(coeff::decode(b, std::string_view("FOG-0042")), img);
}

TEST(CoefficientImage, RandomRoundTripsAreBitExact) {
  std::mt19937_64 rng(20240501);
  for (int k = 0; k < 2000; ++k) {
    const Image img = random_image(rng);
    const auto bytes = coeff::encode(img);
    const Image back = coeff::decode(bytes, std::string_view(img.probe_serial));
    EXPECT_EQ(back.probe_serial, img.probe_serial);
    EXPECT_EQ(back.source_sha256, img.source_sha256);
    EXPECT_EQ(back.run_id, img.run_id);
    EXPECT_EQ(back.created_unix_s, img.created_unix_s);
    EXPECT_EQ(back.flags, img.flags);
    EXPECT_TRUE(same_bits(back.correction, img.correction)) << k;  // float64: every bit, −0 included
    EXPECT_EQ(coeff::encode(back), bytes);
  }
}

TEST(CoefficientImage, EveryChangedByteIsRefusedWithOneLine) {
  std::mt19937_64 rng(7);
  const Image img = random_image(rng);
  const auto good = coeff::encode(img);
  for (std::size_t at = 0; at < good.size(); ++at)
    for (std::uint8_t flip : {std::uint8_t{0x01}, std::uint8_t{0x80}}) {
      auto bad = good;
      bad[at] ^= flip;
      std::string message;
      const Kind kind = kind_of(bad, std::string_view(img.probe_serial), &message);
      EXPECT_EQ(message.find('\n'), std::string::npos);
      if (at < 4)
        EXPECT_EQ(kind, Kind::BadMagic) << at;
      else if (at < 6)
        EXPECT_EQ(kind, Kind::UnknownMajor) << at;
      else if (at == 8 || at == 9 || (at >= 12 && at < 16))  // the lengths no longer add up
        EXPECT_TRUE(kind == Kind::BadLength || kind == Kind::Truncated) << at << ": " << message;
      else
        EXPECT_EQ(kind, Kind::BadCrc) << at << ": " << message;
    }
}

TEST(CoefficientImage, TruncatedTrailingAnotherSerialAndFutureMajorAreRefused) {
  std::mt19937_64 rng(11);
  Image img = random_image(rng);
  img.probe_serial = "SIM-17";
  const auto good = coeff::encode(img);
  std::string message;
  for (std::size_t n = 0; n < good.size(); ++n) {
    EXPECT_EQ(kind_of(std::span(good).first(n), std::string_view("SIM-17"), &message), Kind::Truncated)
        << n << ": " << message;
  }
  EXPECT_EQ(kind_of(std::span(good).first(100), {}, &message), Kind::Truncated);
  EXPECT_EQ(message, "truncated coefficient image: 100 of 424 bytes");
  auto longer = good;
  longer.push_back(0);
  EXPECT_EQ(kind_of(longer, {}, &message), Kind::BadLength);
  EXPECT_EQ(kind_of(good, std::string_view("SIM-18"), &message), Kind::WrongSerial);
  EXPECT_EQ(message, "coefficient image is made for probe 'SIM-17', not 'SIM-18'");
  auto future = good;
  future[4] = 2;  // major 2, with a valid CRC: refused on the version, not the CRC
  reseal(future);
  EXPECT_EQ(kind_of(future, {}, &message), Kind::UnknownMajor);
  EXPECT_EQ(message, "coefficient image format 2.0 is not readable here (major version 1 only)");
  auto not_image = good;
  not_image[0] = '{';
  EXPECT_EQ(kind_of(not_image, {}, &message), Kind::BadMagic);
  auto bad_serial = good;  // a non-zero byte in the serial's padding, resealed
  bad_serial[24 + 6] = 'X';
  reseal(bad_serial);
  EXPECT_EQ(kind_of(bad_serial, {}, &message), Kind::Malformed);
  auto nan = good;  // a NaN coefficient, resealed
  const std::uint64_t q = std::bit_cast<std::uint64_t>(std::numeric_limits<double>::quiet_NaN());
  for (int i = 0; i < 8; ++i) nan[136 + 8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(q >> (8 * i));
  reseal(nan);
  EXPECT_EQ(kind_of(nan, {}, &message), Kind::Malformed);
  EXPECT_EQ(message, "coefficient image: accelerometer bias[1] is not a finite number");
}

// A newer minor appends fields to the header and the payload; a 1.0 decoder reads what it knows.
TEST(CoefficientImage, NewerMinorOnlyAppends) {
  std::mt19937_64 rng(3);
  const Image img = random_image(rng);
  const auto v10 = coeff::encode(img);
  std::vector<std::uint8_t> v13(v10.begin(), v10.begin() + 136);
  v13[6] = 3;  // minor 3
  for (int i = 0; i < 8; ++i) v13.push_back(static_cast<std::uint8_t>(0xA0 + i));  // a header field of 1.3
  v13[8] = 144;                                                                  // H
  v13.insert(v13.end(), v10.begin() + 136, v10.begin() + 136 + 288);
  for (int i = 0; i < 16; ++i) v13.push_back(static_cast<std::uint8_t>(0xB0 + i));  // payload fields of 1.3
  v13[12] = static_cast<std::uint8_t>(304 & 0xFF);                                // P = 304
  v13[13] = static_cast<std::uint8_t>(304 >> 8);
  reseal(v13);
  ASSERT_EQ(v13.size(), 144u + 304u);
  const Image back = coeff::decode(v13);
  EXPECT_EQ(back.minor, 3);
  EXPECT_EQ(back.probe_serial, img.probe_serial);
  EXPECT_TRUE(same_bits(back.correction, img.correction));
  // Shorter than 1.0 is not a 1.x image.
  auto short_header = v10;
  short_header[8] = 135;
  reseal(short_header);
  std::string message;
  EXPECT_EQ(kind_of(short_header, {}, &message), Kind::BadLength);
}

// A temperature section that a probe can apply: small terms, a range about the reference.
coeff::TemperatureCorrection random_temperature(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  coeff::TemperatureCorrection t;
  t.reference_temperature = 25.0 + 5.0 * u(rng);
  t.min_temperature = t.reference_temperature - 10.0 - 5.0 * std::abs(u(rng));
  t.max_temperature = t.reference_temperature + 60.0 + 5.0 * std::abs(u(rng));
  for (auto* c : {&t.accel_bias, &t.accel_scale, &t.gyro_bias, &t.gyro_scale})
    for (int k = 0; k < 9; ++k) (*c)[static_cast<std::size_t>(k)] = u(rng) * std::pow(1e-2, 1 + k % 3) * 1e-3;
  return t;
}

// Format 1.1: the temperature section round-trips bit for bit, sets its flag, and only appends:
// header and the 1.0 payload are those of the same image without it, except minor, flags, P and
// the CRC. A 1.0 reader, which ignores the flag and the bytes after its payload, reads the
// coefficients at T0 (here: the same image with the section cut off, resealed).
TEST(CoefficientImage, TemperatureSectionRoundTripsAndOnlyAppends) {
  std::mt19937_64 rng(11);
  for (int k = 0; k < 200; ++k) {
    Image img = random_image(rng);
    const auto v10 = coeff::encode(img);
    ASSERT_EQ(v10[6], 0);  // no section: still 1.0, byte for byte
    img.correction.temperature = random_temperature(rng);
    const auto v11 = coeff::encode(img);
    ASSERT_EQ(v11.size(), v10.size() + coeff::kTemperatureSize);
    EXPECT_EQ(v11[6], 1);
    const Image back = coeff::decode(v11, std::string_view(img.probe_serial));
    EXPECT_EQ(back.flags, img.flags | coeff::flags::kTemperatureModel);
    ASSERT_TRUE(back.correction.temperature);
    EXPECT_EQ(*back.correction.temperature, *img.correction.temperature);
    EXPECT_TRUE(same_bits(back.correction, img.correction));
    EXPECT_EQ(coeff::encode(back), v11);
    for (std::size_t i = 0; i < v10.size(); ++i)
      if (i != 6 && i != 10 && !(i >= 12 && i < 14) && !(i >= 16 && i < 20)) {
        ASSERT_EQ(v11[i], v10[i]) << "byte " << i;
      }
    std::vector<std::uint8_t> old(v11.begin(), v11.begin() + static_cast<std::ptrdiff_t>(v10.size()));
    old[6] = 0;
    old[10] = v10[10];
    old[12] = v10[12];
    old[13] = v10[13];
    reseal(old);
    EXPECT_EQ(old, v10);
  }
}

TEST(CoefficientImage, TemperatureSectionIsCheckedAndApplied) {
  std::mt19937_64 rng(12);
  Image img = random_image(rng);
  img.correction.temperature = random_temperature(rng);
  const coeff::TemperatureCorrection t = *img.correction.temperature;
  // At T0 the correction is the stored one; in range and out of it.
  const coeff::Correction at0 = coeff::at_temperature(img.correction, t.reference_temperature);
  EXPECT_TRUE(same_bits(at0, img.correction));
  EXPECT_TRUE(coeff::within_calibrated_range(img.correction, t.min_temperature));
  EXPECT_TRUE(coeff::within_calibrated_range(img.correction, t.max_temperature));
  EXPECT_FALSE(coeff::within_calibrated_range(img.correction, t.max_temperature + 0.01));
  EXPECT_FALSE(coeff::within_calibrated_range(img.correction, t.min_temperature - 0.01));
  img.correction.temperature.reset();
  EXPECT_TRUE(coeff::within_calibrated_range(img.correction, 1000.0));
  // The equations of the header, term by term, on axis 1 at T0 + 10 °C.
  coeff::Correction c;
  c.accel_bias = {1.0, 2.0, 3.0};
  c.accel_matrix = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  c.gyro_scale = {10.0, 20.0, 30.0};
  c.gyro_bias = {0.1, 0.2, 0.3};
  coeff::TemperatureCorrection s;
  s.min_temperature = 0.0;
  s.max_temperature = 100.0;
  s.accel_bias[3] = 0.5;     // axis 1, per °C
  s.accel_scale[4] = 1e-4;   // axis 1, per °C²
  s.gyro_bias[5] = 1e-6;     // axis 1, per °C³
  s.gyro_scale[3] = 2e-3;    // axis 1, per °C
  c.temperature = s;
  const coeff::Correction at = coeff::at_temperature(c, 35.0);
  const double ra = 1.0 + 1e-4 * 100.0;
  EXPECT_DOUBLE_EQ(at.accel_bias[1], ra * (2.0 + 0.5 * 10.0));
  EXPECT_DOUBLE_EQ(at.accel_bias[0], 1.0);
  EXPECT_DOUBLE_EQ(at.accel_matrix[3 * 2 + 1], 8.0 / ra);
  EXPECT_DOUBLE_EQ(at.accel_matrix[3 * 2 + 0], 7.0);
  EXPECT_DOUBLE_EQ(at.gyro_bias[1], 0.2 + 1e-6 * 1000.0);
  EXPECT_DOUBLE_EQ(at.gyro_scale[1], 20.0 * (1.0 + 2e-3 * 10.0));
  // Refused: an empty range, a scale ratio that reaches 0, a set flag without the section.
  Image bad = random_image(rng);
  bad.correction.temperature = s;
  bad.correction.temperature->min_temperature = 101.0;
  EXPECT_THROW(coeff::encode(bad), std::invalid_argument);
  bad.correction.temperature = s;
  bad.correction.temperature->gyro_scale[0] = -0.1;  // 1 − 0.1 · 75 < 0 at 100 °C
  EXPECT_THROW(coeff::encode(bad), std::invalid_argument);
  bad.correction.temperature.reset();
  auto bytes = coeff::encode(bad);
  bytes[10] |= coeff::flags::kTemperatureModel;
  reseal(bytes);
  std::string message;
  EXPECT_EQ(kind_of(bytes, {}, &message), Kind::Malformed);
  EXPECT_NE(message.find("no temperature section"), std::string::npos) << message;
}

TEST(CoefficientImage, EncodeRefusesWhatCannotBeStored) {
  Image img;
  EXPECT_THROW(coeff::encode(img), std::invalid_argument);  // no serial
  img.probe_serial = std::string(65, 'S');
  EXPECT_THROW(coeff::encode(img), std::invalid_argument);
  img.probe_serial = std::string("A\0B", 3);
  EXPECT_THROW(coeff::encode(img), std::invalid_argument);
  img.probe_serial = "OK";
  img.correction.gyro_bias[1] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(coeff::encode(img), std::invalid_argument);
}

}  // namespace
}  // namespace fogcal::wire
