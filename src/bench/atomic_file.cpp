#include "fogcal/bench/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "fogcal/bench/plan_file.hpp"

namespace fogcal::bench {

namespace {

const char* kind_of(mode_t mode) {
  if (S_ISLNK(mode)) return "a symbolic link";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode) || S_ISBLK(mode)) return "a device";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISDIR(mode)) return "a directory";
  return nullptr;
}

mode_t new_file_mode() {
  const mode_t mask = ::umask(0);
  ::umask(mask);
  return 0666 & ~mask;
}

}  // namespace

void write_file_atomically(const std::string& path, std::string_view text) {
  if (path.empty()) throw InputError("an empty file name");
  mode_t mode = new_file_mode();
  struct stat st{};
  if (::lstat(path.c_str(), &st) == 0) {
    if (const char* kind = kind_of(st.st_mode))
      throw InputError(path + ": is " + kind + ", not a regular file; refusing to replace it");
    mode = st.st_mode & 07777;
  } else if (errno != ENOENT) {
    throw InputError(path + ": " + std::strerror(errno));
  }
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
  const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  struct stat dst{};
  if (::stat(dir.c_str(), &dst) != 0 || !S_ISDIR(dst.st_mode))
    throw InputError(path + ": no directory " + dir);
  std::string tmp = dir + "/." + base + ".tmp-XXXXXX";
  const int fd = ::mkostemp(tmp.data(), O_CLOEXEC);
  if (fd < 0) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  auto fail = [&](const char* what) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    throw std::runtime_error(std::string("cannot write ") + path + ": " + what + ": " + std::strerror(err));
  };
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t put = ::write(fd, p, left);
    if (put < 0 && errno == EINTR) continue;
    if (put <= 0) fail("write");
    p += put;
    left -= static_cast<std::size_t>(put);
  }
  if (::fchmod(fd, mode) != 0) fail("chmod");
  if (::fsync(fd) != 0) fail("fsync");
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot write " + path + ": close: " + std::strerror(err));
  }
  // Checked again just before the rename: a target made a link or a directory meanwhile is
  // still refused (rename would replace a link, and fail on a directory).
  if (::lstat(path.c_str(), &st) == 0 && kind_of(st.st_mode)) {
    ::unlink(tmp.c_str());
    throw InputError(path + ": is " + std::string(kind_of(st.st_mode)) + ", not a regular file; refusing to replace it");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot write " + path + ": rename: " + std::strerror(err));
  }
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);  // the rename made durable
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace fogcal::bench
