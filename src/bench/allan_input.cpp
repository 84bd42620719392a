// Allan input: text/CSV records, count streams and run-store record steps turned into phase in
// one pass (docs/allan-input.md).
#include "fogcal/bench/allan_input.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <thread>
#include <stdexcept>
#include <string_view>
#include <utility>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"

namespace fogcal::bench {

// ---- SpillStore ----

namespace {

constexpr std::size_t kPending = std::size_t{1} << 17;  // values written to the file at a time

std::string system_error(const std::string& what) { return what + ": " + std::strerror(errno); }

// An unnamed file in $TMPDIR (or /tmp): O_TMPFILE where the file system has it, else a named one
// unlinked at once. Either way nothing is left behind.
int open_temporary() {
  const char* env = std::getenv("TMPDIR");
  const std::string dir = env && *env ? env : "/tmp";
  int fd = ::open(dir.c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, 0600);
  if (fd >= 0) return fd;
  std::string name = dir + "/fogcal-allan-XXXXXX";
  fd = ::mkostemp(name.data(), O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(system_error("cannot create a temporary file in " + dir));
  ::unlink(name.c_str());
  return fd;
}

}  // namespace

// A thread that writes one buffer at a time to the file, in the order they are handed over.
struct SpillStore::Writer {
  std::mutex mutex;
  std::condition_variable changed;
  std::vector<double> job;  // being written while `busy`
  bool busy = false, done = false;
  std::exception_ptr error;
  std::thread thread;
};

SpillStore::SpillStore(std::int64_t memory_values, bool background_writes)
    : limit_(std::max<std::int64_t>(1, memory_values)) {
  // Reserved, not touched: resident memory grows only with what is appended.
  buffer_.reserve(static_cast<std::size_t>(limit_));
  if (background_writes) writer_ = std::make_unique<Writer>();
}

void SpillStore::stop_writer() {
  if (!writer_ || !writer_->thread.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(writer_->mutex);
    writer_->done = true;
  }
  writer_->changed.notify_all();
  writer_->thread.join();
}

SpillStore::~SpillStore() {
  stop_writer();
  if (mapped_) ::munmap(const_cast<double*>(mapped_), static_cast<std::size_t>(size_) * sizeof(double));
  if (fd_ >= 0) ::close(fd_);
}

void SpillStore::write_all(const std::vector<double>& values) {
  const auto* p = reinterpret_cast<const char*>(values.data());
  std::size_t left = values.size() * sizeof(double);
  while (left > 0) {
    const ssize_t put = ::write(fd_, p, left);
    if (put < 0 && errno == EINTR) continue;
    if (put <= 0) throw std::runtime_error(system_error("cannot write the temporary file"));
    p += put;
    left -= static_cast<std::size_t>(put);
  }
}

void SpillStore::wait_for_writer() {
  std::unique_lock<std::mutex> lock(writer_->mutex);
  writer_->changed.wait(lock, [&] { return !writer_->busy; });
  if (writer_->error) std::rethrow_exception(std::exchange(writer_->error, nullptr));
}

void SpillStore::make_room() {
  if (fd_ < 0) {  // the memory part is full: spill it and go on through a smaller buffer
    fd_ = open_temporary();
    write_all(buffer_);
    std::vector<double>().swap(buffer_);
    buffer_.reserve(kPending);
    if (writer_)
      writer_->thread = std::thread([w = writer_.get(), this] {
        std::unique_lock<std::mutex> lock(w->mutex);
        for (;;) {
          w->changed.wait(lock, [&] { return w->busy || w->done; });
          if (!w->busy) return;
          lock.unlock();
          try {
            write_all(w->job);
          } catch (...) {
            lock.lock();
            w->error = std::current_exception();
            w->busy = false;
            w->changed.notify_all();
            continue;
          }
          lock.lock();
          w->busy = false;
          w->changed.notify_all();
        }
      });
    return;
  }
  if (!writer_) {
    write_all(buffer_);
    buffer_.clear();
    return;
  }
  wait_for_writer();  // hand the full buffer over, take the written one back
  {
    std::lock_guard<std::mutex> lock(writer_->mutex);
    std::swap(writer_->job, buffer_);
    writer_->busy = true;
  }
  writer_->changed.notify_all();
  buffer_.clear();
  buffer_.reserve(kPending);
}

void SpillStore::finish() {
  if (fd_ < 0 || mapped_) return;
  if (writer_) {
    wait_for_writer();
    stop_writer();
  }
  write_all(buffer_);
  std::vector<double>().swap(buffer_);
  void* m = ::mmap(nullptr, static_cast<std::size_t>(size_) * sizeof(double), PROT_READ, MAP_SHARED, fd_, 0);
  mapped_ = m == MAP_FAILED ? nullptr : static_cast<const double*>(m);  // without a mapping: read() only
}

void SpillStore::read(std::int64_t first, std::span<double> out) const {
  if (fd_ < 0) {
    std::copy_n(buffer_.begin() + first, out.size(), out.begin());
    return;
  }
  // pread, not the mapping: a copy does not make the pages resident in this process.
  auto* p = reinterpret_cast<char*>(out.data());
  std::size_t want = out.size_bytes();
  auto offset = static_cast<off_t>(first * static_cast<std::int64_t>(sizeof(double)));
  while (want > 0) {
    const ssize_t got = ::pread(fd_, p, want, offset);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) throw std::runtime_error(system_error("cannot read the temporary file"));
    p += got;
    want -= static_cast<std::size_t>(got);
    offset += got;
  }
}

void SpillStore::release(std::int64_t first, std::int64_t count) const {
  if (!mapped_ || count <= 0) return;
  // Whole pages, rounded outwards: a page still needed is simply mapped again from the page cache.
  static const auto page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
  const auto begin = reinterpret_cast<std::uintptr_t>(mapped_ + first) & ~(page - 1);
  const auto end = reinterpret_cast<std::uintptr_t>(mapped_ + std::min(first + count, size_));
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

// ---- Phase builders ----

namespace {

constexpr std::size_t kFirstValues = std::size_t{1} << 16;  // values that fix the mean taken out
constexpr std::int64_t kMaxCount = std::int64_t{1} << 52;
constexpr std::int64_t kExact = std::int64_t{1} << 53;

// Integer counts: x_{i+1} = x_i + (c_i − t), exact in 64 bits, t the rounded mean of the first
// kFirstValues counts (any integer trend leaves every difference of the phase unchanged; this one
// keeps the phase small). add() returns false when the phase leaves ±2^53, where doubles stop
// being exact integers.
class CountPhase {
 public:
  CountPhase(std::int64_t memory_values, bool background_writes)
      : phase_(std::make_unique<SpillStore>(memory_values, background_writes)) {
    phase_->append(0.0);
    first_.reserve(kFirstValues);
  }
  bool add(std::span<const std::int64_t> cs) {
    for (std::int64_t c : cs)
      if (!add(c)) return false;
    return true;
  }
  bool add(std::int64_t c) {
    if (!trend_known_) [[unlikely]]
      return add_first(c);
    acc_ += c - trend_;
    if (acc_ >= kExact || acc_ <= -kExact) return false;
    phase_->append(static_cast<double>(acc_));
    return true;
  }
  std::int64_t samples() const { return phase_->size() - 1 + (trend_known_ ? 0 : static_cast<std::int64_t>(first_.size())); }
  bool finish() {
    if (!trend_known_ && !fix_trend()) return false;
    phase_->finish();
    return true;
  }
  std::unique_ptr<SpillStore> take() { return std::move(phase_); }

 private:
  [[gnu::noinline]] bool add_first(std::int64_t c) {
    first_.push_back(c);
    return first_.size() < kFirstValues || fix_trend();
  }
  bool fix_trend() {
    long double total = 0.0L;
    for (std::int64_t c : first_) total += static_cast<long double>(c);
    trend_ = first_.empty() ? 0 : static_cast<std::int64_t>(std::llround(total / static_cast<long double>(first_.size())));
    trend_known_ = true;
    std::vector<std::int64_t> first;
    first.swap(first_);
    for (std::int64_t c : first)
      if (!add(c)) return false;
    return true;
  }
  std::unique_ptr<SpillStore> phase_;
  std::vector<std::int64_t> first_;
  bool trend_known_ = false;
  std::int64_t trend_ = 0, acc_ = 0;
};

// Rates: x_{i+1} = x_i + τ0·s·(y_i − ȳ0) summed in 80-bit long double, ȳ0 the mean of the first
// kFirstValues rates. The rest of the mean is a linear trend of the phase, which no second or
// third difference sees (docs/allan.md §Precision).
class RatePhase {
 public:
  RatePhase(std::int64_t memory_values, bool background_writes, long double step)
      : phase_(std::make_unique<SpillStore>(memory_values, background_writes)), step_(step) {
    phase_->append(0.0);
    first_.reserve(kFirstValues);
  }
  void add(double y) {
    if (!mean_known_) [[unlikely]]
      return add_first(y);
    acc_ += (static_cast<long double>(y) - mean_) * step_;
    phase_->append(static_cast<double>(acc_));
  }
  void add(std::span<const double> ys) {
    std::size_t i = 0;
    for (; i < ys.size() && !mean_known_; ++i) add_first(ys[i]);
    long double acc = acc_;  // in a register for the loop
    SpillStore& phase = *phase_;
    for (; i < ys.size(); ++i) phase.append(static_cast<double>(acc += (static_cast<long double>(ys[i]) - mean_) * step_));
    acc_ = acc;
  }
  std::int64_t samples() const { return phase_->size() - 1 + static_cast<std::int64_t>(first_.size()); }
  void finish() {
    if (!mean_known_) fix_mean();
    phase_->finish();
  }
  std::unique_ptr<SpillStore> take() { return std::move(phase_); }

 private:
  [[gnu::noinline]] void add_first(double y) {
    first_.push_back(y);
    if (first_.size() == kFirstValues) fix_mean();
  }
  void fix_mean() {
    long double total = 0.0L;
    for (double y : first_) total += y;
    mean_ = first_.empty() ? 0.0L : total / static_cast<long double>(first_.size());
    mean_known_ = true;
    std::vector<double> first;
    first.swap(first_);
    for (double y : first) add(y);
  }
  std::unique_ptr<SpillStore> phase_;
  long double step_;
  std::vector<double> first_;
  bool mean_known_ = false;
  long double mean_ = 0.0L, acc_ = 0.0L;
};

// ---- Text records ----

bool blank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

// Fields of one line: runs of blanks (delim ' ') or separated by delim, each trimmed.
std::vector<std::string_view> split(std::string_view line, char delim) {
  std::vector<std::string_view> out;
  if (delim == ' ') {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && blank(line[i])) ++i;
      std::size_t j = i;
      while (j < line.size() && !blank(line[j])) ++j;
      if (j > i) out.push_back(line.substr(i, j - i));
      i = j;
    }
    return out;
  }
  std::size_t start = 0;
  for (;;) {
    const std::size_t k = line.find(delim, start);
    out.push_back(trim(line.substr(start, k == std::string_view::npos ? k : k - start)));
    if (k == std::string_view::npos) break;
    start = k + 1;
  }
  return out;
}

// A number as std::from_chars reads it (with an optional leading '+'), inf and nan included:
// the test for a header line, which holds at least one field that is not a number.
bool is_number(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double v;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return !s.empty() && p == s.data() + s.size() && (ec == std::errc() || ec == std::errc::result_out_of_range);
}

// The file, read in chunks into one buffer: the parser works on whole lines (whole fields for a
// one-line record), the unread rest is moved to the front before the next read. At the end of
// the file a '\n' is added if the last line has none, so every line ends with one.
class Chunks {
 public:
  Chunks(std::string path, int fd) : path_(std::move(path)), fd_(fd), buffer_(kChunk + 1) {}
  char* begin() { return buffer_.data() + at_; }
  char* end() { return buffer_.data() + have_; }
  bool eof() const { return eof_; }
  int fd() const { return fd_; }
  void consume_to(const char* p) { at_ = static_cast<std::size_t>(p - buffer_.data()); }
  /// Reads more; returns false at the end of the file (nothing more to add).
  bool more() {
    if (eof_) return false;
    if (at_ > 0) {
      std::memmove(buffer_.data(), buffer_.data() + at_, have_ - at_);
      have_ -= at_;
      at_ = 0;
    }
    if (have_ + kChunk / 2 > buffer_.size() - 1) {  // a line longer than the buffer: grow
      if (buffer_.size() > kMaxLine) throw InputError(path_ + ": a line longer than 64 MB");
      buffer_.resize(buffer_.size() * 2);
    }
    for (;;) {
      const ssize_t got = ::read(fd_, buffer_.data() + have_, buffer_.size() - 1 - have_);
      if (got < 0 && errno == EINTR) continue;
      if (got < 0) throw InputError(system_error(path_ + ": read error"));
      if (got == 0) {
        eof_ = true;
        if (have_ > 0 && buffer_[have_ - 1] != '\n') buffer_[have_++] = '\n';
        return have_ > at_;
      }
      have_ += static_cast<std::size_t>(got);
      return true;
    }
  }

