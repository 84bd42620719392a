// bench::write_file_atomically: the whole text or nothing, never through a link, a FIFO, a device
// or a directory, and no temporary file left behind whatever happens.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/plan_file.hpp"

namespace {

namespace fs = std::filesystem;
using fogcal::bench::write_file_atomically;

class AtomicFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(testing::TempDir()) / ("fogcal-atomic-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string read(const fs::path& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  // Only the names given: no temporary file beside them.
  void expect_only(std::initializer_list<std::string> names) {
    std::vector<std::string> have, want(names);
    for (const auto& e : fs::directory_iterator(dir_)) have.push_back(e.path().filename().string());
    std::sort(have.begin(), have.end());
    std::sort(want.begin(), want.end());
    EXPECT_EQ(have, want);
  }
  std::string refused(const fs::path& p) {
    try {
      write_file_atomically(p.string(), "new\n");
    } catch (const fogcal::bench::InputError& e) {
      return e.what();
    }
    return "written";
  }
  fs::path dir_;
};

TEST_F(AtomicFile, WritesAndReplacesKeepingThePermissions) {
  const fs::path p = dir_ / "out.csv";
  write_file_atomically(p.string(), "a,b\n1,2\n");
  EXPECT_EQ(read(p), "a,b\n1,2\n");
  const mode_t mask = ::umask(0);
  ::umask(mask);
  EXPECT_EQ(fs::status(p).permissions(), static_cast<fs::perms>(0666 & ~mask));
  fs::permissions(p, static_cast<fs::perms>(0640));
  write_file_atomically(p.string(), "replaced\n");
  EXPECT_EQ(read(p), "replaced\n");
  EXPECT_EQ(fs::status(p).permissions(), static_cast<fs::perms>(0640));
  write_file_atomically("relative-" + std::to_string(::getpid()) + ".txt", "x");  // in the working directory
  EXPECT_EQ(read("relative-" + std::to_string(::getpid()) + ".txt"), "x");
  fs::remove("relative-" + std::to_string(::getpid()) + ".txt");
  expect_only({"out.csv"});
}

TEST_F(AtomicFile, RefusesWhatIsNotARegularFile) {
  const fs::path target = dir_ / "target.txt", link = dir_ / "link.txt", fifo = dir_ / "fifo", sub = dir_ / "sub";
  std::ofstream(target) << "kept\n";
  fs::create_symlink(target, link);
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  fs::create_directory(sub);
  EXPECT_EQ(refused(link), link.string() + ": is a symbolic link, not a regular file; refusing to replace it");
  EXPECT_EQ(refused(fifo), fifo.string() + ": is a FIFO, not a regular file; refusing to replace it");
  EXPECT_EQ(refused(sub), sub.string() + ": is a directory, not a regular file; refusing to replace it");
  EXPECT_EQ(refused("/dev/null"), "/dev/null: is a device, not a regular file; refusing to replace it");
  EXPECT_EQ(refused(dir_ / "none" / "x.csv"), (dir_ / "none" / "x.csv").string() + ": no directory " + (dir_ / "none").string());
  EXPECT_EQ(read(target), "kept\n");  // the link's target is untouched
  EXPECT_TRUE(fs::is_symlink(link));
  EXPECT_TRUE(fs::is_fifo(fifo));
  expect_only({"target.txt", "link.txt", "fifo", "sub"});
}

// A write that fails half way (the file size limit, as a full disk would): the old file stays,
// the temporary goes.
TEST_F(AtomicFile, AFailedWriteLeavesTheOldFileAndNoTemporary) {
  const fs::path p = dir_ / "out.svg";
  std::ofstream(p) << "old\n";
  rlimit before{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &before), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit small = before;
  small.rlim_cur = 16;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  std::string message;
  try {
    write_file_atomically(p.string(), std::string(4096, 'x'));
  } catch (const std::runtime_error& e) {
    message = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &before);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_EQ(message.rfind("cannot write " + p.string() + ": write: ", 0), 0u) << message;
  EXPECT_EQ(read(p), "old\n");
  expect_only({"out.svg"});
}

}  // namespace
