// Fuzz target: the probe truth-file reader, bench::load_truth_coefficients (docs/truth-file.md).
// Input: the file.
//
// Properties:
//  1. It returns coefficients or throws bench::InputError with one line naming the file; never
//     another exception (a JSON library error, std::invalid_argument...) and no crash.
//  2. The coefficients returned describe a probe: every value finite, each sensor's axis a unit
//     vector.
//  3. They are the file's values: model::engineering_values gives back every number the file
//     holds to 1e-9 relative (misalignments, within ±90°, as the sine they stand for).
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "fogcal/bench/truth_file.hpp"
#include "fuzz_reader.hpp"

namespace model = fogcal::model;

namespace {

bool close(double back, double want, double tolerance) {
  return std::abs(back - want) <= tolerance * std::max(1.0, std::abs(want));
}

void check_axes(const Eigen::Matrix3d& axes, const char* which) {
  FUZZ_CHECK(axes.allFinite(), which);
  for (int a = 0; a < 3; ++a) FUZZ_CHECK(std::abs(axes.row(a).norm() - 1.0) < 1e-12, which);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static fogcal::fuzz::MemoryFile file;
  const std::string& path = file.write(data, size);
  model::CoefficientSet c;
  if (!fogcal::fuzz::reads_or_refuses(path, [&] { c = fogcal::bench::load_truth_coefficients(path); })) return 0;

  FUZZ_CHECK(c.accel.bias.allFinite() && c.accel.scale.allFinite());
  FUZZ_CHECK(c.gyro.bias.allFinite() && c.gyro.scale.allFinite() && c.gyro.g_sensitivity.allFinite());
  check_axes(c.accel.axes, "accelerometer axes");
  check_axes(c.gyro.axes, "gyro axes");

  // The reader accepted the file, so it is JSON with a "coefficients" array of {name, truth}.
  const auto j = nlohmann::json::parse(std::string(reinterpret_cast<const char*>(data), size));
  std::map<std::string, double> given;
  for (const auto& e : j["coefficients"]) given[e["name"].get<std::string>()] = e["truth"].get<double>();
  for (const model::EngineeringValue& v : model::engineering_values(c)) {
    const double want = given.at(v.name);
    if (v.unit == "arcsec") {  // asin of an axis component: within ±90°, and stands for its sine
      constexpr double kArcsec = 4.84813681109536e-6;
      FUZZ_CHECK(std::abs(want) <= 90.0 * 3600.0, v.name + " " + std::to_string(want) + " arcsec accepted");
      FUZZ_CHECK(close(std::sin(v.value * kArcsec), std::sin(want * kArcsec), 1e-9),
                 v.name + " " + std::to_string(want) + " read as " + std::to_string(v.value));
    } else {
      FUZZ_CHECK(close(v.value, want, 1e-9), v.name + " " + std::to_string(want) + " read as " + std::to_string(v.value));
    }
  }
  return 0;
}