 private:
  static constexpr std::size_t kChunk = std::size_t{1} << 20;
  static constexpr std::size_t kMaxLine = std::size_t{1} << 26;
  std::string path_;
  int fd_;
  std::vector<char> buffer_;
  std::size_t at_ = 0, have_ = 0;
  bool eof_ = false;
};

struct Layout {
  enum Kind { one_per_line, one_line } kind = one_per_line;
  char delim = ' ';           // ',', ';' or ' ' (runs of blanks)
  std::size_t column = 0;     // the field used (one per line)
  bool header = false;        // the file names its columns; false: exactly one value per line
  std::string name;
};

struct LineError {
  std::int64_t line = 0;  // 1-based, counted from where the parse began
  std::string what;
};

// Parses a number at p (after an optional '+'); returns the end of it, or nullptr.
template <class Value>
const char* number(const char* p, const char* e, Value& v) {
  if (*p == '+') {
    ++p;
    if (*p == '-' || *p == '+') return nullptr;
  }
  const auto [q, ec] = std::from_chars(p, e, v);
  return ec == std::errc() ? q : nullptr;
}

// A field's text for a message: up to the next separator.
std::string field_text(const char* p, char delim) {
  const char* q = p;
  while (*q != '\n' && *q != delim && !(delim == ' ' && blank(*q))) ++q;
  return std::string(trim(std::string_view(p, static_cast<std::size_t>(q - p))));
}

template <class Value>
std::string expected(const char* field, char delim) {
  const std::string text = field_text(field, delim);
  if constexpr (std::is_integral_v<Value>) return "expected an integer count, got '" + text + "'";
  return is_number(text) ? "expected a finite number, got '" + text + "'" : "expected a number, got '" + text + "'";
}

// What a value may be: finite (rates), within ±2^52 (counts). nullptr or what is wrong.
template <class Value>
const char* value_error(Value v) {
  if constexpr (std::is_integral_v<Value>) return v > kMaxCount || v < -kMaxCount ? "count out of range (|c| > 2^52)" : nullptr;
  return std::isfinite(v) ? nullptr : "";  // "": the field's text says it (expected a finite number)
}

// Whole lines [p, e) (e just after a '\n') of a one-value-per-line layout into sink(value);
// `line` counts the lines passed. False on the first bad line, described in err.
template <class Value, class Sink>
bool parse_lines(const Layout& layout, const char* p, const char* e, std::int64_t& line, Sink& sink, LineError& err) {
  const char d = layout.delim;
  auto fail = [&](std::string what) {
    err = {line, std::move(what)};
    return false;
  };
  while (p < e) {
    ++line;
    while (blank(*p)) ++p;
    if (*p == '\n' || *p == '#') {  // empty or comment
      p = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p))) + 1;
      continue;
    }
    for (std::size_t k = 0; k < layout.column; ++k) {  // to the chosen field
      if (d == ' ') {
        while (!blank(*p) && *p != '\n') ++p;
        while (blank(*p)) ++p;
      } else {
        while (*p != d && *p != '\n') ++p;
        if (*p == d) ++p;
      }
      if (*p == '\n') return fail("missing column '" + layout.name + "'");
    }
    while (blank(*p)) ++p;
    if ((d != ' ' && *p == d) || *p == '\n') return fail("missing column '" + layout.name + "'");
    Value v;
    const char* q = number<Value>(p, e, v);
    if (!q || !(*q == '\n' || *q == d || blank(*q))) return fail(expected<Value>(p, d));
    if (const char* bad = value_error(v)) return fail(*bad ? bad : expected<Value>(p, d));
    while (blank(*q)) ++q;
    if (*q != '\n') {
      if (!layout.header) return fail("more than one value on the line (a file without a header has one column)");
      q = static_cast<const char*>(std::memchr(q, '\n', static_cast<std::size_t>(e - q)));
    }
    sink(v);
    p = q + 1;
  }
  return true;
}

