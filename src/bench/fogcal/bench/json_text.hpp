#pragma once
// JSON text with exactly reproducible numbers, for the files fogcal writes and hashes
// (docs/coefficient-file.md §Canonical form) and for the solutions kept in the run store.
// Used by src/bench and src/cli (each links nlohmann-json itself: it is a private dependency of
// fogcal_bench).
//
// Numbers: an integer (a JSON number without fraction or exponent, as parsed) in decimal; any
// other number as C's printf("%.17g") — 17 significant digits, which read back to the same
// IEEE 754 binary64 bit for bit — with −0 written as 0 and NaN or ±∞ as null. Strings as
// nlohmann-json's dump() (UTF-8 as is; ", \ and control characters escaped, \u00xx lower case).
// Object keys in byte order (nlohmann's objects are sorted maps).

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>

namespace fogcal::bench::json_text {

/// A vector as a JSON array; a matrix as an array of its rows.
nlohmann::json array(const Eigen::VectorXd& v);
nlohmann::json rows(const Eigen::MatrixXd& m);

/// Compact: no whitespace at all.
std::string canonical(const nlohmann::json& j);
/// Indented by two spaces, one member or element per line; an array whose elements are all
/// numbers, strings, booleans or null stays on one line.
std::string pretty(const nlohmann::json& j);

}  // namespace fogcal::bench::json_text
