#include "fogcal/bench/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>

#include "fogcal/bench/input_error.hpp"

namespace fogcal::bench {

namespace {

const char* kind_of(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISLNK(mode)) return "a symbolic link";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode) || S_ISBLK(mode)) return "a device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

/// The temporary, removed unless it was renamed into place.
class Temporary {
 public:
  explicit Temporary(const std::string& path) : name_(path + ".tmp.XXXXXX") {
    fd_ = ::mkstemp(name_.data());
    if (fd_ < 0) name_.clear();
  }
  ~Temporary() {
    if (fd_ >= 0) ::close(fd_);
    if (!name_.empty()) ::unlink(name_.c_str());
  }
  Temporary(const Temporary&) = delete;
  Temporary& operator=(const Temporary&) = delete;
  int fd() const { return fd_; }
  const std::string& name() const { return name_; }
  bool close() {
    const int fd = fd_;
    fd_ = -1;
    return ::close(fd) == 0;
  }
  void kept() { name_.clear(); }

 private:
  std::string name_;
  int fd_ = -1;
};

}  // namespace

void write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  const auto fail = [&](const std::string& what) { throw InputError(path + ": " + what); };
  const auto failed = [&](const std::string& what) { fail(what + ": " + std::strerror(errno)); };
  struct stat st{};
  const bool exists = ::lstat(path.c_str(), &st) == 0;
  if (exists && !S_ISREG(st.st_mode)) fail(std::string(kind_of(st.st_mode)) + ", not a regular file: not replaced");
  if (!exists && errno != ENOENT) failed("cannot write");

  std::ostringstream text;
  write(text);
  const std::string bytes = std::move(text).str();

  Temporary tmp(path);
  if (tmp.fd() < 0) failed("cannot create a temporary file beside it");
  // The new file gets the old one's permissions, or those a new file gets here.
  mode_t mode = 0;
  if (exists) {
    mode = st.st_mode & 07777;
  } else {
    const mode_t mask = ::umask(0);
    ::umask(mask);
    mode = 0666 & ~mask;
  }
  if (::fchmod(tmp.fd(), mode) != 0) failed("cannot set the permissions of " + tmp.name());
  for (std::size_t at = 0; at < bytes.size();) {
    const ssize_t n = ::write(tmp.fd(), bytes.data() + at, bytes.size() - at);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) failed("cannot write");
    at += static_cast<std::size_t>(n);
  }
  if (::fsync(tmp.fd()) != 0) failed("cannot write (fsync)");
  if (!tmp.close()) failed("cannot write (close)");
  if (::rename(tmp.name().c_str(), path.c_str()) != 0) failed("cannot rename " + tmp.name() + " over it");
  tmp.kept();
  // The rename itself is durable once the directory is synced.
  const std::size_t slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
  if (const int d = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); d >= 0) {
    ::fsync(d);
    ::close(d);
  }
}

}  // namespace fogcal::bench