// The first content line decides the layout (docs/allan-input.md); then the data, whole lines
// (whole fields for a one-line record) at a time. Errors name the file and the line and, on a
// one-line record, the value's index.
class TextParser {
 public:
  TextParser(std::string path, Chunks& chunks) : path_(std::move(path)), in_(chunks) {}

  [[noreturn]] void fail(std::int64_t line, const std::string& what) const {
    throw InputError(path_ + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + what);
  }
  std::int64_t lines() const { return line_; }

  /// Finds the first content line and decides the layout; consumes a header line. Returns
  /// false for a file without content.
  bool detect(const std::string& channel, Layout& layout) {
    constexpr std::size_t kJudge = std::size_t{1} << 16;  // a first line longer than this is judged by its start
    for (;;) {
      char* p = in_.begin();
      char* e = in_.end();
      char* nl = static_cast<char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p)));
      if (!nl && static_cast<std::size_t>(e - p) < kJudge) {
        if (in_.more()) continue;
        return false;
      }
      std::string_view view(p, static_cast<std::size_t>((nl ? nl : e) - p));
      if (!nl)  // the start of a long line: its last field may be cut
        while (!view.empty() && !blank(view.back()) && view.back() != ',' && view.back() != ';') view.remove_suffix(1);
      const std::string_view content = trim(view);
      if (content.empty() || content.front() == '#') {  // skipped
        if (!nl) {
          if (!in_.more()) return false;
          continue;
        }
        ++line_;
        in_.consume_to(nl + 1);
        continue;
      }
      // The first content line (or the start of it: a one-line record of many values).
      layout.delim = content.find(',') != std::string_view::npos   ? ','
                     : content.find(';') != std::string_view::npos ? ';'
                                                                    : ' ';
      std::vector<std::string_view> fields = split(content, layout.delim);
      if (fields.size() > 1 && fields.back().empty()) fields.pop_back();  // a trailing delimiter
      // A header names its columns: no field of it is a number (a line of numbers with a word
      // among them is data with a bad value, reported as such).
      const bool header =
          std::none_of(fields.begin(), fields.end(), [](std::string_view s) { return s.empty() || is_number(s); });
      if (!header) {
        if (!channel.empty()) fail(line_ + 1, "--channel given but the file has no header line naming its columns");
        layout.kind = nl && fields.size() == 1 ? Layout::one_per_line : Layout::one_line;
        layout.name = layout.kind == Layout::one_per_line ? "1" : "line " + std::to_string(line_ + 1);
        return true;
      }
      if (!nl) {  // a header line longer than kJudge: read all of it
        if (!in_.more()) return false;
        continue;
      }
      layout.header = true;
      if (channel.empty()) {
        if (fields.size() != 1) fail(line_ + 1, std::to_string(fields.size()) + " columns: choose one with --channel NAME");
      } else {
        const auto it = std::find(fields.begin(), fields.end(), channel);
        if (it == fields.end()) {
          std::string names;
          for (auto s : fields) names.append(names.empty() ? "" : ", ").append(s);
          fail(line_ + 1, "no column '" + channel + "' (columns: " + names + ")");
        }
        layout.column = static_cast<std::size_t>(it - fields.begin());
      }
      layout.name = std::string(fields[layout.column]);
      ++line_;
      in_.consume_to(nl + 1);
      return true;
    }
  }

  /// The rest of a one-value-per-line file into sink(value).
  template <class Value, class Sink>
  void parse_lines(const Layout& layout, Sink& sink) {
    for (;;) {
      char* p = in_.begin();
      char* last = in_.end();
      while (last > p && last[-1] != '\n') --last;  // whole lines only
      if (last == p) {
        if (in_.more()) continue;
        return;
      }
      LineError err;
      if (!bench::parse_lines<Value>(layout, p, last, line_, sink, err)) fail(err.line, err.what);
      in_.consume_to(last);
    }
  }

  /// A one-line record: fields up to the last separator in the buffer at a time; a later
  /// content line is an error.
  template <class Value, class Sink>
  void parse_row(const Layout& layout, Sink& sink) {
    const char d = layout.delim;
    const auto separator = [d](char c) { return c == '\n' || c == d || blank(c); };
    ++line_;
    std::int64_t index = 0;
    bool line_done = false;
    auto bad = [&](const std::string& what) { fail(line_, "value " + std::to_string(index + 1) + ": " + what); };
    for (;;) {
      char* p = in_.begin();
      char* e = in_.end();
      if (line_done) {  // only empty and comment lines may follow
        char* nl = static_cast<char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p)));
        if (!nl) {
          if (in_.more()) continue;
          return;
        }
        ++line_;
        const std::string_view rest = trim(std::string_view(p, static_cast<std::size_t>(nl - p)));
        if (!rest.empty() && rest.front() != '#')
          fail(line_, "a second line of values after line " + std::to_string(line_ - 1) + "'s " + std::to_string(index) +
                          " (a record on one line; a table needs a header line naming its columns)");
        in_.consume_to(nl + 1);
        continue;
      }
      char* last = e;
      while (last > p && !separator(last[-1])) --last;
      if (last == p) {
        if (in_.more()) continue;
        return;
      }
      bool need_more = false;
      while (p < last) {
        while (p < last && blank(*p)) ++p;
        if (p == last) break;
        if (*p == '\n') {
          ++p;
          line_done = true;
          break;
        }
        if (*p == d) {  // an empty field, or the trailing delimiter of the line
          const char* q = p + 1;
          while (q < last && blank(*q)) ++q;
          if (q == last) {  // decided by what follows
            need_more = true;
            break;
          }
          if (*q != '\n') bad("empty");
          p = const_cast<char*>(q);
          continue;
        }
        Value v;
        const char* q = number<Value>(p, last, v);
        if (!q || !separator(*q)) bad(expected<Value>(p, d));
        if (const char* wrong = value_error(v)) bad(*wrong ? wrong : expected<Value>(p, d));
        while (q < last && blank(*q)) ++q;
        if (d != ' ' && q < last && *q == d) ++q;
        sink(v);
        ++index;
        p = const_cast<char*>(q);
      }
      in_.consume_to(p);
      if (need_more && !in_.more()) return;
    }
  }

 private:
  std::string path_;
  Chunks& in_;
  std::int64_t line_ = 0;  // lines consumed
};

