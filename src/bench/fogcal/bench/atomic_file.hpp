#pragma once
// Output files written whole or not at all: a temporary file in the target's directory, renamed
// over the target once complete (rename is atomic within a file system).

#include <string>
#include <string_view>

namespace fogcal::bench {

/// Writes `text` to `path` atomically: readers see the old file or the new one, never part of
/// it, and nothing is left behind on failure. A target that exists but is not a regular file
/// (symbolic link, FIFO, device, socket, directory) is refused with InputError ("PATH: is a
/// symbolic link; ..."), as is a directory that does not exist; an existing file keeps its
/// permissions, a new one gets 0666 less the umask. I/O failures throw std::runtime_error
/// naming the file.
void write_file_atomically(const std::string& path, std::string_view text);

}  // namespace fogcal::bench
