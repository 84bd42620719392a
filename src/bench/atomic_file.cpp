// Atomic replacement of an output file (fogcal/bench/atomic_file.hpp).
#include "fogcal/bench/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <stdexcept>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

namespace {

const char* kind_of(mode_t mode) {
  if (S_ISLNK(mode)) return "a symbolic link";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISDIR(mode)) return "a directory";
  return "not a regular file";
}

[[noreturn]] void io_error(const std::string& path, const std::string& what, int err) {
  throw std::runtime_error(path + ": " + what + ": " + std::strerror(err));
}

/// Closes and removes the temporary unless released.
class Temporary {
 public:
  Temporary(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  ~Temporary() {
    if (fd_ >= 0) ::close(fd_);
    if (!path_.empty()) ::unlink(path_.c_str());
  }
  Temporary(const Temporary&) = delete;
  Temporary& operator=(const Temporary&) = delete;
  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  int close() {
    const int rc = ::close(fd_);
    fd_ = -1;
    return rc;
  }
  void release() { path_.clear(); }

 private:
  std::string path_;
  int fd_;
};

std::filesystem::path directory_of(const std::string& path) {
  const std::filesystem::path target(path);
  return target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
}

}  // namespace

void check_output_file(const std::string& path) {
  if (path.empty()) throw InputError("no output file given");
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (!S_ISREG(st.st_mode))
      throw InputError(path + ": is " + std::string(kind_of(st.st_mode)) + ", not a regular file; refusing to replace it");
  } else if (errno != ENOENT) {
    io_error(path, "cannot look at the output file", errno);
  }
  const std::filesystem::path dir = directory_of(path);
  struct stat ds {};
  if (::stat(dir.c_str(), &ds) != 0 || !S_ISDIR(ds.st_mode))
    throw InputError(path + ": the directory " + dir.string() + " does not exist");
}

void write_file_atomically(const std::string& path, std::span<const std::uint8_t> bytes) {
  check_output_file(path);
  const std::filesystem::path target(path);
  const std::filesystem::path dir = directory_of(path);

  // A fresh name in the same directory (so that rename is atomic), created exclusively.
  std::random_device random;
  int fd = -1;
  std::string temp;
  for (int attempt = 0; attempt < 100 && fd < 0; ++attempt) {
    char suffix[24];
    std::snprintf(suffix, sizeof suffix, ".tmp-%08x", static_cast<unsigned>(random()));
    std::string name(".");  // (built by appends: GCC 12 warns falsely on "." + string)
    name.append(target.filename().string()).append(suffix);
    temp = (dir / name).string();
    fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0666);
    if (fd < 0 && errno != EEXIST) io_error(path, "cannot create a temporary file in " + dir.string(), errno);
  }
  if (fd < 0) throw std::runtime_error(path + ": cannot find a free temporary name in " + dir.string());
  Temporary tmp(temp, fd);
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(tmp.fd(), bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) io_error(path, "cannot write", n < 0 ? errno : EIO);
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(tmp.fd()) != 0) io_error(path, "cannot fsync", errno);
  if (tmp.close() != 0) io_error(path, "cannot close", errno);
  if (::rename(tmp.path().c_str(), path.c_str()) != 0) io_error(path, "cannot rename the temporary file to it", errno);
  tmp.release();  // it is the target now
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) io_error(path, "written, but cannot open its directory to fsync it", errno);
  const int rc = ::fsync(dfd);
  const int err = errno;
  ::close(dfd);
  if (rc != 0) io_error(path, "written, but cannot fsync its directory", err);
}

void write_file_atomically(const std::string& path, std::string_view text) {
  write_file_atomically(path, std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

}  // namespace fogcal::bench
