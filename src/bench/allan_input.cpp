#include "fogcal/bench/allan_input.hpp"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string_view>

#include "fogcal/bench/plan_file.hpp"

namespace fogcal::bench {

SpillStore::SpillStore(std::int64_t memory_values) : limit_(std::max<std::int64_t>(1, memory_values)) {}
SpillStore::~SpillStore() {
  if (file_) std::fclose(file_);
}

void SpillStore::append(double v) {
  memory_.push_back(v);
  ++size_;
  if (static_cast<std::int64_t>(memory_.size()) >= limit_ || (file_ && memory_.size() >= (1u << 16))) flush();
}

void SpillStore::flush() {
  if (!file_) {
    if (static_cast<std::int64_t>(memory_.size()) < limit_) return;
    file_ = std::tmpfile();
    if (!file_) throw std::runtime_error(std::string("cannot create a temporary file: ") + std::strerror(errno));
  }
  if (!memory_.empty() && std::fwrite(memory_.data(), sizeof(double), memory_.size(), file_) != memory_.size())
    throw std::runtime_error(std::string("cannot write the temporary file: ") + std::strerror(errno));
  memory_.clear();
  memory_.shrink_to_fit();
}

void SpillStore::finish() {
  if (file_) {
    flush();
    if (std::fflush(file_) != 0) throw std::runtime_error("cannot write the temporary file");
  }
}

void SpillStore::read(std::int64_t first, std::span<double> out) const {
  if (!file_) {
    std::copy_n(memory_.begin() + first, out.size(), out.begin());
    return;
  }
  auto* p = reinterpret_cast<char*>(out.data());
  std::size_t want = out.size_bytes();
  auto offset = static_cast<off_t>(first * static_cast<std::int64_t>(sizeof(double)));
  while (want > 0) {
    const ssize_t got = ::pread(fileno(file_), p, want, offset);
    if (got <= 0) throw std::runtime_error("cannot read the temporary file");
    p += got;
    want -= static_cast<std::size_t>(got);
    offset += got;
  }
}

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

void split(std::string_view line, char delim, std::vector<std::string_view>& out) {
  out.clear();
  if (delim == ' ') {  // runs of blanks
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      std::size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
      if (j > i) out.push_back(line.substr(i, j - i));
      i = j;
    }
    return;
  }
  std::size_t start = 0;
  for (;;) {
    const std::size_t k = line.find(delim, start);
    out.push_back(trim(line.substr(start, k == std::string_view::npos ? k : k - start)));
    if (k == std::string_view::npos) break;
    start = k + 1;
  }
}

bool parse_double(std::string_view s, double& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc() && p == s.data() + s.size() && std::isfinite(v);
}

bool parse_count(std::string_view s, std::int64_t& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc() && p == s.data() + s.size();
}

// Calls f(line_number, line) for every line, reading in large chunks.
template <class F>
void for_each_line(std::FILE* f, F&& fn) {
  std::vector<char> buf(1 << 20);
  std::string carry;
  std::int64_t line_no = 0;
  std::size_t got;
  while ((got = std::fread(buf.data(), 1, buf.size(), f)) > 0) {
    std::string_view chunk(buf.data(), got);
    std::size_t start = 0;
    for (;;) {
      const std::size_t nl = chunk.find('\n', start);
      if (nl == std::string_view::npos) {
        carry.append(chunk.substr(start));
        break;
      }
      ++line_no;
      if (!carry.empty()) {
        carry.append(chunk.substr(start, nl - start));
        fn(line_no, std::string_view(carry));
        carry.clear();
      } else {
        fn(line_no, chunk.substr(start, nl - start));
      }
      start = nl + 1;
    }
  }
  if (!carry.empty()) fn(++line_no, std::string_view(carry));
}