// A one-value-per-line file parsed by `threads` threads: each takes the next block of whole
// lines (read in file order under a lock), parses it into values on its own, and hands them to
// `add` in file order (a turn per block), so the phase is built exactly as by one thread. The
// first bad line in file order is the error reported.
template <class Value, class Add>
void parse_lines_in_parallel(const std::string& path, const Layout& layout, Chunks& chunks, std::int64_t lines_before,
                             int threads, Add&& add) {
  constexpr std::size_t kBlock = std::size_t{1} << 20;
  std::mutex read_mutex, turn_mutex;
  std::condition_variable turn_changed;
  std::vector<char> carry(chunks.begin(), chunks.end());  // what the sequential reader had buffered
  bool eof = chunks.eof();
  std::int64_t next_block = 0, turn = 0, lines = lines_before;
  bool stop = false;
  std::string error;
  std::exception_ptr failure;
  // Under read_mutex: the next block of whole lines (ends with '\n'); false at the end.
  auto read_block = [&](std::vector<char>& text, std::int64_t& index) {
    text.swap(carry);
    carry.clear();
    while (!eof && (text.size() < kBlock || !std::memchr(text.data(), '\n', text.size()))) {
      const std::size_t had = text.size();
      text.resize(had + kBlock);
      ssize_t got;
      do got = ::read(chunks.fd(), text.data() + had, kBlock);
      while (got < 0 && errno == EINTR);
      if (got < 0) throw InputError(system_error(path + ": read error"));
      text.resize(had + static_cast<std::size_t>(got));
      eof = got == 0;
    }
    if (eof && !text.empty() && text.back() != '\n') text.push_back('\n');
    std::size_t end = text.size();
    while (end > 0 && text[end - 1] != '\n') --end;
    carry.assign(text.begin() + static_cast<std::ptrdiff_t>(end), text.end());
    text.resize(end);
    if (text.empty()) return false;
    index = next_block++;
    return true;
  };
  auto worker = [&] {
    std::vector<char> text;
    std::vector<Value> values;
    for (;;) {
      std::int64_t index = 0;
      LineError err;
      bool ok = true;
      std::int64_t block_lines = 0;
      try {
        {
          std::lock_guard<std::mutex> lock(read_mutex);
          if (stop || !read_block(text, index)) return;
        }
        values.clear();
        auto keep = [&](Value v) { values.push_back(v); };
        ok = parse_lines<Value>(layout, text.data(), text.data() + text.size(), block_lines, keep, err);
      } catch (...) {
        std::lock_guard<std::mutex> lock(turn_mutex);
        if (!failure) failure = std::current_exception();
        stop = true;
        turn_changed.notify_all();
        return;
      }
      std::unique_lock<std::mutex> lock(turn_mutex);
      turn_changed.wait(lock, [&] { return stop || turn == index; });
      if (stop) return;
      lock.unlock();
      std::string refused;  // the builder's verdict, in file order
      if (!ok) refused = path + ":" + std::to_string(lines + err.line) + ": " + err.what;
      else if (!add(std::span<const Value>(values)))
        refused = path + ": cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)";
      lock.lock();
      lines += block_lines;
      ++turn;
      if (!refused.empty()) {
        error = refused;
        stop = true;
      }
      turn_changed.notify_all();
    }
  };
  {
    std::vector<std::jthread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
    worker();
  }
  if (failure) std::rethrow_exception(failure);
  if (!error.empty()) throw InputError(error);
}

