#pragma once
// Output files written whole or not at all (points CSV; the coefficient files to come).

#include <functional>
#include <iosfwd>
#include <string>

namespace fogcal::bench {

/// Writes `path` through a temporary in the same directory: `write` fills it, it is flushed to
/// disk (fsync) and renamed over `path`, and the directory is synced. A `path` that exists and is
/// not a regular file (a directory, a symbolic link, a FIFO, a device) is refused, not replaced.
/// The temporary never stays behind, and a file already at `path` is unchanged unless the new one
/// is complete. Throws InputError, one line naming `path` and what is wrong.
void write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& write);

}  // namespace fogcal::bench