// The exact phase of integer counts in one pass plus one sequential pass: the raw 64-bit running
// sum goes to a spill store as int64 bit patterns; the integer trend round(mean)·i, known only at
// the end, is removed when the phase store is written.
class CountPhaseBuilder {
 public:
  CountPhaseBuilder(std::string name, std::int64_t memory_values) : name_(std::move(name)), raw_(memory_values),
                                                                    memory_(memory_values) {}
  // Returns false if the running sum would leave ±2^62.
  bool add(std::int64_t c) {
    acc_ += c;
    if (acc_ >= kLimit || acc_ <= -kLimit) return false;
    double bits;
    std::memcpy(&bits, &acc_, sizeof bits);
    raw_.append(bits);
    ++n_;
    return true;
  }
  std::int64_t size() const { return n_; }
  AllanInput finish(double rad_per_count) {
    raw_.finish();
    AllanInput in;
    in.samples = n_;
    in.phase_scale = rad_per_count;
    in.phase = std::make_unique<SpillStore>(memory_);
    in.phase->append(0.0);
    if (n_ == 0) return in;
    const auto trend = static_cast<std::int64_t>(std::llround(static_cast<long double>(acc_) / static_cast<long double>(n_)));
    std::vector<double> block;
    constexpr std::int64_t kExact = std::int64_t{1} << 53;
    for (std::int64_t i = 0; i < n_; i += 1 << 16) {
      block.resize(static_cast<std::size_t>(std::min<std::int64_t>(1 << 16, n_ - i)));
      raw_.read(i, block);
      for (std::size_t j = 0; j < block.size(); ++j) {
        std::int64_t cum;
        std::memcpy(&cum, &block[j], sizeof cum);
        const std::int64_t x = cum - trend * (i + static_cast<std::int64_t>(j) + 1);  // exact
        if (x >= kExact || x <= -kExact)
          throw InputError(name_ + ": cumulative count exceeds 2^53 even without its trend");
        in.phase->append(static_cast<double>(x));
      }
    }
    in.phase->finish();
    return in;
  }

 private:
  static constexpr std::int64_t kLimit = std::int64_t{1} << 62;
  std::string name_;
  SpillStore raw_;
  std::int64_t memory_;
  std::int64_t acc_ = 0, n_ = 0;
};

}  // namespace

