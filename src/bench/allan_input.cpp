// Allan input: text/CSV records, count streams and run-store record steps turned into phase in
// one pass (docs/allan-input.md).
#include "fogcal/bench/allan_input.hpp"

#include <fcntl.h>
#if defined(__x86_64__)
#include <immintrin.h>
#endif
#include <sys/stat.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <condition_variable>
#include <deque>
#include <atomic>
#include <limits>
#include <mutex>
#include <thread>
#include <stdexcept>
#include <string_view>
#include <type_traits>
#include <utility>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/model/kernel_attributes.hpp"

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

// `size` bytes to the temporary file, at its end.
void write_temporary(int fd, const void* data, std::size_t size) {
  const auto* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t put = ::write(fd, p, size);
    if (put < 0 && errno == EINTR) continue;
    if (put <= 0) throw std::runtime_error(system_error("cannot write the temporary file"));
    p += put;
    size -= static_cast<std::size_t>(put);
  }
}

// `size` bytes of the temporary file from `offset` into out (pread: copied from the page cache, so
// nothing stays resident in this process).
void read_temporary(int fd, void* out, std::size_t size, std::int64_t offset) {
  auto* p = static_cast<char*>(out);
  auto at = static_cast<off_t>(offset);
  while (size > 0) {
    const ssize_t got = ::pread(fd, p, size, at);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) throw std::runtime_error(system_error("cannot read the temporary file"));
    p += got;
    size -= static_cast<std::size_t>(got);
    at += got;
  }
}

}  // namespace

// A thread that writes the buffers handed over to the file, in the order they were handed over.
// The first is the memory part (written while the parse goes on: writing it where it filled up held
// that block's join, and with it every other parsing thread, for as long as 16 MB take to write);
// then buffers of kPending, reused once written.
struct SpillStore::Writer {
  std::mutex mutex;
  std::condition_variable changed;
  std::deque<std::vector<double>> jobs;    // handed over, not yet written; the front is being written
  std::vector<std::vector<double>> spare;  // written buffers of kPending, for the next ones
  bool done = false;
  std::exception_ptr error;  // the first failed write (later jobs are dropped)
  std::thread thread;
};

// Buffers waiting for the writer before an append waits: the memory part's 16 MB take the writer
// ≈ 20 ms, in which a 10^7-line parse makes ≈ 9 MB more (with 4, both parsing threads stalled there).
constexpr std::size_t kMaxQueued = 12;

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
  write_temporary(fd_, values.data(), values.size() * sizeof(double));
}

void SpillStore::start_writer() {
  writer_->thread = std::thread([w = writer_.get(), this] {
    std::unique_lock<std::mutex> lock(w->mutex);
    for (;;) {
      w->changed.wait(lock, [&] { return !w->jobs.empty() || w->done; });
      if (w->jobs.empty()) return;
      const std::vector<double>& job = w->jobs.front();  // a deque's push_back keeps references
      const bool write = !w->error;
      std::exception_ptr failed;
      lock.unlock();
      try {
        if (write) write_all(job);
      } catch (...) {
        failed = std::current_exception();
      }
      lock.lock();
      if (failed) w->error = failed;
      std::vector<double> written = std::move(w->jobs.front());
      w->jobs.pop_front();
      w->changed.notify_all();
      if (written.capacity() <= kPending) {
        written.clear();
        w->spare.push_back(std::move(written));
      } else {  // the memory part: freed, outside the lock
        lock.unlock();
        written = std::vector<double>();
        lock.lock();
      }
    }
  });
}

void SpillStore::wait_for_writer() {
  std::unique_lock<std::mutex> lock(writer_->mutex);
  writer_->changed.wait(lock, [&] { return writer_->jobs.empty(); });
  if (writer_->error) std::rethrow_exception(std::exchange(writer_->error, nullptr));
}

void SpillStore::make_room() {
  const bool first = fd_ < 0;  // the memory part is full: spill it and go on through smaller buffers
  if (first) {
    fd_ = open_temporary();
    if (writer_) start_writer();
  }
  if (!writer_) {
    write_all(buffer_);
    if (first) std::vector<double>().swap(buffer_);
    buffer_.clear();
    buffer_.reserve(kPending);
    return;
  }
  {  // hand the full buffer over, take a written one back
    std::unique_lock<std::mutex> lock(writer_->mutex);
    writer_->changed.wait(lock, [&] { return writer_->jobs.size() < kMaxQueued || writer_->error; });
    if (writer_->error) std::rethrow_exception(std::exchange(writer_->error, nullptr));
    writer_->jobs.push_back(std::move(buffer_));
    buffer_ = std::vector<double>();
    if (!writer_->spare.empty()) {
      buffer_ = std::move(writer_->spare.back());
      writer_->spare.pop_back();
    }
  }
  writer_->changed.notify_all();
  buffer_.clear();
  buffer_.reserve(kPending);
}

void SpillStore::append(std::span<const double> values) {
  while (!values.empty()) {
    if (buffer_.size() == buffer_.capacity()) make_room();
    const std::size_t n = std::min(values.size(), buffer_.capacity() - buffer_.size());
    buffer_.insert(buffer_.end(), values.begin(), values.begin() + static_cast<std::ptrdiff_t>(n));
    size_ += static_cast<std::int64_t>(n);
    values = values.subspan(n);
  }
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
  read_temporary(fd_, out.data(), out.size_bytes(), first * static_cast<std::int64_t>(sizeof(double)));
}

void SpillStore::release(std::int64_t first, std::int64_t count) const {
  if (!mapped_ || count <= 0) return;
  // Whole pages, rounded outwards: a page still needed is simply mapped again from the page cache.
  static const auto page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
  const auto begin = reinterpret_cast<std::uintptr_t>(mapped_ + first) & ~(page - 1);
  const auto end = reinterpret_cast<std::uintptr_t>(mapped_ + std::min(first + count, size_));
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

// ---- CountPhaseStore ----

namespace {

using Int4 = std::int32_t __attribute__((vector_size(16)));
using Word4 = std::uint32_t __attribute__((vector_size(16)));  // the prefix sums, wrapping
using Double4 = double __attribute__((vector_size(32)));
#if defined(__clang__)
#define FOGCAL_SHUFFLE(x, y, i, j, k, l) __builtin_shufflevector(x, y, i, j, k, l)
#else
#define FOGCAL_SHUFFLE(x, y, i, j, k, l) __builtin_shuffle(x, y, Word4{i, j, k, l})
#endif

constexpr std::int64_t kExactPhase = std::int64_t{1} << 53;
constexpr std::int64_t kMaxSlope = std::int64_t{1} << 40;  // beyond it a block keeps its values
constexpr std::size_t kWriteBytes = std::size_t{1} << 20;  // written to the file at a time

// Four residuals of type T from their bytes (memcpy: the store's bytes are not T objects).
using Byte4 = std::int8_t __attribute__((vector_size(4)));
using Short4 = std::int16_t __attribute__((vector_size(8)));
template <class Raw>
FOGCAL_INLINE Word4 widen4(const std::uint8_t* p) {
  Raw r;
  std::memcpy(&r, p, sizeof r);
  return reinterpret_cast<Word4>(__builtin_convertvector(r, Int4));
}
template <class T>
FOGCAL_INLINE Word4 load_int4(const std::uint8_t* p) {
  if constexpr (sizeof(T) == 1) return widen4<Byte4>(p);
  else if constexpr (sizeof(T) == 2) return widen4<Short4>(p);
  else return widen4<Int4>(p);
}

template <class T>
FOGCAL_INLINE std::int32_t residual(const std::uint8_t* e, std::int64_t k) {
  T v;
  std::memcpy(&v, e + k * static_cast<std::int64_t>(sizeof(T)), sizeof v);
  return static_cast<std::int32_t>(v);
}

// Inclusive prefix sum of the four lanes (modulo 2^32: a partial sum of 32-bit residuals may
// wrap, the sums that are values never do).
FOGCAL_INLINE Word4 prefix4(Word4 v) {
  const Word4 zero = {};
  v += FOGCAL_SHUFFLE(v, zero, 4, 0, 1, 2);
  v += FOGCAL_SHUFFLE(v, zero, 4, 4, 0, 1);
  return v;
}

// out[k] = (ramp + slope·k) + (carry + e_0 + … + e_k), k < n. Every term is an integer double
// below 2^53 (the encoder checked the ramp's ends and |carry + Σ e| < 2^31), so each addition is
// exact. Eight values a step as two independent prefix sums, so that the carry's chain is one add.
template <class T>
FOGCAL_INLINE void decode_body(const std::uint8_t* e, std::int64_t n, std::int32_t carry, double ramp, double slope, double* out) {
  std::int64_t k = 0;
  if (n >= 8) {
    const auto c0 = static_cast<std::uint32_t>(carry);
    Word4 c = {c0, c0, c0, c0};
    const double r1 = ramp + slope, r2 = r1 + slope, r3 = r2 + slope;
    Double4 r = {ramp, r1, r2, r3};
    const double s4 = 4.0 * slope;
    const Double4 step4 = {s4, s4, s4, s4};
    for (; k + 8 <= n; k += 8) {
      constexpr auto w = static_cast<std::int64_t>(sizeof(T));
      const Word4 a = prefix4(load_int4<T>(e + k * w)), b = prefix4(load_int4<T>(e + (k + 4) * w));
      const Word4 ta = FOGCAL_SHUFFLE(a, a, 3, 3, 3, 3), tb = FOGCAL_SHUFFLE(b, b, 3, 3, 3, 3);
      const Word4 xa = a + c, xb = b + (c + ta);
      c += ta + tb;
      const Double4 da = __builtin_convertvector(reinterpret_cast<Int4>(xa), Double4) + r;
      r += step4;
      const Double4 db = __builtin_convertvector(reinterpret_cast<Int4>(xb), Double4) + r;
      r += step4;
      std::memcpy(out + k, &da, sizeof da);
      std::memcpy(out + k + 4, &db, sizeof db);
    }
    carry = static_cast<std::int32_t>(c[0]);
    ramp = r[0];
  }
  for (; k < n; ++k) {
    carry += residual<T>(e, k);
    out[k] = ramp + static_cast<double>(carry);
    ramp += slope;
  }
}

// e_0 … e_{k−1} of a block (|Σ| < 2^31, checked when encoded), then its values k0 … k1−1.
template <class T>
FOGCAL_INLINE void decode_window_body(const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope,
                                      double* out) {
  std::int32_t carry = 0;
  for (std::int64_t k = 0; k < k0; ++k) carry += residual<T>(e, k);
  decode_body<T>(e + k0 * static_cast<std::int64_t>(sizeof(T)), k1 - k0, carry, ramp, slope, out);
}

#if defined(__x86_64__) && defined(__GNUC__)
#define FOGCAL_DECODE_AVX2 1
// The same with AVX2 (x86-64-v3): eight values a step, the widening load, the in-lane prefix sums
// and the conversion to double one instruction each (the generic vectors above become scalar
// inserts there). Chosen at run time (decode_window).
template <class T>
__attribute__((target("avx2"))) inline __m256i load_int8x(const std::uint8_t* p) {
  if constexpr (sizeof(T) == 1) return _mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
  else if constexpr (sizeof(T) == 2) return _mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  else return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
}

// Inclusive prefix sum of eight 32-bit lanes (modulo 2^32, as prefix4).
__attribute__((target("avx2"), always_inline)) inline __m256i prefix8(__m256i v) {
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 4));  // prefix sums within each half
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 8));
  const __m256i low = _mm256_shuffle_epi32(v, 0xff);  // the low half's total into the high half
  return _mm256_add_epi32(v, _mm256_permute2x128_si256(low, low, 0x08));
}

