// Fuzz target: the probe's coefficient image decoder, wire::coeff::decode
// (fogcal/wire/coefficient_image.hpp, docs/coefficient-file.md). Input: the image's bytes.
//
// Properties:
//  1. It returns an image or throws wire::coeff::ImageError with a one-line message; never
//     another exception and no crash.
//  2. An accepted image starts with the magic, has a serial of 1–64 bytes without NUL and finite
//     correction numbers; encode() takes it back without throwing, and decoding that gives the
//     same image (the version aside: encode writes its own).
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <typeinfo>

#include "fogcal/wire/coefficient_image.hpp"
#include "fuzz_check.hpp"

namespace coeff = fogcal::wire::coeff;

namespace {

template <std::size_t N>
bool finite(const std::array<double, N>& a) {
  for (double v : a)
    if (!std::isfinite(v)) return false;
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  coeff::Image image;
  try {
    image = coeff::decode(bytes);
  } catch (const coeff::ImageError& e) {
    FUZZ_CHECK(std::string(e.what()).find_first_of("\r\n") == std::string::npos, e.what());
    return 0;
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, std::string("decode threw ") + typeid(e).name() + " instead of ImageError: " + e.what());
  }
  FUZZ_CHECK(coeff::has_magic(bytes));
  FUZZ_CHECK(!image.probe_serial.empty() && image.probe_serial.size() <= 64 &&
             image.probe_serial.find('\0') == std::string::npos);
  const coeff::Correction& c = image.correction;
  FUZZ_CHECK(finite(c.accel_bias) && finite(c.accel_matrix) && finite(c.gyro_scale) && finite(c.gyro_bias) &&
             finite(c.gyro_g_sensitivity) && finite(c.gyro_axis_matrix));
  coeff::Image again = coeff::decode(coeff::encode(image));
  again.major = image.major;
  again.minor = image.minor;
  FUZZ_CHECK(again == image, "an accepted image does not survive encode and decode");
  return 0;
}