AllanInput load_allan_input(const std::string& path, const AllanInputOptions& o) {
  auto fail = [&](std::int64_t line, const std::string& what) -> void {
    throw InputError(path + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + what);
  };
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!f) fail(0, std::string("cannot open: ") + std::strerror(errno));
  char magic[16] = {};
  if (std::fread(magic, 1, 16, f.get()) == 16 && std::memcmp(magic, "SQLite format 3", 16) == 0)
    fail(0, "a run store is not a text record: use fogcal allan STORE.db --channel gx|gy|gz (docs/allan-input.md)");
  std::rewind(f.get());

  const bool counts = o.kind == AllanInputKind::counts;
  // Rates: raw values first (the mean is needed before the phase); counts: the running sum directly.
  SpillStore raw(counts ? 1 : o.memory_values);
  CountPhaseBuilder count_phase(path, o.memory_values);
  long double sum = 0.0L;
  char delim = 0;
  std::int64_t column = -1;  // index of the channel
  std::string column_name;
  std::vector<std::string_view> fields;
  for_each_line(f.get(), [&](std::int64_t line_no, std::string_view line) {
    line = trim(line);
    if (line.empty() || line.front() == '#') return;
    if (delim == 0) {  // the first content line fixes the delimiter and tells if there is a header
      delim = line.find(',') != std::string_view::npos ? ',' : line.find(';') != std::string_view::npos ? ';' : ' ';
      split(line, delim, fields);
      double probe;
      bool header = false;
      for (auto s : fields) header = header || !parse_double(s, probe);
      if (header) {
        if (o.channel.empty()) {
          if (fields.size() != 1)
            fail(line_no, std::to_string(fields.size()) + " columns: choose one with --channel NAME");
          column = 0;
        } else {
          for (std::size_t k = 0; k < fields.size(); ++k)
            if (fields[k] == o.channel) column = static_cast<std::int64_t>(k);
          if (column < 0) {
            std::string names;
            for (auto s : fields) {
              if (!names.empty()) names.append(", ");
              names.append(s);
            }
            fail(line_no, "no column '" + o.channel + "' (columns: " + names + ")");
          }
        }
        column_name = std::string(fields[static_cast<std::size_t>(column)]);
        return;
      }
      if (!o.channel.empty()) fail(line_no, "--channel given but the file has no header line naming its columns");
      if (fields.size() != 1) fail(line_no, std::to_string(fields.size()) + " columns but no header: name them to use --channel");
      column = 0;
      column_name.assign(1, '1');  // not = "1": GCC 12 -Wrestrict false positive (PR 105329)
    }
    split(line, delim, fields);
    if (static_cast<std::int64_t>(fields.size()) <= column)
      fail(line_no, "missing column '" + column_name + "'");
    const std::string_view s = fields[static_cast<std::size_t>(column)];
    double v;
    if (counts) {
      std::int64_t c;
      if (!parse_count(s, c)) fail(line_no, "expected an integer count, got '" + std::string(s) + "'");
      if (c > (std::int64_t{1} << 52) || c < -(std::int64_t{1} << 52)) fail(line_no, "count out of range (|c| > 2^52)");
      if (!count_phase.add(c)) fail(line_no, "cumulative count overflows");
      return;
    }
    if (!parse_double(s, v)) fail(line_no, "expected a number, got '" + std::string(s) + "'");
    sum += v;
    raw.append(v);
  });
  if (std::ferror(f.get())) fail(0, "read error");
  const std::int64_t n = counts ? count_phase.size() : (raw.finish(), raw.size());
  if (n < 8) fail(0, "only " + std::to_string(n) + " samples; the Allan analysis needs at least 8");
  if (counts) {
    AllanInput in = count_phase.finish(o.scale);
    in.column = column_name;
    return in;
  }

  AllanInput in;
  in.samples = n;
  in.column = column_name;
  in.phase = std::make_unique<SpillStore>(o.memory_values);
  in.phase->append(0.0);
  std::vector<double> chunk;
  const long double mean = sum / static_cast<long double>(n);
  long double acc = 0.0L;
  const long double dt = o.sample_period * static_cast<long double>(o.scale);
  for (std::int64_t i = 0; i < n; i += 1 << 16) {
    chunk.resize(static_cast<std::size_t>(std::min<std::int64_t>(1 << 16, n - i)));
    raw.read(i, chunk);
    for (double y : chunk) in.phase->append(static_cast<double>(acc += (y - mean) * dt));
  }
  in.phase_scale = 1.0;
  in.phase->finish();
  return in;
}

AllanInput allan_input_from_counts(CountStream& stream, const AllanInputOptions& o) {
  const std::string name = stream.name();
  auto fail = [&](const std::string& what) -> void { throw InputError(name + ": " + what); };
  CountPhaseBuilder builder(name, o.memory_values);
  std::vector<std::int64_t> chunk(1 << 16);
  for (;;) {
    const std::size_t got = stream.next(chunk);
    if (got == 0) break;
    for (std::size_t i = 0; i < got; ++i) {
      const std::int64_t c = chunk[i];
      if (c > (std::int64_t{1} << 52) || c < -(std::int64_t{1} << 52))
        fail("count " + std::to_string(c) + " at frame " + std::to_string(builder.size()) + " out of range (|c| > 2^52)");
      if (!builder.add(c)) fail("cumulative count overflows");
    }
  }
  if (builder.size() < 8) fail("only " + std::to_string(builder.size()) + " samples; the Allan analysis needs at least 8");
  AllanInput in = builder.finish(o.scale);
  in.column = name;
  return in;
}

}  // namespace fogcal::bench
