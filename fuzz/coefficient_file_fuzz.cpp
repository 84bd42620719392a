// Fuzz target: the JSON coefficient file reader, bench::parse_coefficient_file
// (fogcal/bench/coefficient_file.hpp, docs/coefficient-file.md). Input: a file's text.
//
// A mutated file almost never keeps its content_sha256, so the reader would stop at the hash every
// time. The target reads each input twice: as it is, and, when it is a JSON object, with its
// content_sha256 recomputed over its canonical form (as a careless editor's tool would), so that the
// fuzzer reaches every field's check behind the hash.
//
// Properties:
//  1. Both readings return a file or throw InputError with a one-line message naming the source;
//     never another exception and no crash.
//  2. An input as it is that is accepted carries the hash of its canonical form.
//  3. An accepted file survives writing: coefficient_file_json of it reads back, and writing that
//     again gives the same text (its numbers to 17 significant digits round-trip exactly).
//  4. An accepted file's firmware image encodes and decodes (wire::coeff::decode) to the same
//     image (image_of the file), with the file's serial.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <typeinfo>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/input_error.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "fuzz_check.hpp"

namespace bench = fogcal::bench;
namespace coeff = fogcal::wire::coeff;

namespace {

constexpr const char* kSource = "fuzz.json";

/// Reads `text`; the file, or nothing after checking the refusal is one line naming the source.
std::optional<bench::CoefficientFile> read(std::string_view text) {
  try {
    return bench::parse_coefficient_file(text, kSource);
  } catch (const bench::InputError& e) {
    const std::string what = e.what();
    FUZZ_CHECK(what.find_first_of("\r\n") == std::string::npos, what);
    FUZZ_CHECK(what.rfind(std::string(kSource) + ": ", 0) == 0, what);
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, std::string("parse_coefficient_file threw ") + typeid(e).name() + " instead of InputError: " + e.what());
  }
  return std::nullopt;
}

/// `text` with content_sha256 set to the hash of its canonical form; nothing when it is not a
/// JSON object the canonical form takes.
std::optional<std::string> restamped(std::string_view text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return std::nullopt;
  std::string canonical;
  try {
    canonical = bench::canonical_coefficient_json(text, kSource);
  } catch (const bench::InputError&) {
    return std::nullopt;
  }
  j["content_sha256"] = bench::sha256_hex(canonical);
  return j.dump();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::optional<bench::CoefficientFile> file = read(text);
  if (file) FUZZ_CHECK(file->content_sha256 == bench::sha256_hex(bench::canonical_coefficient_json(text, kSource)));
  if (!file) {
    if (const std::optional<std::string> again = restamped(text)) file = read(*again);
  }
  if (!file) return 0;

  // 3. Written and read back.
  const std::string written = bench::coefficient_file_json(*file);
  std::optional<bench::CoefficientFile> back = read(written);
  FUZZ_CHECK(back.has_value(), "an accepted file, written again, is refused");
  FUZZ_CHECK(bench::coefficient_file_json(*back) == written, "an accepted file does not survive writing and reading");

  // 4. Its image.
  coeff::Image image, decoded;
  try {
    image = bench::image_of(*file);
    decoded = coeff::decode(bench::encode_image(*file));
  } catch (const std::exception& e) {
    FUZZ_CHECK(false, std::string("the image of an accepted file does not decode: ") + e.what());
  }
  decoded.major = image.major;
  decoded.minor = image.minor;
  FUZZ_CHECK(decoded == image, "the image of an accepted file does not survive encode and decode");
  return 0;
}