constexpr std::int64_t kMinSamples = 8;

std::string too_few(std::int64_t n) {
  return "only " + std::to_string(n) + " samples; the Allan analysis needs at least " + std::to_string(kMinSamples);
}

const char* const kCountOverflow = "cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)";

}  // namespace

AllanInput load_allan_input(const std::string& path, const AllanInputOptions& o) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError(system_error(path + ": cannot open"));
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
  struct stat st{};
  const bool big = ::fstat(fd, &st) == 0 && st.st_size > (std::int64_t{8} << 20);
  Chunks chunks(path, fd);
  if (chunks.more() && chunks.end() - chunks.begin() >= 16 && std::memcmp(chunks.begin(), "SQLite format 3", 16) == 0)
    throw InputError(path + ": a run store is not a text record: use fogcal allan STORE.db --channel gx|gy|gz (docs/allan-input.md)");

  TextParser parser(path, chunks);
  Layout layout;
  AllanInput in;
  if (!parser.detect(o.channel, layout)) throw InputError(path + ": " + too_few(0));
  in.column = layout.name;
  const bool parallel = o.threads > 1 && big && layout.kind == Layout::one_per_line;
  // The values into a phase builder, one parse or another.
  auto parse = [&](auto value_type, auto& add) {
    using Value = decltype(value_type);
    if (parallel) return parse_lines_in_parallel<Value>(path, layout, chunks, parser.lines(), o.threads, add);
    // Values a batch at a time, so that the builder's sum stays in a register.
    std::vector<Value> batch;
    batch.reserve(4096);
    bool overflow = false;
    auto sink = [&](Value v) {
      batch.push_back(v);
      if (batch.size() == 4096) {
        overflow = overflow || !add(std::span<const Value>(batch));
        batch.clear();
      }
    };
    if (layout.kind == Layout::one_line) parser.parse_row<Value>(layout, sink);
    else parser.parse_lines<Value>(layout, sink);
    overflow = overflow || !add(std::span<const Value>(batch));
    if (overflow) throw InputError(path + ": " + kCountOverflow);
  };
  if (o.kind == AllanInputKind::counts) {
    CountPhase phase(o.memory_values, o.threads > 1);
    auto add = [&](std::span<const std::int64_t> c) { return phase.add(c); };
    parse(std::int64_t{}, add);
    in.samples = phase.samples();
    if (in.samples < kMinSamples) throw InputError(path + ": " + too_few(in.samples));
    if (!phase.finish()) throw InputError(path + ": " + kCountOverflow);
    in.phase = phase.take();
    in.phase_scale = o.scale;
    return in;
  }
  RatePhase phase(o.memory_values, o.threads > 1, static_cast<long double>(o.sample_period) * static_cast<long double>(o.scale));
  auto add = [&](std::span<const double> y) {
    phase.add(y);
    return true;
  };
  parse(double{}, add);
  in.samples = phase.samples();
  if (in.samples < kMinSamples) throw InputError(path + ": " + too_few(in.samples));
  phase.finish();
  in.phase = phase.take();
  in.phase_scale = 1.0;
  return in;
}