// 16 values a step in two independent prefix sums of 8, the ramp in four independent lanes of
// 4 (each addition's latency would otherwise bound the loop); without a slope, no ramp at all.
template <class T, bool Ramp>
__attribute__((target("avx2"))) void decode_window_avx2(const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp,
                                                        double slope, double* out) {
  std::int32_t carry = 0;
  for (std::int64_t k = 0; k < k0; ++k) carry += residual<T>(e, k);
  e += k0 * static_cast<std::int64_t>(sizeof(T));
  const std::int64_t n = k1 - k0;
  std::int64_t k = 0;
  if (n >= 16) {
    constexpr auto w = static_cast<std::int64_t>(sizeof(T));
    __m256i c = _mm256_set1_epi32(carry);
    const __m256i last = _mm256_set1_epi32(7);
    __m256d r[4];
    double lane = ramp;  // ramp + slope·j, j < 16: exact (see decode_body)
    for (auto& v : r) {
      const double a = lane, b = a + slope, cc = b + slope, d = cc + slope;
      v = _mm256_setr_pd(a, b, cc, d);
      lane = d + slope;
    }
    const __m256d step = _mm256_set1_pd(16.0 * slope);
    for (; k + 16 <= n; k += 16) {
      const __m256i v0 = prefix8(load_int8x<T>(e + k * w)), v1 = prefix8(load_int8x<T>(e + (k + 8) * w));
      const __m256i t0 = _mm256_permutevar8x32_epi32(v0, last), t1 = _mm256_permutevar8x32_epi32(v1, last);
      const __m256i x0 = _mm256_add_epi32(v0, c), x1 = _mm256_add_epi32(v1, _mm256_add_epi32(c, t0));
      c = _mm256_add_epi32(c, _mm256_add_epi32(t0, t1));
      _mm256_storeu_pd(out + k, _mm256_add_pd(_mm256_cvtepi32_pd(_mm256_castsi256_si128(x0)), r[0]));
      _mm256_storeu_pd(out + k + 4, _mm256_add_pd(_mm256_cvtepi32_pd(_mm256_extracti128_si256(x0, 1)), r[1]));
      _mm256_storeu_pd(out + k + 8, _mm256_add_pd(_mm256_cvtepi32_pd(_mm256_castsi256_si128(x1)), r[2]));
      _mm256_storeu_pd(out + k + 12, _mm256_add_pd(_mm256_cvtepi32_pd(_mm256_extracti128_si256(x1, 1)), r[3]));
      if constexpr (Ramp)
        for (auto& v : r) v = _mm256_add_pd(v, step);
    }
    carry = _mm256_cvtsi256_si32(c);
    ramp = _mm256_cvtsd_f64(r[0]);
  }
  for (; k < n; ++k) {
    carry += residual<T>(e, k);
    out[k] = ramp + static_cast<double>(carry);
    ramp += slope;
  }
}
#endif

// Values k0 … k1−1 of a block of residuals of `width` bytes (1, 2 or 4).
void decode_window(int width, const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope, double* out);

// Without AVX2 (where the CPU has it, decode_window takes the intrinsics above): no clones.
void decode_window_1(const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope, double* out) {
  decode_window_body<std::int8_t>(e, k0, k1, ramp, slope, out);
}
void decode_window_2(const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope, double* out) {
  decode_window_body<std::int16_t>(e, k0, k1, ramp, slope, out);
}
void decode_window_4(const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope, double* out) {
  decode_window_body<std::int32_t>(e, k0, k1, ramp, slope, out);
}

void decode_window(int width, const std::uint8_t* e, std::int64_t k0, std::int64_t k1, double ramp, double slope, double* out) {
#ifdef FOGCAL_DECODE_AVX2
  static const bool avx2 = __builtin_cpu_supports("avx2");
  if (avx2) {
    if (slope == 0.0) {
      if (width == 1) decode_window_avx2<std::int8_t, false>(e, k0, k1, ramp, slope, out);
      else if (width == 2) decode_window_avx2<std::int16_t, false>(e, k0, k1, ramp, slope, out);
      else decode_window_avx2<std::int32_t, false>(e, k0, k1, ramp, slope, out);
    } else {
      if (width == 1) decode_window_avx2<std::int8_t, true>(e, k0, k1, ramp, slope, out);
      else if (width == 2) decode_window_avx2<std::int16_t, true>(e, k0, k1, ramp, slope, out);
      else decode_window_avx2<std::int32_t, true>(e, k0, k1, ramp, slope, out);
    }
    return;
  }
#endif
  if (width == 1) decode_window_1(e, k0, k1, ramp, slope, out);
  else if (width == 2) decode_window_2(e, k0, k1, ramp, slope, out);
  else decode_window_4(e, k0, k1, ramp, slope, out);
}

// The least and greatest value and step of a block (n ≥ 1), in one pass.
struct Scan {
  std::int64_t x_lo, x_hi, d_lo, d_hi;
};
FOGCAL_CLONES Scan scan_block(const std::int64_t* x, std::int64_t n) {
  Scan r{x[0], x[0], std::numeric_limits<std::int64_t>::max(), std::numeric_limits<std::int64_t>::min()};
  for (std::int64_t k = 1; k < n; ++k) {
    // Wrapping (unsigned): a block with a value beyond ±2^53 is refused after the scan anyway.
    const auto d = static_cast<std::int64_t>(static_cast<std::uint64_t>(x[k]) - static_cast<std::uint64_t>(x[k - 1]));
    r.x_lo = x[k] < r.x_lo ? x[k] : r.x_lo;
    r.x_hi = x[k] > r.x_hi ? x[k] : r.x_hi;
    r.d_lo = d < r.d_lo ? d : r.d_lo;
    r.d_hi = d > r.d_hi ? d : r.d_hi;
  }
  return r;
}

