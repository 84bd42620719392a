#pragma once
// Points CSV, docs/points-csv.md: calib::Observations as a spreadsheet opens them, one row per
// static point and per rate turn, units in the column names, exact on a round trip.

#include <iosfwd>
#include <string>

#include "fogcal/calib/observations.hpp"

namespace fogcal::bench {

/// Written; format 1 (no turn temperature) is read too.
inline constexpr int kPointsCsvFormat = 2;

void write_points_csv(std::ostream& out, const calib::Observations& observations);
/// Writes `path` whole or not at all (write_file_atomically: a directory, symbolic link, FIFO or
/// device is refused); "-" writes to stdout. Throws InputError naming the file.
void save_points_csv(const std::string& path, const calib::Observations& observations);

/// Throws InputError (fogcal/bench/input_error.hpp): one line `SOURCE:LINE: column: what`.
calib::Observations parse_points_csv(std::istream& in, const std::string& source_name);
calib::Observations load_points_csv(const std::string& path);

}  // namespace fogcal::bench