AllanInput allan_input_from_counts(CountStream& stream, const AllanInputOptions& o) {
  const std::string name = stream.name();
  auto fail = [&](const std::string& what) { throw InputError(name + ": " + what); };
  CountPhase phase(o.memory_values, o.threads > 1);
  std::vector<std::int64_t> chunk(1 << 16);
  std::int64_t frame = 0;
  while (const std::size_t got = stream.next(chunk)) {
    for (std::size_t i = 0; i < got; ++i, ++frame) {
      const std::int64_t c = chunk[i];
      if (c > kMaxCount || c < -kMaxCount)
        fail("count " + std::to_string(c) + " at frame " + std::to_string(frame) + " out of range (|c| > 2^52)");
      if (!phase.add(c)) fail("cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)");
    }
  }
  AllanInput in;
  in.samples = phase.samples();
  if (in.samples < kMinSamples) fail(too_few(in.samples));
  if (!phase.finish()) fail("cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)");
  in.phase = phase.take();
  in.phase_scale = o.scale;
  in.column = name;
  return in;
}

// ---- Run-store records ----

bool is_run_store(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char head[16] = {};
  in.read(head, sizeof head);
  return in.gcount() == 16 && std::memcmp(head, "SQLite format 3", 16) == 0;
}

namespace {

/// One gyro channel of a completed record step, frame by frame from the store.
class StoreRecordStream final : public CountStream {
 public:
  StoreRecordStream(std::unique_ptr<FrameReader> reader, std::size_t channel, std::uint32_t first, std::size_t samples,
                    std::string name)
      : reader_(std::move(reader)), channel_(channel), first_(first), left_(samples), name_(std::move(name)) {}
  std::size_t next(std::span<std::int64_t> out) override {
    std::size_t n = 0;
    while (n < out.size() && left_ > 0) {
      if (at_ == have_) {
        have_ = reader_->read(buffer_);
        at_ = 0;
        if (have_ == 0) throw InputError(name_ + ": the store holds fewer frames than the record's summary");
      }
      const wire::probe::DataFrame& f = buffer_[at_++];
      if (!started_) {
        if (f.sequence != first_) continue;  // the move and settling before the record
        started_ = true;
      }
      out[n++] = f.gyro[channel_];
      --left_;
    }
    return n;
  }
  std::string name() const override { return name_; }