// e_0 = 0, e_k = x_k − x_{k−1} − t, as T.
template <class T>
FOGCAL_INLINE void narrow_body(const std::int64_t* x, std::int64_t n, std::int64_t slope, std::uint8_t* out) {
  T e[CountPhaseStore::kBlock];
  e[0] = 0;
  for (std::int64_t k = 1; k < n; ++k) e[k] = static_cast<T>(x[k] - x[k - 1] - slope);
  std::memcpy(out, e, static_cast<std::size_t>(n) * sizeof(T));
}
FOGCAL_CLONES void narrow_1(const std::int64_t* x, std::int64_t n, std::int64_t slope, std::uint8_t* out) {
  narrow_body<std::int8_t>(x, n, slope, out);
}
FOGCAL_CLONES void narrow_2(const std::int64_t* x, std::int64_t n, std::int64_t slope, std::uint8_t* out) {
  narrow_body<std::int16_t>(x, n, slope, out);
}
FOGCAL_CLONES void narrow_4(const std::int64_t* x, std::int64_t n, std::int64_t slope, std::uint8_t* out) {
  narrow_body<std::int32_t>(x, n, slope, out);
}

}  // namespace

CountPhaseStore::CountPhaseStore(std::int64_t memory_values)
    : limit_(std::max<std::int64_t>(1, memory_values) * static_cast<std::int64_t>(sizeof(double))),
      pending_(static_cast<std::size_t>(kBlock)) {
  // Reserved, not touched (resident memory grows with what is stored), and never reallocated
  // while it fills: a reallocation would hold the old and the new part at once.
  bytes_.reserve(static_cast<std::size_t>(limit_ + 8 * kBlock));
}

CountPhaseStore::~CountPhaseStore() {
  if (fd_ >= 0) ::close(fd_);
}

void CountPhaseStore::append(std::span<const std::int64_t> values) {
  while (!values.empty()) {
    const auto at = static_cast<std::size_t>(size_ % kBlock);
    const std::size_t n = std::min(values.size(), static_cast<std::size_t>(kBlock) - at);
    std::copy_n(values.begin(), n, pending_.begin() + static_cast<std::ptrdiff_t>(at));
    size_ += static_cast<std::int64_t>(n);
    values = values.subspan(n);
    if (size_ % kBlock == 0) encode_block(kBlock);
  }
}

void CountPhaseStore::encode_block(std::int64_t n) {
  const std::int64_t* x = pending_.data();
  // The steps d_k = x_k − x_{k−1}; the slope t halves their range, the residuals e_k = d_k − t
  // (e_0 = 0: the checkpoint is x_0) go at the narrowest width that holds them.
  const Scan range = scan_block(x, n);
  if (range.x_hi >= kExactPhase || range.x_lo <= -kExactPhase)
    throw std::range_error("CountPhaseStore: a phase value beyond ±2^53");
  const std::int64_t lo = n > 1 ? range.d_lo : 0, hi = n > 1 ? range.d_hi : 0;
  Block b;
  b.first = x[0];
  // A slope of 0 where it gives the same width (the common case once the record's trend is out:
  // the decoder then adds no ramp).
  auto width_of = [](std::int64_t spread) { return spread <= 127 ? 1 : spread <= 32767 ? 2 : spread <= 2147483647 ? 4 : 8; };
  b.slope = n > 1 ? lo + (hi - lo) / 2 : 0;
  b.width = width_of(std::max(hi - b.slope, b.slope - lo));
  if (lo > -(std::int64_t{1} << 62) && hi < (std::int64_t{1} << 62) && width_of(std::max(hi, -lo)) == b.width) b.slope = 0;
  b.at = stored_;
  if (b.width < 8) {
    // The decoder's doubles stay exact: the ramp x_0 + t·k within ±2^53 at both ends, and the
    // residuals' prefix sums (x_k less the ramp) within 32 bits (at 1 and 2 bytes they are, in
    // 4096 values).
    bool ok = std::abs(b.slope) <= kMaxSlope;  // then t·k cannot overflow
    if (ok) {
      const std::int64_t ramp_end = b.first + b.slope * (n - 1);
      ok = ramp_end < kExactPhase && ramp_end > -kExactPhase;
    }
    static_assert(kBlock * 32768 < (std::int64_t{1} << 31));
    for (std::int64_t k = 0; ok && b.width == 4 && k < n; ++k) {
      const std::int64_t r = x[k] - (b.first + b.slope * k);
      ok = r < (std::int64_t{1} << 31) && r > -(std::int64_t{1} << 31);
    }
    if (!ok) b.width = 8;
  }
  const std::size_t at = bytes_.size();
  bytes_.resize(at + static_cast<std::size_t>(n * b.width));
  if (b.width == 8) {
    std::memcpy(bytes_.data() + at, x, static_cast<std::size_t>(n) * sizeof(std::int64_t));
  } else {
    if (b.width == 1) narrow_1(x, n, b.slope, bytes_.data() + at);
    else if (b.width == 2) narrow_2(x, n, b.slope, bytes_.data() + at);
    else narrow_4(x, n, b.slope, bytes_.data() + at);
  }
  blocks_.push_back(b);
  stored_ += n * b.width;
  if (stored_ > limit_) {
    if (fd_ < 0) {  // the memory part is full: to the file with it, and on through a small buffer
      fd_ = open_temporary();
      flush_bytes();
      std::vector<std::uint8_t>().swap(bytes_);
      bytes_.reserve(kWriteBytes + 8 * kBlock);
    }
    if (bytes_.size() >= kWriteBytes) flush_bytes();
  }
}

void CountPhaseStore::flush_bytes() {
  write_temporary(fd_, bytes_.data(), bytes_.size());
  bytes_.clear();
}

void CountPhaseStore::finish() {
  if (size_ % kBlock != 0 && static_cast<std::int64_t>(blocks_.size()) * kBlock < size_) encode_block(size_ % kBlock);
  if (fd_ >= 0 && !bytes_.empty()) {
    flush_bytes();
    std::vector<std::uint8_t>().swap(bytes_);
  }
  std::vector<std::int64_t>().swap(pending_);
}

