#pragma once
// What the file-reader fuzz targets share: the "returns, or throws only the documented
// bench::InputError" rule, and an in-memory file for readers that open a path.

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <exception>
#include <string>
#include <string_view>
#include <typeinfo>

#include "fogcal/bench/plan_file.hpp"  // InputError
#include "fuzz_check.hpp"

namespace fogcal::fuzz {

/// Runs a reader: returns true when it returned, false when it threw bench::InputError (the
/// documented refusal, whose message must be one line naming `source`). Any other exception is a
/// violated property.
template <class F>
bool reads_or_refuses(const std::string& source, F&& read) {
  try {
    read();
    return true;
  } catch (const bench::InputError& e) {
    const std::string_view m = e.what();
    if (m.find_first_of("\r\n") != std::string_view::npos || !m.starts_with(source))
      violated(__FILE__, __LINE__, "InputError is not one line starting with the source name: '" + std::string(m) + "'");
    return false;
  } catch (const std::exception& e) {
    violated(__FILE__, __LINE__, std::string("reader threw ") + typeid(e).name() + " instead of InputError: " + e.what());
  }
}

/// A value a reader returned lies in a documented range: finite, lo ≤ v ≤ hi.
inline bool in(double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; }

/// An in-memory file (memfd) with a path, for readers that open files by name.
class MemoryFile {
 public:
  MemoryFile() : fd_(::memfd_create("fogcal-fuzz", 0)) {
    if (fd_ < 0) violated(__FILE__, __LINE__, "memfd_create failed");
    path_ = "/proc/self/fd/" + std::to_string(fd_);
  }
  ~MemoryFile() { ::close(fd_); }
  MemoryFile(const MemoryFile&) = delete;
  MemoryFile& operator=(const MemoryFile&) = delete;

  /// Replaces the contents; returns the path to open.
  const std::string& write(const std::uint8_t* data, std::size_t size) {
    if (::ftruncate(fd_, 0) != 0) violated(__FILE__, __LINE__, "ftruncate failed");
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = ::pwrite(fd_, data + done, size - done, static_cast<off_t>(done));
      if (n <= 0) violated(__FILE__, __LINE__, "pwrite failed");
      done += static_cast<std::size_t>(n);
    }
    return path_;
  }

 private:
  int fd_;
  std::string path_;
};

}  // namespace fogcal::fuzz