 private:
  std::unique_ptr<FrameReader> reader_;
  std::size_t channel_;
  std::uint32_t first_;
  std::size_t left_;
  std::string name_;
  std::array<wire::probe::DataFrame, 1024> buffer_{};
  std::size_t at_ = 0, have_ = 0;
  bool started_ = false;
};

}  // namespace

StoreRecord load_store_record(const std::string& path, const StoreRecordChoice& c, int threads, std::int64_t memory_values) {
  const auto store = RunStore::open_existing(path);
  const std::int64_t id = c.run ? *c.run : store->latest_run().value_or(0);
  if (id == 0) throw InputError(path + ": the store holds no run");
  const RunHeader h = store->run(id);
  const std::string where = path + " run " + std::to_string(id);
  if (c.rate > 0.0 && std::abs(c.rate - h.sample_rate) > 1e-9 * h.sample_rate)
    throw InputError(where + ": --rate " + std::to_string(c.rate) + " Hz, but the run's probe ran at " +
                     std::to_string(h.sample_rate) + " Hz (leave --rate out)");
  const calib::Plan plan = parse_plan(h.plan_text, where + " (plan)");
  std::vector<std::pair<std::string, StepRecord>> records;
  for (const StepRecord& r : store->steps(id))
    if (r.noise_record && r.index < plan.steps.size())
      if (const auto* re = std::get_if<calib::RecordStep>(&plan.steps[r.index])) records.emplace_back(re->label, r);
  std::string labels;
  for (const auto& [label, r] : records) labels += (labels.empty() ? "'" : ", '") + label + "'";
  if (records.empty())
    throw InputError(where + ": no completed record step (a plan position's `record = {...}`, docs/plan-format.md)");
  const StepRecord* chosen = nullptr;
  std::string label;
  for (const auto& [l, r] : records)
    if (c.record.empty() ? records.size() == 1 : l == c.record) chosen = &r, label = l;
  if (!chosen)
    throw InputError(where + (c.record.empty() ? ": several record steps, choose one with --record: "
                                               : ": no completed record step '" + c.record + "'; it has ") +
                     labels);
  const std::array<std::string, 3> channels = {"gx", "gy", "gz"};
  const auto channel = static_cast<std::size_t>(std::find(channels.begin(), channels.end(), c.channel) - channels.begin());
  if (channel == channels.size())
    throw InputError(where + ": --channel " + (c.channel.empty() ? std::string("is needed") : "'" + c.channel + "' is not a gyro") +
                     " (gx, gy or gz)");
  AllanInputOptions io;
  io.kind = AllanInputKind::counts;
  io.sample_period = 1.0 / h.sample_rate;
  io.scale = 1.0 / h.nominal.gyro;  // rad per count, the probe type's nominal scale
  io.memory_values = memory_values;
  io.threads = threads;
  StoreRecordStream stream(store->read_frames(id, chosen->index, chosen->attempt), channel,
                           static_cast<std::uint32_t>(chosen->first_sequence),
                           std::get<calib::StaticPoint>(chosen->summary).samples, where + " record '" + label + "' " + c.channel);
  StoreRecord out{allan_input_from_counts(stream, io), h.sample_rate};
  out.input.column = "record '" + label + "' " + c.channel;
  return out;
}

}  // namespace fogcal::bench