void CountPhaseStore::read(std::int64_t first, std::span<double> out) const {
  if (out.empty()) return;
  const std::int64_t last = first + static_cast<std::int64_t>(out.size());  // one past
  const auto b0 = static_cast<std::size_t>(first / kBlock), b1 = static_cast<std::size_t>((last - 1) / kBlock);
  const std::int64_t from = blocks_[b0].at;
  const std::int64_t to = b1 + 1 < blocks_.size() ? blocks_[b1 + 1].at : stored_;
  const std::uint8_t* bytes = nullptr;
  thread_local std::vector<std::uint8_t> scratch;  // read() runs in several threads at once
  if (fd_ < 0) {
    bytes = bytes_.data() + from;
  } else {
    scratch.resize(static_cast<std::size_t>(to - from));
    read_temporary(fd_, scratch.data(), scratch.size(), from);
    bytes = scratch.data();
  }
  double* o = out.data();
  for (std::size_t b = b0; b <= b1; ++b) {
    const Block& blk = blocks_[b];
    const std::int64_t start = static_cast<std::int64_t>(b) * kBlock;
    const std::int64_t k0 = std::max(first, start) - start, k1 = std::min(last, start + kBlock) - start;
    const std::uint8_t* e = bytes + (blk.at - from);
    if (blk.width == 8) {
      for (std::int64_t k = k0; k < k1; ++k) {
        std::int64_t v;
        std::memcpy(&v, e + 8 * k, sizeof v);
        *o++ = static_cast<double>(v);
      }
      continue;
    }
    const auto ramp = static_cast<double>(blk.first + blk.slope * k0);
    const auto slope = static_cast<double>(blk.slope);
    decode_window(blk.width, e, k0, k1, ramp, slope, o);
    o += k1 - k0;
  }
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
  explicit CountPhase(std::int64_t memory_values) : phase_(std::make_unique<CountPhaseStore>(memory_values)) {
    phase_->append(std::int64_t{0});
    first_.reserve(kFirstValues);
  }
  bool add(std::span<const std::int64_t> cs) {
    while (!trend_known_ && !cs.empty()) {
      if (!add_first(cs.front())) return false;
      cs = cs.subspan(1);
    }
    std::int64_t x[kRun];
    while (!cs.empty()) {
      const std::size_t n = std::min(cs.size(), kRun);
      // Unsigned, so that a sum past ±2^63 wraps rather than overflows: it was out of range
      // before, and is refused.
      auto acc = static_cast<std::uint64_t>(acc_);
      bool out = false;
      for (std::size_t i = 0; i < n; ++i) {
        acc += static_cast<std::uint64_t>(cs[i] - trend_);  // |c|, |t| ≤ 2^52
        const auto v = static_cast<std::int64_t>(acc);
        out |= v >= kExact || v <= -kExact;
        x[i] = v;
      }
      if (out) return false;
      acc_ = x[n - 1];
      phase_->append(std::span<const std::int64_t>(x, n));
      cs = cs.subspan(n);
    }
    return true;
  }
  bool add(std::int64_t c) {
    if (!trend_known_) [[unlikely]]
      return add_first(c);
    acc_ += c - trend_;
    if (acc_ >= kExact || acc_ <= -kExact) return false;
    phase_->append(acc_);
    return true;
  }
  std::int64_t samples() const { return phase_->size() - 1 + (trend_known_ ? 0 : static_cast<std::int64_t>(first_.size())); }
  bool finish() {
    if (!trend_known_ && !fix_trend()) return false;
    phase_->finish();
    return true;
  }
  std::unique_ptr<CountPhaseStore> take() { return std::move(phase_); }

 private:
  static constexpr std::size_t kRun = 4096;  // values made at a time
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
  std::unique_ptr<CountPhaseStore> phase_;
  std::vector<std::int64_t> first_;
  bool trend_known_ = false;
  std::int64_t trend_ = 0, acc_ = 0;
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

// ---- The file, mapped ----

// The input, mapped read-only (no copy into the process); the parse releases what it has passed,
// so the pages stay in the page cache but not in the resident memory.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw InputError(system_error(path + ": cannot open"));
    struct stat st{};
    if (::fstat(fd_, &st) != 0) throw InputError(system_error(path + ": cannot read"));
    if (!S_ISREG(st.st_mode))
      throw InputError(path + ": not a regular file (a pipe, device or directory): write the record to a file first");
    size_ = static_cast<std::size_t>(st.st_size);
    if (size_ == 0) return;
    void* m = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd_, 0);
    if (m == MAP_FAILED) throw InputError(system_error(path + ": cannot map"));
    data_ = static_cast<const char*>(m);
    ::madvise(m, size_, MADV_SEQUENTIAL);
  }
  ~MappedFile() {
    if (data_) ::munmap(const_cast<char*>(data_), size_);
    if (fd_ >= 0) ::close(fd_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const char* data() const { return data_; }
  std::size_t size() const { return size_; }
  /// Drops [from, to) from the resident memory (whole pages, rounded outwards).
  void release(std::size_t from, std::size_t to) const {
    static const auto page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
    from = from / page * page;
    to = std::min(size_, (to + page - 1) / page * page);
    if (data_ && to > from) ::madvise(const_cast<char*>(data_) + from, to - from, MADV_DONTNEED);
  }

 private:
  int fd_ = -1;
  const char* data_ = nullptr;
  std::size_t size_ = 0;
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

// The common decimal [-]D…D[.D…D][(e|E)[±]D…D] with at most 19 digits, whose digits make an
// integer M ≤ 2^53 and whose value is M·10^k with |k| ≤ 22: then M and 10^|k| are exact doubles and
// one IEEE multiplication or division rounds the exact value correctly, as std::from_chars does
// (Clinger's fast path; it covers printf's %.9e, %.17g and the like): the same double, bit for
// bit. Anything else, or anything unusual, returns nullptr and is left to std::from_chars.
// [p, e) is in a line, which ends in a byte that cannot continue a number.
[[gnu::always_inline]] inline const char* line_decimal(const char* p, const char* e, double& v);

// Eight ASCII digits at once (SWAR, as in Lemire's fast_float): the test and the value of eight
// bytes loaded little-endian.
inline std::uint64_t load8(const char* p) {
  std::uint64_t x;
  std::memcpy(&x, p, sizeof x);
  if constexpr (std::endian::native == std::endian::big) x = __builtin_bswap64(x);
  return x;
}
inline bool eight_digits(std::uint64_t x) {
  return ((x & 0xF0F0F0F0F0F0F0F0u) | (((x + 0x0606060606060606u) & 0xF0F0F0F0F0F0F0F0u) >> 4)) == 0x3333333333333333u;
}
inline std::uint64_t eight_digits_value(std::uint64_t x) {
  x -= 0x3030303030303030u;
  x = x * 10 + (x >> 8);  // pairs of digits in every other byte
  return (((x & 0x000000FF000000FFu) * 0x000F424000000064u) + (((x >> 16) & 0x000000FF000000FFu) * 0x0000271000000001u)) >> 32;
}

// ±x as `minus` says, without a branch (the sign of a value is at random in a noise record).
template <class T>
FOGCAL_INLINE T plus_or_minus(T x, bool minus) {
  return (x ^ -static_cast<T>(minus)) + static_cast<T>(minus);
}

// ±M·10^k for M ≤ 2^53 and |k| ≤ 22: M and 10^|k| are exact doubles, and one IEEE multiplication or
// division rounds the exact value correctly (Clinger). The sign as a bit, not a branch: half the
// values of a rate record are negative, at random, and a mispredicted branch a line cost a fifth of
// the parse ("-0" is −0.0, as from_chars).
FOGCAL_INLINE double exact_scaled(std::uint64_t m, int k, bool negative) {
  static constexpr double kPow10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                        1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  const double d = static_cast<double>(static_cast<std::int64_t>(m));  // m ≤ 2^53: exact, and a signed conversion
  const double r = k < 0 ? d / kPow10[-k] : d * kPow10[k];
  return std::bit_cast<double>(std::bit_cast<std::uint64_t>(r) | static_cast<std::uint64_t>(negative) << 63);
}

}  // namespace

const char* read_decimal_in_line(const char* p, const char* e, double& v) {
  if (const char* q = line_decimal(p, e, v)) return q;
  const auto [q, ec] = std::from_chars(p, e, v);
  return ec == std::errc() ? q : nullptr;
}

namespace {

// The line parse's decimals, shaped for their common cases: a one-digit
// integer part (%e) and a two-digit exponent without a loop, the rest eight digits at a time, and
// the digits' integer m built with as short a chain of dependent operations as possible (the
// parse of a line overlaps the next one's only as far as that chain lets it). [p, e) ends in a
// byte that cannot continue a number; each eight-byte load checks e.
[[gnu::always_inline]] inline const char* line_decimal(const char* p, const char* e, double& v) {
  auto is_digit = [](char c) { return static_cast<unsigned>(c - '0') < 10u; };
  // Wrapping is harmless: more than 19 digits are refused.
  auto digits_from = [&](const char*& s, std::uint64_t& m) __attribute__((always_inline)) {
    const char* const start = s;
    std::uint64_t x;
    while (e - s >= 8 && eight_digits(x = load8(s))) {
      m = m * 100000000u + eight_digits_value(x);
      s += 8;
    }
    for (; is_digit(*s); ++s) m = 10 * m + static_cast<unsigned>(*s - '0');
    return static_cast<int>(s - start);
  };
  const char* s = p;
  const bool negative = *s == '-';
  s += negative;
  if (!is_digit(*s)) return nullptr;  // ".5", "inf", "nan": from_chars
  std::uint64_t m = 0;
  int digits;
  if (!is_digit(s[1])) {
    m = static_cast<unsigned>(*s++ - '0');
    digits = 1;
  } else {
    digits = digits_from(s, m);
  }
  int k = 0;
  if (*s == '.') {
    ++s;
    const int fraction = digits_from(s, m);
    if (fraction == 0) return nullptr;  // "1.": from_chars
    digits += fraction;
    k = -fraction;
  }
  if (digits > 19) return nullptr;  // m may have wrapped
  if (*s == 'e' || *s == 'E') {
    const char* t = s + 1;
    const bool minus = *t == '-';
    t += minus || *t == '+';
    int x;
    if (is_digit(t[0]) && is_digit(t[1]) && !is_digit(t[2])) {
      x = 10 * (t[0] - '0') + (t[1] - '0');
      t += 2;
    } else {
      if (!is_digit(*t)) return nullptr;  // "1e", "1e+": from_chars
      x = 0;
      for (; is_digit(*t); ++t)
        if ((x = 10 * x + (*t - '0')) > 999) return nullptr;
    }
    k += plus_or_minus(x, minus);
    s = t;
  }
  if (m > (std::uint64_t{1} << 53) || k < -22 || k > 22) return nullptr;
  v = exact_scaled(m, k, negative);
  return s;
}

// The common count [-]D…D with at most 15 digits (|c| < 10^15 < 2^52: within range), as
// std::from_chars reads it (leading zeros too); anything else returns nullptr and is left to
// from_chars and the range check. Up to seven digits with one eight-byte load and no branch on how
// many there are (a count record's values straddle a power of ten: 97, 103, …). [p, e) as
// line_decimal's.
[[gnu::always_inline]] inline const char* line_integer(const char* p, const char* e, std::int64_t& v) {
  const char* s = p;
  const bool negative = *s == '-';
  s += negative;
  auto signed_value = [negative](std::uint64_t m) { return plus_or_minus(static_cast<std::int64_t>(m), negative); };
  if (e - s >= 8) {
    const std::uint64_t x = load8(s);
    // Zero in a byte that is a digit (high nibble 3, low nibble ≤ 9; no carry between bytes).
    const std::uint64_t other = ((x & 0xF0F0F0F0F0F0F0F0u) ^ 0x3030303030303030u) |
                                (((x & 0x0F0F0F0F0F0F0F0Fu) + 0x0606060606060606u) & 0xF0F0F0F0F0F0F0F0u);
    if (other != 0) {
      const int n = std::countr_zero(other) / 8;  // the digits before the first other byte
      if (n == 0) return nullptr;
      // The n digits moved up, '0's before them: an eight-digit number of the same value.
      v = signed_value(eight_digits_value(x << (64 - 8 * n) | 0x3030303030303030u >> (8 * n)));
      return s + n;
    }
  }
  std::uint64_t m = 0;
  int digits = 0;
  for (; digits <= 15 && static_cast<unsigned>(s[digits] - '0') < 10u; ++digits) m = 10 * m + static_cast<unsigned>(s[digits] - '0');
  if (digits == 0 || digits > 15) return nullptr;
  v = signed_value(m);
  return s + digits;
}

// Parses a number at p (after an optional '+') of a line that ends before e; returns the end of
// it, or nullptr.
template <class Value>
const char* number(const char* p, const char* e, Value& v) {
  if (*p == '+') {
    ++p;
    if (*p == '-' || *p == '+') return nullptr;
  }
  if constexpr (std::is_same_v<Value, double>) {
    return read_decimal_in_line(p, e, v);
  } else {
    const auto [q, ec] = std::from_chars(p, e, v);
    return ec == std::errc() ? q : nullptr;
  }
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

// Whole lines [p, e) (e just after a '\n') of a one-value-per-line layout, their values to out[count],
// out[count + 1], …; `line` counts the lines passed. False on the first bad line, described in err.
// (The layout's fields and both counters are copied into locals: through out they might alias, and
// were loaded and stored again for every line.)
template <class Value>
bool parse_lines(const Layout& layout, const char* p, const char* e, std::int64_t& line, Value* out, std::size_t& count,
                 LineError& err) {
  const char d = layout.delim;
  const std::size_t column = layout.column;
  const bool header = layout.header;
  std::int64_t at = line;
  std::size_t n = count;
  auto fail = [&](std::string what) {
    err = {at, std::move(what)};
    line = at;
    count = n;
    return false;
  };
  while (p < e) {
    ++at;
    while (blank(*p)) ++p;
    if (*p == '\n' || *p == '#') {  // empty or comment
      p = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p))) + 1;
      continue;
    }
    for (std::size_t k = 0; k < column; ++k) {  // to the chosen field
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
    // The fast paths' values are finite (|M·10^k| < 2^53·10^22), or counts within range (< 10^15), by
    // construction: no check on the value, whose division is then on no branch's way.
    const char* q = nullptr;
    if constexpr (std::is_same_v<Value, double>) q = line_decimal(p, e, v);
    else q = line_integer(p, e, v);
    if (!q) {
      q = number<Value>(p, e, v);
      if (!q || !(*q == '\n' || *q == d || blank(*q))) return fail(expected<Value>(p, d));
      if (const char* bad = value_error(v)) return fail(*bad ? bad : expected<Value>(p, d));
    } else if (*q != '\n' && *q != d && !blank(*q)) {
      return fail(expected<Value>(p, d));
    }
    if (*q != '\n') {  // blanks, or more fields
      while (blank(*q)) ++q;
      if (*q != '\n') {
        if (!header) return fail("more than one value on the line (a file without a header has one column)");
        q = static_cast<const char*>(std::memchr(q, '\n', static_cast<std::size_t>(e - q)));
      }
    }
    out[n++] = v;
    p = q + 1;
  }
  line = at;
  count = n;
  return true;
}

#if defined(__x86_64__) && defined(__GNUC__)
#define FOGCAL_FIXED_E 1
// The line printf's %.Pe writes, [-]D.F…Fe±XX\n with P = 1 … 9 fraction digits (C's "%.9e",
// numpy.savetxt(fmt="%.9e")): after its sign, P + 7 bytes in one 16-byte load, recognised by two
// byte compares of the load at places fixed by P and read with SSSE3's multiply-adds, about twice as
// fast as line_decimal (≈ 160 instructions a line). Its value is line_decimal's, bit for bit: the
// same M (≤ 10 digits) and k, the same rounding (the check that |k| ≤ 22 included). Any other line,
// and a line near the range's end, is read by parse_lines.

// The shape's P if the line at p (which ends before e) has it, else 0.
int fixed_precision(const char* p, const char* e) {
  auto digit = [](char c) { return static_cast<unsigned>(c - '0') < 10u; };
  const char* s = p + (p < e && *p == '-');
  if (e - s < 16 || !digit(s[0]) || s[1] != '.') return 0;
  int f = 0;
  while (f < 10 && digit(s[2 + f])) ++f;
  if (f < 1 || f > 9 || s[f + 2] != 'e' || (s[f + 3] != '-' && s[f + 3] != '+') || !digit(s[f + 4]) || !digit(s[f + 5]) ||
      s[f + 6] != '\n')
    return 0;
  return f;
}

// parse_lines over [p, e) where the lines have the shape of precision P (1 … 9): the same values,
// line count and first error. After kGiveUp lines without the shape the rest is parse_lines'.
__attribute__((target("sse4.1"))) bool parse_lines_fixed(const Layout& layout, const char* p, const char* e, std::int64_t& line,
                                                         double* out, std::size_t& count, LineError& err, int P) {
  constexpr int kGiveUp = 16;
  // The P + 1 digits of M gathered to the end of 16 bytes (D, then the fraction past the '.'),
  // zeros before them; the places of the digits and of '.', 'e' and '\n'.
  alignas(16) std::int8_t gather[16], punct[16] = {};
  for (int j = 0; j < 16; ++j) {
    const int i = j - (16 - (P + 1));
    gather[j] = static_cast<std::int8_t>(i < 0 ? -128 : i == 0 ? 0 : i + 1);
  }
  punct[1] = '.';
  punct[P + 2] = 'e';
  punct[P + 6] = '\n';
  const unsigned window = (1u << (P + 7)) - 1;
  const unsigned digit_bits = 1u | ((1u << P) - 1) << 2 | 3u << (P + 4), punct_bits = 1u << 1 | 1u << (P + 2) | 1u << (P + 6);
  const __m128i to_gather = _mm_load_si128(reinterpret_cast<const __m128i*>(gather));
  const __m128i to_match = _mm_load_si128(reinterpret_cast<const __m128i*>(punct));
  const __m128i zero = _mm_set1_epi8('0'), nine = _mm_set1_epi8(9);
  const __m128i tens = _mm_setr_epi8(10, 1, 10, 1, 10, 1, 10, 1, 10, 1, 10, 1, 10, 1, 10, 1);
  const __m128i hundreds = _mm_setr_epi16(100, 1, 100, 1, 100, 1, 100, 1);
  const __m128i ten_thousands = _mm_setr_epi16(10000, 1, 10000, 1, 10000, 1, 10000, 1);
  std::int64_t at = line;
  std::size_t n = count;
  int misses = 0;
  while (p < e) {
    const bool negative = *p == '-';
    const char* s = p + negative;
    if (e - s >= 16) {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s));
      const __m128i t = _mm_sub_epi8(v, zero);
      const auto digits = static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(t, nine), t))) & window;
      const auto marks = static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(v, to_match))) & punct_bits;
      const char sign = s[P + 3];
      if (digits == digit_bits && marks == punct_bits && (sign == '-' || sign == '+')) {
        const bool minus = sign == '-';
        const int x = 10 * (s[P + 4] - '0') + (s[P + 5] - '0');
        const int k = plus_or_minus(x, minus) - P;
        if (k >= -22 && k <= 22) {
          const __m128i quads = _mm_madd_epi16(_mm_maddubs_epi16(_mm_shuffle_epi8(t, to_gather), tens), hundreds);
          const __m128i octs = _mm_madd_epi16(_mm_packus_epi32(quads, quads), ten_thousands);
          const std::uint64_t m = std::uint64_t{static_cast<std::uint32_t>(_mm_cvtsi128_si32(octs))} * 100000000u +
                                  static_cast<std::uint32_t>(_mm_extract_epi32(octs, 1));
          out[n++] = exact_scaled(m, k, negative);
          ++at;
          p = s + P + 7;
          continue;
        }
      }
    }
    // Not the shape: this line, or after kGiveUp such lines the rest, the general way.
    const char* end = ++misses > kGiveUp ? e : static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p))) + 1;
    const bool ok = parse_lines<double>(layout, p, end, at, out, n, err);
    if (!ok || end == e) {
      line = at;
      count = n;
      return ok;
    }
    p = end;
  }
  line = at;
  count = n;
  return true;
}
#endif

