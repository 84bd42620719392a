#pragma once
// Writing an output file so that a reader sees either the old file or the whole new one, never a
// part: a temporary file in the same directory, written and fsync'ed, renamed over the target,
// then the directory fsync'ed (so the rename survives a power cut). Every output writer of fogcal
// should use this.

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace fogcal::bench {

/// Replaces (or creates) `path` with `bytes` atomically. The target must be absent or a regular
/// file: a symlink, FIFO, device, socket or directory is refused with InputError ("PATH: ...
/// refusing to replace it"), as is a missing directory. I/O failures (disk full, permissions)
/// throw std::runtime_error naming the path. On any error no temporary file is left behind and
/// the target is unchanged. The new file gets mode 0666 less the umask.
void write_file_atomically(const std::string& path, std::span<const std::uint8_t> bytes);
void write_file_atomically(const std::string& path, std::string_view text);

/// The checks write_file_atomically makes of `path` before it writes (absent or a regular file,
/// in a directory that exists), for a command that writes several files and must refuse before
/// writing the first. Throws InputError.
void check_output_file(const std::string& path);

}  // namespace fogcal::bench