// The first content line of [p, e) decides the layout (docs/allan-input.md): sets `data` to where
// the values begin (after a header) and `lines` to the lines before it. Returns false for a file
// without content.
bool detect(const std::string& path, const char* begin, const char* e, const std::string& channel, Layout& layout,
            const char*& data, std::int64_t& lines) {
  auto fail = [&](std::int64_t line, const std::string& what) {
    throw InputError(path + ":" + std::to_string(line) + ": " + what);
  };
  constexpr std::size_t kJudge = std::size_t{1} << 16;  // a longer first line is judged by its start
  for (const char* p = begin; p < e;) {
    const char* nl = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p)));
    const char* end = nl ? nl : e;
    const std::string_view content = trim(std::string_view(p, static_cast<std::size_t>(end - p)));
    if (content.empty() || content.front() == '#') {  // skipped
      ++lines;
      p = end + 1;
      continue;
    }
    std::string_view start = content.substr(0, kJudge);
    if (start.size() < content.size())  // its last field may be cut
      while (!start.empty() && !blank(start.back()) && start.back() != ',' && start.back() != ';') start.remove_suffix(1);
    layout.delim = start.find(',') != std::string_view::npos   ? ','
                   : start.find(';') != std::string_view::npos ? ';'
                                                                : ' ';
    std::vector<std::string_view> fields = split(start, layout.delim);
    if (fields.size() > 1 && fields.back().empty()) fields.pop_back();  // a trailing delimiter
    // A header names its columns: no field of it is a number (a line of numbers with a word
    // among them is data with a bad value, reported as such).
    const bool header = std::none_of(fields.begin(), fields.end(), [](std::string_view f) { return f.empty() || is_number(f); });
    if (!header) {
      if (!channel.empty()) fail(lines + 1, "--channel given but the file has no header line naming its columns");
      layout.kind = fields.size() == 1 && start.size() == content.size() ? Layout::one_per_line : Layout::one_line;
      layout.name = layout.kind == Layout::one_per_line ? "1" : "line " + std::to_string(lines + 1);
      data = p;
      return true;
    }
    fields = split(content, layout.delim);
    layout.header = true;
    if (channel.empty()) {
      if (fields.size() != 1) fail(lines + 1, std::to_string(fields.size()) + " columns: choose one with --channel NAME");
    } else {
      const auto it = std::find(fields.begin(), fields.end(), channel);
      if (it == fields.end()) {
        std::string names;
        for (auto f : fields) names.append(names.empty() ? "" : ", ").append(f);
        fail(lines + 1, "no column '" + channel + "' (columns: " + names + ")");
      }
      layout.column = static_cast<std::size_t>(it - fields.begin());
    }
    layout.name = std::string(fields[layout.column]);
    ++lines;
    data = nl ? nl + 1 : e;
    return true;
  }
  return false;
}

// ---- The phase, a block of values at a time ----
//
// The values come in blocks (1 MB of the file, or 65 536 values of a one-line record). Each
// block's own part is made alone, by whichever thread parsed it; the blocks are joined in file
// order. The arithmetic depends only on the blocks, never on the threads: any thread count gives
// the same phase, bit for bit.

// The phase as doubles, from 0, built block by block in file order (rates; counts keep their exact
// integer phase in a CountPhaseStore, CountBlocks below).
class PhaseJoiner {
 public:
  std::int64_t samples() const { return phase_->size() - 1; }
  std::unique_ptr<SpillStore> finish() {
    phase_->finish();
    return std::move(phase_);
  }

 protected:
  PhaseJoiner(std::int64_t memory_values, bool background_writes)
      : phase_(std::make_unique<SpillStore>(memory_values, background_writes)) {
    phase_->append(0.0);
  }
  std::unique_ptr<SpillStore> phase_;
  std::vector<double> x_;  // the joined block's phase
  bool started_ = false;
};

// Integer counts: the exact 64-bit prefix sums P_i of the block; joined, x = X + P_i − t·(i+1)
// with X the phase before the block and t the rounded mean count of the first block (any integer
// trend leaves every difference of the phase unchanged: this one keeps it small), appended as
// exact integers to a CountPhaseStore.
class CountBlocks {
 public:
  struct Block {
    std::vector<std::int64_t> prefix;
  };
  explicit CountBlocks(std::int64_t memory_values) : phase_(std::make_unique<CountPhaseStore>(memory_values)) {
    phase_->append(std::int64_t{0});
  }
  std::int64_t samples() const { return phase_->size() - 1; }
  std::unique_ptr<CountPhaseStore> finish() {
    phase_->finish();
    return std::move(phase_);
  }
  /// Worker side; false if a prefix leaves ±2^62.
  static bool prepare(std::span<const std::int64_t> values, Block& out) {
    out.prefix.resize(values.size());
    std::int64_t acc = 0;
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (__builtin_add_overflow(acc, values[i], &acc) || acc >= kLimit || acc <= -kLimit) return false;
      out.prefix[i] = acc;
    }
    return true;
  }
  /// In file order; false when the phase leaves ±2^53.
  bool join(const Block& b) {
    if (b.prefix.empty()) return true;
    const auto n = static_cast<std::int64_t>(b.prefix.size());
    if (!started_) {
      trend_ = static_cast<std::int64_t>(std::llround(static_cast<long double>(b.prefix.back()) / static_cast<long double>(n)));
      started_ = true;
    }
    std::int64_t x = base_;
    for (std::int64_t i = 0; i < n; ++i) {
      std::int64_t t;  // base + P_i − trend·(i+1), exact or refused
      if (__builtin_mul_overflow(trend_, i + 1, &t) || __builtin_sub_overflow(b.prefix[i], t, &x) ||
          __builtin_add_overflow(x, base_, &x) || x >= kExact || x <= -kExact)
        return false;
      phase_->append(x);
    }
    base_ = x;
    return true;
  }

 private:
  static constexpr std::int64_t kLimit = std::int64_t{1} << 62;
  std::unique_ptr<CountPhaseStore> phase_;
  bool started_ = false;
  std::int64_t trend_ = 0, base_ = 0;
};

// Knuth's TwoSum: a + b = s + err exactly (for doubles and, lane by lane, for their vectors;
// by reference, since a vector passed by value has another ABI in the clone without AVX).
template <class T>
FOGCAL_INLINE void two_sum(const T& a, const T& b, T& s, T& err) {
  const T sum = a + b, bb = sum - a;
  err = (a - (sum - bb)) + (b - bb);
  s = sum;
}

// l_i = Σ_{j≤i} (y_j − mean) as a double-double, rounded to double once (RateBlocks below); hi, lo:
// the whole sum, unrounded. The chain of additions is cut in four: four segments of q = n/4 values
// run in the lanes of one vector, twice: first for their sums (the start of segment k is the
// double-double sum of those before it), then from those starts for the prefix sums themselves;
// the rest after the segments as one chain. 1.7 times faster than one chain (whose every step
// waited for the previous addition), and l_i is the same double unless the exact sum lies within
// ≈ 2^-100 of it of a rounding boundary.
FOGCAL_CLONES void centred_prefix_sums(const double* __restrict y, std::size_t n, double mean, double* __restrict l,
                                       double& hi_out, double& lo_out) {
  const std::size_t q = n / 4;
  const Double4 minus = {-mean, -mean, -mean, -mean};
  Double4 hi = {}, lo = {};
  auto add = [&](std::size_t t) __attribute__((always_inline)) {  // value t of each segment to hi + lo
    const Double4 v = {y[t], y[q + t], y[2 * q + t], y[3 * q + t]};
    Double4 d, d_err, s_err;
    two_sum(v, minus, d, d_err);
    two_sum(hi, d, hi, s_err);
    lo += s_err + d_err;
  };
  for (std::size_t t = 0; t < q; ++t) add(t);
  double start_hi[4], start_lo[4], h = 0.0, w = 0.0;
  for (int k = 0; k < 4; ++k) {
    start_hi[k] = h;
    start_lo[k] = w;
    double err;
    two_sum(h, static_cast<double>(hi[k]), h, err);
    w += err + lo[k];
  }
  hi = Double4{start_hi[0], start_hi[1], start_hi[2], start_hi[3]};
  lo = Double4{start_lo[0], start_lo[1], start_lo[2], start_lo[3]};
  for (std::size_t t = 0; t < q; ++t) {
    add(t);
    const Double4 r = hi + lo;
    l[t] = r[0];
    l[q + t] = r[1];
    l[2 * q + t] = r[2];
    l[3 * q + t] = r[3];
  }
  h = hi[3];
  w = lo[3];
  for (std::size_t i = 4 * q; i < n; ++i) {
    double d, d_err, s_err;
    two_sum(y[i], -mean, d, d_err);
    two_sum(h, d, h, s_err);
    w += s_err + d_err;
    l[i] = h + w;
  }
  hi_out = h;
  lo_out = w;
}

// Rates: the block's mean μ and its prefix sums L_i of y − μ, carried as a double-double (an
// unevaluated sum hi + lo, ≈ 106 bits: every y − μ and every addition split exactly into its
// rounded value and its error, the errors summed apart), each L_i rounded to double once; joined,
// x = X + τ0·s·(L_i + (μ − ȳ0)·(i+1)), ȳ0 the first block's μ: the phase of y − ȳ0. μ only keeps
// L small (any value near the block's mean would do, since the join adds back exactly what it took
// out); what is left of the record's mean is a linear trend of the phase, which no difference of it
// sees (docs/allan.md §Precision).
class RateBlocks : public PhaseJoiner {
 public:
  struct Block {
    std::vector<double> local;  // L_i, rounded
    long double mean = 0.0L, total = 0.0L;  // μ, L_{n−1}
  };
  RateBlocks(std::int64_t memory_values, bool background_writes, long double step)
      : PhaseJoiner(memory_values, background_writes), step_(step) {}
  static bool prepare(std::span<const double> values, Block& out) {
    const std::size_t n = values.size();
    out.local.resize(n);
    const double* __restrict y = values.data();
    double lane[4] = {0.0, 0.0, 0.0, 0.0};  // four sums: independent additions, vectorised
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4)
      for (std::size_t j = 0; j < 4; ++j) lane[j] += y[i + j];
    for (; i < n; ++i) lane[0] += y[i];
    const double mean = n == 0 ? 0.0 : ((lane[0] + lane[1]) + (lane[2] + lane[3])) / static_cast<double>(n);
    double hi = 0.0, lo = 0.0;
    centred_prefix_sums(y, n, mean, out.local.data(), hi, lo);
    out.mean = mean;
    out.total = static_cast<long double>(hi) + static_cast<long double>(lo);
    return true;
  }
  bool join(const Block& b) {
    if (b.local.empty()) return true;
    if (!started_) {
      mean_ = b.mean;
      started_ = true;
    }
    // In double (vectorised): each value rounded a few times, none of it carried on; the base
    // from block to block in long double.
    const long double c = b.mean - mean_;
    const double x0 = static_cast<double>(base_), s = static_cast<double>(step_), cd = static_cast<double>(c);
    x_.resize(b.local.size());
    // i + 1 through 32 bits (a block holds fewer than 2^31 values): the packed conversion exists
    // there, and the loop is vectorised (from 64 bits it ran one value at a time, 1.4 ns each).
    const auto n = static_cast<std::int32_t>(b.local.size());
    for (std::int32_t i = 0; i < n; ++i) x_[i] = x0 + s * (b.local[i] + cd * static_cast<double>(i + 1));
    phase_->append(x_);
    base_ += step_ * (b.total + c * static_cast<long double>(b.local.size()));
    return true;
  }

 private:
  long double step_;
  long double mean_ = 0.0L, base_ = 0.0L;
};

// ---- Parsing ----

constexpr std::size_t kBlockBytes = std::size_t{1} << 20;
constexpr std::size_t kRowBlock = std::size_t{1} << 16;  // values of a one-line record per block
const char* const kCountOverflow = "cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)";

// A one-value-per-line file from `data` on, in blocks of whole lines: block k holds the lines that
// begin in [data + k·kBlockBytes, data + (k+1)·kBlockBytes). `threads` threads each take the next
// block, parse it and make its part of the phase alone, then join it in file order (a turn per
// block). The first bad line of the file is the one reported.
template <class Value, class Blocks>
void parse_lines_in_blocks(const std::string& path, const MappedFile& file, const Layout& layout, const char* data,
                           std::int64_t lines_before, int threads, Blocks& blocks) {
  const char* const begin = file.data();
  const std::size_t size = file.size();
  const auto first = static_cast<std::size_t>(data - begin);
  const std::size_t count = size > first ? (size - first + kBlockBytes - 1) / kBlockBytes : 0;
  auto block_start = [&](std::size_t k) -> std::size_t {  // where block k's first line begins
    if (k == 0) return first;
    const std::size_t pos = first + k * kBlockBytes;
    if (pos >= size) return size;
    if (begin[pos - 1] == '\n') return pos;
    const char* nl = static_cast<const char*>(std::memchr(begin + pos, '\n', size - pos));
    return nl ? static_cast<std::size_t>(nl - begin) + 1 : size;
  };
  // The %.Pe shape's fast path, if the first line has it (and the CPU SSE4.1).
  int precision = 0;
#ifdef FOGCAL_FIXED_E
  if constexpr (std::is_same_v<Value, double>)
    if (layout.column == 0 && __builtin_cpu_supports("sse4.1")) precision = fixed_precision(data, begin + size);
#endif
  auto parse = [&](const char* p, const char* e, std::int64_t& line, Value* out, std::size_t& n, LineError& err) {
#ifdef FOGCAL_FIXED_E
    if constexpr (std::is_same_v<Value, double>)
      if (precision > 0) return parse_lines_fixed(layout, p, e, line, out, n, err, precision);
#endif
    return parse_lines<Value>(layout, p, e, line, out, n, err);
  };
  std::atomic<std::size_t> next{0};
  std::mutex turn_mutex;
  std::condition_variable turn_changed;
  std::size_t turn = 0;
  std::int64_t lines = lines_before;
  bool stop = false;
  std::string error;
  auto worker = [&] {
    std::unique_ptr<Value[]> values;
    std::size_t capacity = 0;
    typename Blocks::Block block;
    std::string tail;
    for (;;) {
      const std::size_t k = next++;
      if (k >= count) return;
      const std::size_t s = block_start(k), e = block_start(k + 1);
      // Whole lines up to the last '\n'; a last line without one is parsed from a copy that has it.
      std::size_t whole = e;
      while (whole > s && begin[whole - 1] != '\n') --whole;
      // Every value takes at least two bytes ("1\n"): room for all of the block's, and the tail's.
      const std::size_t room = (e - s) / 2 + 2;
      if (room > capacity) {
        values.reset(new Value[room]);  // not initialised: only what is parsed is written (and touched)
        capacity = room;
      }
      std::size_t n = 0;
      std::int64_t block_lines = 0;
      LineError err;
      bool ok = parse(begin + s, begin + whole, block_lines, values.get(), n, err);
      if (ok && whole < e) {
        tail.assign(begin + whole, begin + e);
        tail.push_back('\n');
        ok = parse_lines<Value>(layout, tail.data(), tail.data() + tail.size(), block_lines, values.get(), n, err);
      }
      file.release(s, e);
      const bool prepared = ok && Blocks::prepare(std::span<const Value>(values.get(), n), block);
      std::unique_lock<std::mutex> lock(turn_mutex);
      turn_changed.wait(lock, [&] { return stop || turn == k; });
      if (stop) return;
      lock.unlock();
      std::string refused;  // in file order
      if (!ok) refused = path + ":" + std::to_string(lines + err.line) + ": " + err.what;
      else if (!prepared || !blocks.join(block)) refused = path + ": " + kCountOverflow;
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
    for (int t = 1; t < std::min<int>(threads, static_cast<int>(std::max<std::size_t>(count, 1))); ++t)
      pool.emplace_back(worker);
    worker();
  }
  if (!error.empty()) throw InputError(error);
}

// A one-line record: its fields, a block of kRowBlock values at a time; later content lines are an
// error. Bounds are checked everywhere: the line may end the file without a '\n'.
template <class Value, class Blocks>
void parse_row(const std::string& path, const MappedFile& file, const Layout& layout, const char* data,
               std::int64_t lines_before, Blocks& blocks) {
  const char* const e = file.data() + file.size();
  const char d = layout.delim;
  const std::int64_t line = lines_before + 1;
  auto fail = [&](std::int64_t at, const std::string& what) {
    throw InputError(path + ":" + std::to_string(at) + ": " + what);
  };
  const char* end = static_cast<const char*>(std::memchr(data, '\n', static_cast<std::size_t>(e - data)));
  if (!end) end = e;
  std::vector<Value> values;
  typename Blocks::Block block;
  std::int64_t index = 0;
  auto flush = [&] {
    if (!Blocks::prepare(values, block) || !blocks.join(block)) fail(line, kCountOverflow);
    values.clear();
  };
  auto bad = [&](const std::string& what) { fail(line, "value " + std::to_string(index + 1) + ": " + what); };
  auto text = [&](const char* p) {  // a field's text for a message
    const char* q = p;
    while (q < end && *q != d && !blank(*q)) ++q;
    return std::string(p, q);
  };
  for (const char* p = data; p < end;) {
    while (p < end && blank(*p)) ++p;
    if (p == end) break;
    if (*p == d) {  // an empty field, or the trailing delimiter of the line
      const char* q = p + 1;
      while (q < end && blank(*q)) ++q;
      if (q != end) bad("empty");
      break;
    }
    Value v;
    const char* q = p;
    if (*q == '+') ++q;
    const auto [r, ec] = std::from_chars(q, end, v);
    const bool separated = r == end || *r == d || blank(*r);
    if ((*p == '+' && q < end && (*q == '-' || *q == '+')) || ec != std::errc() || !separated) {
      const std::string t = text(p);
      if constexpr (std::is_integral_v<Value>) bad("expected an integer count, got '" + t + "'");
      bad(is_number(t) ? "expected a finite number, got '" + t + "'" : "expected a number, got '" + t + "'");
    }
    if (const char* wrong = value_error(v)) bad(*wrong ? std::string(wrong) : "expected a finite number, got '" + text(p) + "'");
    values.push_back(v);
    ++index;
    if (values.size() == kRowBlock) {
      flush();
      file.release(0, static_cast<std::size_t>(r - file.data()));
    }
    p = r;
    while (p < end && blank(*p)) ++p;
    if (d != ' ' && p < end && *p == d) ++p;
  }
  flush();
  // Only empty and comment lines may follow.
  std::int64_t at = line;
  for (const char* p = end < e ? end + 1 : e; p < e;) {
    const char* nl = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p)));
    const char* stop = nl ? nl : e;
    ++at;
    const std::string_view rest = trim(std::string_view(p, static_cast<std::size_t>(stop - p)));
    if (!rest.empty() && rest.front() != '#')
      fail(at, "a second line of values after line " + std::to_string(line) + "'s " + std::to_string(index) +
                   " (a record on one line; a table needs a header line naming its columns)");
    p = stop + 1;
  }
}

constexpr std::int64_t kMinSamples = 8;

std::string too_few(std::int64_t n) {
  return "only " + std::to_string(n) + " samples; the Allan analysis needs at least " + std::to_string(kMinSamples);
}

}  // namespace

AllanInput load_allan_input(const std::string& path, const AllanInputOptions& o) {
  const MappedFile file(path);
  const char* begin = file.data();
  const char* end = begin + file.size();
  if (file.size() >= 16 && std::memcmp(begin, "SQLite format 3", 16) == 0)
    throw InputError(path + ": a run store is not a text record: use fogcal allan STORE.db --channel gx|gy|gz (docs/allan-input.md)");
  Layout layout;
  const char* data = nullptr;
  std::int64_t lines = 0;
  if (!begin || !detect(path, begin, end, o.channel, layout, data, lines)) throw InputError(path + ": " + too_few(0));
  AllanInput in;
  in.column = layout.name;
  // Threads for a long file only: a short one is parsed before a thread would have started.
  const int threads = file.size() > 8 * kBlockBytes ? std::max(1, o.threads) : 1;
  auto parse = [&](auto value_type, auto& blocks) {
    using Value = decltype(value_type);
    if (layout.kind == Layout::one_line) parse_row<Value>(path, file, layout, data, lines, blocks);
    else parse_lines_in_blocks<Value>(path, file, layout, data, lines, threads, blocks);
    in.samples = blocks.samples();
    if (in.samples < kMinSamples) throw InputError(path + ": " + too_few(in.samples));
    in.phase = blocks.finish();
  };
  if (o.kind == AllanInputKind::counts) {
    CountBlocks blocks(o.memory_values);
    parse(std::int64_t{}, blocks);
    in.phase_scale = o.scale;
  } else {
    RateBlocks blocks(o.memory_values, o.threads > 1, static_cast<long double>(o.sample_period) * static_cast<long double>(o.scale));
    parse(double{}, blocks);
    in.phase_scale = 1.0;
  }
  return in;
}

namespace {

// Calls use(chunk) for each chunk of the stream in order, until the stream ends. With `ahead`, the
// stream is read by a thread of its own, up to two chunks ahead of use (the source's decoding
// overlaps the phase being made); an exception of either side ends both and is rethrown here.
template <class Use>
void for_each_chunk(CountStream& stream, bool ahead, Use use) {
  constexpr std::size_t kChunk = std::size_t{1} << 16;
  if (!ahead) {
    std::vector<std::int64_t> chunk(kChunk);
    while (const std::size_t got = stream.next(chunk)) use(std::span<const std::int64_t>(chunk.data(), got));
    return;
  }
  struct Chunk {
    std::vector<std::int64_t> values = std::vector<std::int64_t>(kChunk);
    std::size_t got = 0;
  };
  std::array<Chunk, 3> chunks;
  std::mutex mutex;
  std::condition_variable changed;
  std::vector<std::size_t> free = {0, 1, 2}, full;  // full: in stream order (front first)
  bool stop = false;
  std::exception_ptr error;
  std::thread reader([&] {
    try {
      for (;;) {
        std::size_t k;
        {
          std::unique_lock<std::mutex> lock(mutex);
          changed.wait(lock, [&] { return stop || !free.empty(); });
          if (stop) return;
          k = free.back();
          free.pop_back();
        }
        chunks[k].got = stream.next(chunks[k].values);
        {
          std::lock_guard<std::mutex> lock(mutex);
          full.push_back(k);
        }
        changed.notify_all();
        if (chunks[k].got == 0) return;
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      error = std::current_exception();
      changed.notify_all();
    }
  });
  try {
    for (;;) {
      std::size_t k;
      {
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait(lock, [&] { return error || !full.empty(); });
        if (full.empty()) std::rethrow_exception(error);  // the chunks before it were used
        k = full.front();
        full.erase(full.begin());
      }
      if (chunks[k].got == 0) break;
      use(std::span<const std::int64_t>(chunks[k].values.data(), chunks[k].got));
      {
        std::lock_guard<std::mutex> lock(mutex);
        free.push_back(k);
      }
      changed.notify_all();
    }
  } catch (...) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      stop = true;
    }
    changed.notify_all();
    reader.join();
    throw;
  }
  reader.join();
}

}  // namespace

AllanInput allan_input_from_counts(CountStream& stream, const AllanInputOptions& o) {
  const std::string name = stream.name();
  auto fail = [&](const std::string& what) { throw InputError(name + ": " + what); };
  CountPhase phase(o.memory_values);
  std::int64_t frame = 0;
  for_each_chunk(stream, o.threads > 1, [&](std::span<const std::int64_t> chunk) {
    const std::size_t got = chunk.size();
    bool bad = false;
    for (std::size_t i = 0; i < got; ++i) bad |= chunk[i] > kMaxCount || chunk[i] < -kMaxCount;
    if (bad)
      for (std::size_t i = 0; i < got; ++i)
        if (chunk[i] > kMaxCount || chunk[i] < -kMaxCount)
          fail("count " + std::to_string(chunk[i]) + " at frame " + std::to_string(frame + static_cast<std::int64_t>(i)) +
               " out of range (|c| > 2^52)");
    if (!phase.add(chunk)) fail("cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)");
    frame += static_cast<std::int64_t>(got);
  });
  AllanInput in;
  in.samples = phase.samples();
  if (in.samples < kMinSamples) fail(too_few(in.samples));
  if (!phase.finish()) fail("cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)");
  in.phase = phase.take();
  in.phase_scale = o.scale;
  in.column = name;
  return in;
}

}  // namespace fogcal::bench
