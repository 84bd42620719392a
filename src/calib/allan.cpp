// Overlapping and modified Allan variance in one blocked pass; EDF, χ² intervals. docs/allan.md.
#include "fogcal/calib/allan.hpp"
#include "fogcal/model/kernel_attributes.hpp"
#include "parallel_for.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <tuple>
#include <utility>
#include <stdexcept>

namespace fogcal::calib {

void SpanPhaseSource::read(std::int64_t first, std::span<double> out) const {
  std::copy_n(x_.begin() + first, out.size(), out.begin());
}

std::vector<double> phase_from_rate(std::span<const double> rate, double dt) {
  long double sum = 0.0L;
  for (double y : rate) sum += y;
  const long double mean = rate.empty() ? 0.0L : sum / static_cast<long double>(rate.size());
  std::vector<double> x(rate.size() + 1);
  long double acc = 0.0L;  // 64-bit mantissa: the rounding of the running sum stays below double's
  x[0] = 0.0;
  for (std::size_t i = 0; i < rate.size(); ++i) {
    acc += (static_cast<long double>(rate[i]) - mean) * dt;
    x[i + 1] = static_cast<double>(acc);
  }
  return x;
}

std::vector<double> phase_from_counts(std::span<const std::int64_t> counts) {
  long double total = 0.0L;  // only to choose the integer trend: any integer is exact
  for (std::int64_t c : counts) total += c;
  const std::int64_t n = static_cast<std::int64_t>(counts.size());
  const std::int64_t trend = n ? static_cast<std::int64_t>(std::llround(static_cast<double>(total) / static_cast<double>(n))) : 0;
  constexpr std::int64_t kExact = std::int64_t{1} << 53;
  std::vector<double> x(counts.size() + 1);
  std::int64_t acc = 0;  // Σ (c − trend): a linear trend leaves every second difference unchanged
  x[0] = 0.0;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    acc += counts[i] - trend;
    if (acc >= kExact || acc <= -kExact) throw std::range_error("cumulative count exceeds 2^53");
    x[i + 1] = static_cast<double>(acc);
  }
  return x;
}

std::vector<std::int64_t> averaging_factors(std::int64_t samples, TauSpacing spacing) {
  std::vector<std::int64_t> m;
  const std::int64_t top = samples / 4;
  switch (spacing) {
    case TauSpacing::octave:
      for (std::int64_t k = 1; k <= top; k *= 2) m.push_back(k);
      break;
    case TauSpacing::decade:
      for (std::int64_t d = 1; d <= top; d *= 10)
        for (std::int64_t f : {1, 2, 4})
          if (f * d <= top) m.push_back(f * d);
      break;
    case TauSpacing::all:
      for (std::int64_t k = 1; k <= top; ++k) m.push_back(k);
      break;
  }
  return m;
}

TauSpacing parse_tau_spacing(const std::string& s) {
  if (s == "octave") return TauSpacing::octave;
  if (s == "decade") return TauSpacing::decade;
  if (s == "all") return TauSpacing::all;
  throw std::invalid_argument("tau spacing must be octave, decade or all, not '" + s + "'");
}

namespace {

// Σ ((c_i − 2 b_i) + a_i), eight independent lanes (vectorised) as below.
FOGCAL_CLONES double sum_second_difference(const double* a, const double* b, const double* c, std::int64_t n) {
  double s[8] = {};
  std::int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) s[k] += (c[i + k] - 2.0 * b[i + k]) + a[i + k];
  for (; i < n; ++i) s[0] += (c[i] - 2.0 * b[i]) + a[i];
  return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

// Σ (c_i − 2 b_i + a_i)², eight independent lanes so that it vectorizes without reassociation flags.
FOGCAL_CLONES double sum_sq_second_difference(const double* a, const double* b, const double* c, std::int64_t n) {
  double s[8] = {};
  std::int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) {
      const double d = c[i + k] - 2.0 * b[i + k] + a[i + k];
      s[k] += d * d;
    }
  for (; i < n; ++i) {
    const double d = c[i] - 2.0 * b[i] + a[i];
    s[0] += d * d;
  }
  return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

// The same sums for a chain of G factors m, 2m, …, 2^(G−1)m at once: streams p[0] = x_i,
// p[j] = x_{i+2^(j−1)m}, j = 1 … G+1; factor f uses p[0], p[f+1], p[f+2]. One load of each stream
// serves two factors and x_i serves all G, so a block is read from L1 once per chain instead of
// three streams per factor. Lane k of factor f sums the i ≡ k (mod 8) and the lanes are joined as
// in sum_sq_second_difference (c − (b + b) rounds as c − 2b), so each sum is the same bits.
using Lanes4 = double __attribute__((vector_size(32)));  // lowered to SSE2 pairs in the default clone

FOGCAL_INLINE void load4(Lanes4& v, const double* q) { std::memcpy(&v, q, sizeof v); }

template <int G>
FOGCAL_INLINE void chain_sums(const double* const* p, std::int64_t n, double* out) {
  Lanes4 lo[G] = {}, hi[G] = {};  // lanes 0–3 and 4–7
  std::int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    Lanes4 x0, b, c;
    load4(x0, p[0] + i);
    load4(b, p[1] + i);
    for (int f = 0; f < G; ++f) {
      load4(c, p[f + 2] + i);
      const Lanes4 d = (c - (b + b)) + x0;
      lo[f] += d * d;
      b = c;
    }
    load4(x0, p[0] + i + 4);
    load4(b, p[1] + i + 4);
    for (int f = 0; f < G; ++f) {
      load4(c, p[f + 2] + i + 4);
      const Lanes4 d = (c - (b + b)) + x0;
      hi[f] += d * d;
      b = c;
    }
  }
  for (int f = 0; f < G; ++f) {
    double s[8] = {lo[f][0], lo[f][1], lo[f][2], lo[f][3], hi[f][0], hi[f][1], hi[f][2], hi[f][3]};
    for (std::int64_t t = i; t < n; ++t) {
      const double d = (p[f + 2][t] - (p[f + 1][t] + p[f + 1][t])) + p[0][t];
      s[0] += d * d;
    }
    out[f] = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
  }
}

constexpr std::int64_t kReleaseBlocks = 2;  // blocks of mapped windows released at once
constexpr int kChain = 4;  // factors per chain kernel (16 vector registers hold its state in AVX2)

FOGCAL_CLONES void sum_sq_second_difference_chain(const double* const* p, int g, std::int64_t n, double* out) {
  switch (g) {
    case 1: chain_sums<1>(p, n, out); break;
    case 2: chain_sums<2>(p, n, out); break;
    case 3: chain_sums<3>(p, n, out); break;
    default: chain_sums<kChain>(p, n, out); break;
  }
}

// Σ_j W_j² for the window sums W_j, W_{j+1} = W_j + e_j, j over n steps, starting at w, with
// e_j = x_{j+3m} − 3x_{j+2m} + 3x_{j+m} − x_j from the four streams x0 = x_j, x1 = x_{j+m}, ….
// Eight segments of the block run as independent chains in the lanes of two vectors: the e of
// four segments' four consecutive steps are made from vector loads and transposed into four steps
// of the four lanes. Σ(Ws + E)² = n Ws² + 2 Ws ΣE + ΣE² joins the segments; the rest after them
// runs as one scalar chain.
// GCC's and clang's spelling of the same two-vector shuffle (clang builds the fuzz targets).
#if defined(__clang__)
#define FOGCAL_SHUFFLE(x, y, i, j, k, l) __builtin_shufflevector(x, y, i, j, k, l)
#else
#define FOGCAL_SHUFFLE(x, y, i, j, k, l) __builtin_shuffle(x, y, Mask{i, j, k, l})
#endif
FOGCAL_INLINE void transpose4(Lanes4& a, Lanes4& b, Lanes4& c, Lanes4& d) {
  [[maybe_unused]] typedef long long Mask __attribute__((vector_size(32)));
  const Lanes4 t0 = FOGCAL_SHUFFLE(a, b, 0, 4, 2, 6), t1 = FOGCAL_SHUFFLE(a, b, 1, 5, 3, 7);
  const Lanes4 t2 = FOGCAL_SHUFFLE(c, d, 0, 4, 2, 6), t3 = FOGCAL_SHUFFLE(c, d, 1, 5, 3, 7);
  a = FOGCAL_SHUFFLE(t0, t2, 0, 1, 4, 5);
  b = FOGCAL_SHUFFLE(t1, t3, 0, 1, 4, 5);
  c = FOGCAL_SHUFFLE(t0, t2, 2, 3, 6, 7);
  d = FOGCAL_SHUFFLE(t1, t3, 2, 3, 6, 7);
}
#undef FOGCAL_SHUFFLE

FOGCAL_INLINE double third_difference_at(const double* x0, const double* x1, const double* x2, const double* x3,
                                         std::int64_t t) {
  return (x3[t] - 3.0 * x2[t]) + (3.0 * x1[t] - x0[t]);
}

FOGCAL_CLONES double sum_sq_running(const double* x0, const double* x1, const double* x2, const double* x3,
                                    std::int64_t n, double& w) {
  // A multiple of 4, and ≡ 440 (mod 512) when the block is long: the eight segments are then
  // 3520 bytes (mod 4 KiB) apart, so the 32 streams (8 segments × x0 … x3, whose lags m, 2m, 3m
  // are multiples of 4 KiB) fall into 8 different sets of the L1 cache, 4 lines each, instead of
  // all 32 into one 8-way set (and likewise in L2): the MDEV of 10^7 samples in memory took
  // ≈ 330 ms of CPU then, ≈ 160 ms since (docs/benchmarks.md §Allan deviation).
  std::int64_t seg = n / 32 * 4;
  if (seg >= 1024) seg -= ((seg - 440) % 512 + 512) % 512;
  Lanes4 E[2] = {}, S1[2] = {}, S2[2] = {};
  const Lanes4 three = {3.0, 3.0, 3.0, 3.0};
  for (std::int64_t t = 0; t < seg; t += 4)
    for (int h = 0; h < 2; ++h) {
      Lanes4 v[4];
      for (int k = 0; k < 4; ++k) {
        const std::int64_t at = (4 * h + k) * seg + t;
        Lanes4 a, b, c, d;
        load4(a, x0 + at);
        load4(b, x1 + at);
        load4(c, x2 + at);
        load4(d, x3 + at);
        v[k] = (d - three * c) + (three * b - a);
      }
      transpose4(v[0], v[1], v[2], v[3]);
      for (int r = 0; r < 4; ++r) {
        S1[h] += E[h];
        S2[h] += E[h] * E[h];
        E[h] += v[r];
      }
    }
  double total = 0.0;
  const double cnt = static_cast<double>(seg);
  for (int k = 0; k < 8; ++k) {
    total += cnt * w * w + 2.0 * w * S1[k / 4][k % 4] + S2[k / 4][k % 4];
    w += E[k / 4][k % 4];
  }
  for (std::int64_t t = 8 * seg; t < n; ++t) {
    total += w * w;
    w += third_difference_at(x0, x1, x2, x3, t);
  }
  return total;
}

// One level of modified_octaves in one pass: Σ_{j<n} (s_{j+2m} − 2s_{j+m} + s_j)² and, for k < u,
// s_k += s_{k+m}. Every s_k is read (as s_j, s_{j+m}, s_{j+2m}) before it is overwritten, also in
// the vector loop: it writes s_k … s_{k+7} after loading s_k … s_{k+2m+7}. Where no s_k is left to
// double (the last level, u = 0) the sums go on in the vector lanes (one addition after another,
// as they were, they took a fifth of the near MDEV's time).
// From x less x0 when Offset (x ≠ s, nothing read is written), else in place (x = s).
template <bool Offset>
FOGCAL_INLINE double second_difference_and_double_body(const double* x, double x0, double* s, std::int64_t m, std::int64_t n,
                                                       std::int64_t u) {
  [[maybe_unused]] const Lanes4 o = {x0, x0, x0, x0};
  auto load = [&](Lanes4& v, const double* q) __attribute__((always_inline)) {
    load4(v, q);
    if constexpr (Offset) v -= o;
  };
  auto at = [&](std::int64_t j) { return Offset ? x[j] - x0 : x[j]; };
  Lanes4 lo = {}, hi = {};
  // Eight second differences at k into the sums; a, b: s_k … s_{k+7} and s_{k+m} … s_{k+m+7}.
  auto add = [&](std::int64_t k, Lanes4& a0, Lanes4& a1, Lanes4& b0, Lanes4& b1) __attribute__((always_inline)) {
    Lanes4 c0, c1;
    load(a0, x + k);
    load(a1, x + k + 4);
    load(b0, x + k + m);
    load(b1, x + k + m + 4);
    load(c0, x + k + 2 * m);
    load(c1, x + k + 2 * m + 4);
    const Lanes4 d0 = (c0 - (b0 + b0)) + a0, d1 = (c1 - (b1 + b1)) + a1;
    lo += d0 * d0;
    hi += d1 * d1;
  };
  const std::int64_t both = std::min(n, u);
  std::int64_t k = 0;
  Lanes4 a0, a1, b0, b1;
  for (; k + 8 <= both; k += 8) {
    add(k, a0, a1, b0, b1);
    const Lanes4 s0 = a0 + b0, s1 = a1 + b1;
    std::memcpy(s + k, &s0, sizeof s0);
    std::memcpy(s + k + 4, &s1, sizeof s1);
  }
  for (; k >= u && k + 8 <= n; k += 8) add(k, a0, a1, b0, b1);  // no s_k left to double: the sums alone
  double total = ((lo[0] + lo[1]) + (lo[2] + lo[3])) + ((hi[0] + hi[1]) + (hi[2] + hi[3]));
  for (std::int64_t j = k; j < n; ++j) {
    const double d = (at(j + 2 * m) - (at(j + m) + at(j + m))) + at(j);
    total += d * d;
    if (j < u) s[j] = at(j) + at(j + m);
  }
  for (std::int64_t j = std::max(k, n); j < u; ++j) s[j] = at(j) + at(j + m);
  return total;
}

FOGCAL_CLONES double second_difference_and_double(double* s, std::int64_t m, std::int64_t n, std::int64_t u) {
  return second_difference_and_double_body<false>(s, 0.0, s, m, n, u);
}

// The first level (m = 1) from the phase x itself, its s_k = x_k − x0 made as they are read (no copy).
FOGCAL_CLONES double first_difference_level(const double* x, double x0, double* s, std::int64_t n, std::int64_t u) {
  return second_difference_and_double_body<true>(x, x0, s, 1, n, u);
}

// Σ_j W_j² of the modified variance for the octave factors 1, 2, 4, …, 2^(levels−1) over one block,
// from the moving sums S^(m)_k = Σ_{i<m} x_{k+i}: W_j = S_{j+2m} − 2S_{j+m} + S_j, and
// S^(2m)_k = S^(m)_k + S^(m)_{k+m} (one vector add per value and level, no running sum). S^(1)_k is
// x_{i0+k} − x_{i0}, k < valid, read from x (the constant cancels: it adds m·x_{i0} to every
// S^(m)); `s` (room for valid − 1 values) holds S^(2), S^(4), … level by level. terms[l] is the
// number of W_j of factor 2^l in this block.
void modified_octaves(const double* x, double* s, std::int64_t valid, int levels, const std::int64_t* terms, long double* totals) {
  for (int l = 0; l < levels; ++l) {
    const std::int64_t m = std::int64_t{1} << l;
    const std::int64_t next = l + 1 < levels ? valid - m : 0;  // values of S^(2m)
    const std::int64_t n = std::max<std::int64_t>(terms[l], 0);
    const double sum = l == 0 ? first_difference_level(x, x[0], s, n, next) : second_difference_and_double(s, m, n, next);
    if (terms[l] > 0) totals[l] += sum;
    valid = next;
  }
}

struct Cluster {
  std::int64_t first_offset = 0, last_offset = 0;
  std::vector<double> buffer;    // x_held … x_{held+count−1}, when read through PhaseSource::read
  std::int64_t held = 0, count = 0;
  const double* base = nullptr;  // x at i0 + first_offset
};

// The window [begin, begin + len) of a source without data() in c.buffer: a window wider than a
// block overlaps the next block's, so what it still needs is kept and only the rest is read (the
// buffer has room for four more blocks before the kept part moves to its front). Far windows
// (one block wide) are read whole.
void read_window(const PhaseSource& phase, Cluster& c, std::int64_t begin, std::int64_t len, std::int64_t block) {
  const std::int64_t width = c.last_offset - c.first_offset + block;  // the widest window
  const std::int64_t room = width > block ? width + 4 * block : width;
  if (static_cast<std::int64_t>(c.buffer.size()) < room) c.buffer.resize(static_cast<std::size_t>(room));
  const std::int64_t end = begin + len, held_end = c.held + c.count;
  if (c.count > 0 && begin >= c.held && begin < held_end && end >= held_end) {
    if (end - c.held > room) {  // move the part still needed to the front
      std::copy(c.buffer.begin() + (begin - c.held), c.buffer.begin() + c.count, c.buffer.begin());
      c.count = held_end - begin;
      c.held = begin;
    }
    phase.read(held_end, std::span<double>(c.buffer.data() + c.count, static_cast<std::size_t>(end - held_end)));
    c.count = end - c.held;
  } else {
    phase.read(begin, std::span<double>(c.buffer.data(), static_cast<std::size_t>(len)));
    c.held = begin;
    c.count = len;
  }
  c.base = c.buffer.data() + (begin - c.held);
}

// What one pass over a range of blocks adds up, per factor.
struct PartialSums {
  std::vector<long double> adev, mdev;  // Σ d², Σ W²
  std::vector<double> w_end;            // running window sum after the range (far MDEV factors)
  std::vector<char> reached;            // the range held W_j of the factor
};

// The plan of one call: factors, lags and their clusters, shared by the passes.
class DeviationPass {
 public:
  DeviationPass(const PhaseSource& phase, std::vector<std::int64_t> factors, const DeviationOptions& o)
      : phase_(phase), N_(phase.size()), L_(std::max<std::int64_t>(64, o.block)), modified_(o.modified),
        factors_(std::move(factors)) {
    // Near factors: the octaves 1, 2, 4, … up to L_near/8 (modified_octaves over blocks of L_near).
    L_near_ = 4 * L_;
    if (modified_)
      while (near_ < static_cast<int>(factors_.size()) && factors_[near_] == (std::int64_t{1} << near_) &&
             8 * factors_[near_] <= L_near_ && N_ - 3 * factors_[near_] >= 0)
        ++near_;
    // Distinct lags, grouped into clusters whose windows [o, o+L) overlap: one read per cluster.
    offsets_.push_back(0);
    for (std::size_t f = 0; f < factors_.size(); ++f) {
      const std::int64_t m = factors_[f];
      offsets_.push_back(m);
      offsets_.push_back(2 * m);
      if (modified_ && static_cast<int>(f) >= near_ && N_ - 3 * m >= 1) offsets_.push_back(3 * m);
    }
    std::sort(offsets_.begin(), offsets_.end());
    offsets_.erase(std::unique(offsets_.begin(), offsets_.end()), offsets_.end());
    cluster_of_.resize(offsets_.size());
    for (std::size_t k = 0; k < offsets_.size(); ++k) {
      if (clusters_.empty() || offsets_[k] > clusters_.back().last_offset + L_)
        clusters_.push_back({offsets_[k], offsets_[k], {}, 0, 0, nullptr});
      clusters_.back().last_offset = offsets_[k];
      cluster_of_[k] = clusters_.size() - 1;
    }
    // Chains of octave factors (m, 2m, 4m, …, at most kChain) share their streams in one kernel.
    for (std::size_t f = 0; f < factors_.size(); ++f) {
      if (!chains_.empty() && chains_.back().second < static_cast<std::size_t>(kChain) &&
          factors_[f] == 2 * factors_[f - 1])
        ++chains_.back().second;
      else
        chains_.emplace_back(f, 1);
    }
  }

  std::int64_t blocks() const { return (N_ - 2 + L_ - 1) / L_; }

  /// Where `ranges` ranges of blocks begin (and, last, blocks()), so that each holds about the same
  /// work: a block late in the record has no terms of the largest factors (i0 ≥ N − 2m), so equal
  /// numbers of blocks left the first range with the most. The work of a block is counted per
  /// factor with terms in it, a far MDEV factor as four ADEV ones (its running sum reads four
  /// streams where a chain of up to four ADEV factors shares its streams; by perf).
  std::vector<std::int64_t> range_starts(int ranges) const {
    const std::int64_t B = blocks();
    std::vector<double> cumulative(static_cast<std::size_t>(B) + 1, 0.0);
    for (std::int64_t b = 0; b < B; ++b) {
      const std::int64_t i0 = b * L_;
      double work = 0.0;
      for (std::size_t f = 0; f < factors_.size(); ++f) {
        if (N_ - 2 * factors_[f] - i0 > 0) work += 1.0;
        if (modified_ && static_cast<int>(f) >= near_ && N_ - 3 * factors_[f] - i0 > 0) work += 4.0;
      }
      cumulative[static_cast<std::size_t>(b) + 1] = cumulative[static_cast<std::size_t>(b)] + work;
    }
    std::vector<std::int64_t> starts{0};
    for (int t = 1; t < ranges; ++t) {
      const double share = cumulative.back() * t / ranges;
      const auto at = std::lower_bound(cumulative.begin(), cumulative.end(), share) - cumulative.begin();
      starts.push_back(std::clamp<std::int64_t>(at, starts.back(), B));
    }
    starts.push_back(B);
    return starts;
  }
  std::int64_t near_blocks() const { return near_ > 0 ? (N_ - 3 + L_near_) / L_near_ : 0; }
  int near() const { return near_; }

  /// ADEV of every factor and MDEV of the far ones over blocks [b0, b1) (of L values).
  PartialSums run_blocks(std::int64_t b0, std::int64_t b1) const {
    PartialSums out = empty_sums();
    blocked_pass(b0, b1, out);
    return out;
  }
  /// The near factors' MDEV over near blocks [n0, n1) (of L_near values).
  PartialSums run_near(std::int64_t n0, std::int64_t n1) const {
    PartialSums out = empty_sums();
    near_pass(n0, n1, out);
    return out;
  }

 private:
  PartialSums empty_sums() const {
    const std::size_t F = factors_.size();
    return {std::vector<long double>(F, 0.0L), std::vector<long double>(F, 0.0L), std::vector<double>(F, 0.0),
            std::vector<char>(F, 0)};
  }

  // W_j = Σ_{i=j}^{j+m−1} d_i, read in chunks (bounded memory): where a range's running sum starts.
  // A source with data() is read in place (a copy through read() cost as much as the sums).
  double window_sum(std::int64_t j, std::int64_t m) const {
    const double* whole = phase_.data();
    std::vector<double> a, b, c;
    long double s = 0.0L;
    for (std::int64_t i0 = j; i0 < j + m; i0 += L_) {
      const std::int64_t n = std::min(L_, j + m - i0);
      const double *pa = whole + i0, *pb = whole + i0 + m, *pc = whole + i0 + 2 * m;
      if (!whole) {
        for (auto* v : {&a, &b, &c}) v->resize(static_cast<std::size_t>(n));
        phase_.read(i0, a);
        phase_.read(i0 + m, b);
        phase_.read(i0 + 2 * m, c);
        pa = a.data();
        pb = b.data();
        pc = c.data();
      }
      s += sum_second_difference(pa, pb, pc, n);  // chunks summed in double, the chunks in long double
      if (whole)
        for (const std::int64_t lag : {std::int64_t{0}, m, 2 * m}) phase_.release(i0 + lag, n);
    }
    return static_cast<double>(s);
  }

  void blocked_pass(std::int64_t b0, std::int64_t b1, PartialSums& out) const {
    const std::size_t F = factors_.size();
    std::vector<Cluster> clusters = clusters_;
    const double* whole = phase_.data();
    auto at = [&](std::int64_t offset) {
      const auto k = static_cast<std::size_t>(std::lower_bound(offsets_.begin(), offsets_.end(), offset) - offsets_.begin());
      const Cluster& c = clusters[cluster_of_[k]];
      return c.base + (offset - c.first_offset);
    };
    std::vector<double> sum_a(F, 0.0), w(F, 0.0);
    if (modified_)
      for (std::size_t f = static_cast<std::size_t>(near_); f < F; ++f)
        if (b0 * L_ <= N_ - 3 * factors_[f]) w[f] = window_sum(b0 * L_, factors_[f]);
    std::int64_t released = b0;  // the blocks before it are released
    for (std::int64_t b = b0; b < b1; ++b) {
      const std::int64_t i0 = b * L_;
      // The part of each window the next blocks do not read again, kReleaseBlocks blocks at a time:
      // each release of a mapping is a TLB shootdown on the other threads' cores.
      if (whole && b - released >= kReleaseBlocks) {
        for (const Cluster& c : clusters) phase_.release(released * L_ + c.first_offset, (b - released) * L_);
        released = b;
      }
      for (Cluster& c : clusters) {
        const std::int64_t begin = i0 + c.first_offset;
        if (begin >= N_) {
          c.base = nullptr;
          continue;
        }
        const std::int64_t len = std::min(N_, i0 + c.last_offset + L_) - begin;
        if (whole) c.base = whole + begin;
        else read_window(phase_, c, begin, len, L_);
      }
      for (const auto& [f0, g] : chains_) {
        const std::int64_t top = factors_[f0 + g - 1];
        if (N_ - 2 * top - i0 >= L_) {  // a whole block for every factor of the chain
          const double* p[kChain + 2] = {at(0)};
          for (std::size_t j = 0; j <= g; ++j) p[j + 1] = at(factors_[f0] << j);
          sum_sq_second_difference_chain(p, static_cast<int>(g), L_, &sum_a[f0]);
          for (std::size_t f = f0; f < f0 + g; ++f) out.adev[f] += sum_a[f];
        } else {
          for (std::size_t f = f0; f < f0 + g; ++f) {
            const std::int64_t m = factors_[f];
            const std::int64_t na = std::min(L_, N_ - 2 * m - i0);
            if (na > 0) out.adev[f] += sum_sq_second_difference(at(0), at(m), at(2 * m), na);
          }
        }
        // The far MDEV factors of the chain while its windows x_{i+m}, x_{i+2m} are still in cache.
        if (modified_)
          for (std::size_t f = std::max(f0, static_cast<std::size_t>(near_)); f < f0 + g; ++f) {
            const std::int64_t m = factors_[f];
            const std::int64_t nm = std::min(L_, N_ - 3 * m - i0);
            if (nm > 0) {
              out.mdev[f] += sum_sq_running(at(0), at(m), at(2 * m), at(3 * m), nm, w[f]);
              out.reached[f] = 1;
            }
          }
      }
    }
    if (whole && b1 > b0)
      for (const Cluster& c : clusters)
        phase_.release(released * L_ + c.first_offset, (b1 - 1 - released) * L_ + c.last_offset - c.first_offset + L_);
    out.w_end = w;
  }

  void near_pass(std::int64_t n0, std::int64_t n1, PartialSums& out) const {
    if (near_ == 0 || n1 <= n0) return;
    const std::int64_t span = L_near_ + 3 * factors_[near_ - 1] - 1;  // x values a block needs
    std::vector<double> moving(static_cast<std::size_t>(span)), read;
    const double* whole = phase_.data();
    std::int64_t terms[64];
    for (std::int64_t b = n0; b < n1; ++b) {
      const std::int64_t i0 = b * L_near_;
      const std::int64_t valid = std::min(N_ - i0, span);
      const double* x = whole ? whole + i0 : nullptr;
      if (!whole) {
        read.resize(static_cast<std::size_t>(valid));
        phase_.read(i0, read);
        x = read.data();
      }
      for (int l = 0; l < near_; ++l) terms[l] = std::min(L_near_, N_ - 3 * factors_[l] + 1 - i0);
      modified_octaves(x, moving.data(), valid, near_, terms, out.mdev.data());
      if (whole) phase_.release(i0, std::min(L_near_, valid));
    }
    if (whole) phase_.release((n1 - 1) * L_near_, span);
  }

  const PhaseSource& phase_;
  std::int64_t N_, L_, L_near_ = 0;
  bool modified_;
  std::vector<std::int64_t> factors_;
  int near_ = 0;
  std::vector<std::int64_t> offsets_;
  std::vector<Cluster> clusters_;
  std::vector<std::size_t> cluster_of_;
  std::vector<std::pair<std::size_t, std::size_t>> chains_;  // first factor, length
};

}  // namespace

AllanResult allan_deviation(const PhaseSource& phase, std::span<const std::int64_t> factors_in,
                            const DeviationOptions& o) {
  const std::int64_t N = phase.size();
  AllanResult r;
  r.phase_points = N;
  r.sample_period = o.sample_period;
  r.confidence = o.confidence;
  std::vector<std::int64_t> factors(factors_in.begin(), factors_in.end());
  std::sort(factors.begin(), factors.end());
  factors.erase(std::unique(factors.begin(), factors.end()), factors.end());
  std::erase_if(factors, [N](std::int64_t m) { return m < 1 || N - 2 * m < 1; });
  const DeviationPass pass(phase, factors, o);

  // Jobs: the record's blocks in `threads` contiguous ranges of equal work (ADEV, far MDEV), then
  // the near MDEV in chunks of kNearChunk near blocks, each independent of the others; the threads
  // take them in that order, so the short chunks even out the threads' ends. The sums are added in
  // job order: a thread count gives the same result every time.
  constexpr std::int64_t kNearChunk = 4;
  const std::int64_t blocks = pass.blocks(), near_blocks = pass.near_blocks();
  const int threads = static_cast<int>(std::clamp<std::int64_t>(o.threads, 1, std::max<std::int64_t>(1, blocks / 4)));
  const std::vector<std::int64_t> starts = pass.range_starts(threads);
  const std::int64_t chunks = (near_blocks + kNearChunk - 1) / kNearChunk;
  std::vector<PartialSums> parts(static_cast<std::size_t>(threads + chunks));
  detail::parallel_for(parts.size(), threads, [&](std::size_t i) {  // a source's read error is rethrown
    const auto t = static_cast<std::int64_t>(i);
    if (t < threads) {
      parts[i] = pass.run_blocks(starts[i], starts[i + 1]);
    } else {
      const std::int64_t c = t - threads;
      parts[i] = pass.run_near(c * kNearChunk, std::min(near_blocks, (c + 1) * kNearChunk));
    }
  });
  const double tau0 = o.sample_period, s2 = o.phase_scale * o.phase_scale;
  for (std::size_t f = 0; f < factors.size(); ++f) {
    const std::int64_t m = factors[f];
    long double total_a = 0.0L, total_m = 0.0L;
    double last_window = 0.0;  // W_{N−3m} of the running sum (far factors)
    for (const PartialSums& part : parts) {
      total_a += part.adev[f];
      total_m += part.mdev[f];
      if (part.reached[f]) last_window = part.w_end[f];
    }
    AllanPoint p;
    p.m = m;
    p.tau = static_cast<double>(m) * tau0;
    p.terms = N - 2 * m;
    const double md = static_cast<double>(m);
    p.avar = static_cast<double>(total_a) * s2 / (2.0 * md * md * tau0 * tau0 * static_cast<double>(p.terms));
    p.adev = std::sqrt(p.avar);
    if (o.modified && N - 3 * m >= 0) {
      const bool near = static_cast<int>(f) < pass.near();  // moving sums include the last window
      const double sm = static_cast<double>(total_m) + (near ? 0.0 : last_window * last_window);
      p.mvar = sm * s2 / (2.0 * md * md * md * md * tau0 * tau0 * static_cast<double>(N - 3 * m + 1));
      p.mdev = std::sqrt(p.mvar);
    }
    r.points.push_back(p);
  }
  return r;
}

// ---- EDF and χ² ----

double edf_overlapping(PowerLaw type, std::int64_t phase_points, std::int64_t m_int) {
  const double N = static_cast<double>(phase_points), m = static_cast<double>(m_int);
  double edf = 0.0;
  switch (type) {
    case PowerLaw::white_pm:
      edf = (N + 1.0) * (N - 2.0 * m) / (2.0 * (N - m));
      break;
    case PowerLaw::flicker_pm:
      edf = std::exp(std::sqrt(std::log((N - 1.0) / m) * std::log((2.0 * m + 1.0) * (N - 1.0) / 4.0)));
      break;
    case PowerLaw::white_fm:
      edf = (3.0 * (N - 1.0) / (2.0 * m) - 2.0 * (N - 2.0) / N) * 4.0 * m * m / (4.0 * m * m + 5.0);
      break;
    case PowerLaw::flicker_fm:
      edf = m_int == 1 ? 2.0 * (N - 2.0) / (2.3 * N - 4.9) : 5.0 * N * N / (4.0 * m * (N + 3.0 * m));
      break;
    case PowerLaw::random_walk_fm:
      edf = (N - 2.0) / m * ((N - 1.0) * (N - 1.0) - 3.0 * m * (N - 1.0) + 4.0 * m * m) / ((N - 3.0) * (N - 3.0));
      break;
  }
  // The formulas lose meaning at the very longest τ; one degree of freedom is the floor.
  return std::max(edf, 1.0);
}

namespace {
// Q(a, x) = 1 − P(a, x) for large a and x near a, by Temme's uniform asymptotic expansion
// (DLMF 8.12.3–8.12.9): Q = ½ erfc(η √(a/2)) + e^{−aη²/2} / √(2πa) · (c0(η) + c1(η)/a), with
// λ = x/a, ½η² = λ − 1 − ln λ, η of the sign of λ − 1, and
//   c0 = 1/(λ−1) − 1/η,   c1 = 1/η³ − 1/(λ−1)³ − 1/(λ−1)² − 1/(12(λ−1)).
// The next term is c2/a² with |c2| ≲ 0.005 here: below 1e-13 for a ≥ kTemmeA. Near λ = 1 the
// differences cancel, so c0 and c1 come from their Taylor series in η there (DLMF 8.12.10–8.12.11;
// at the switch, |η| = 2·10^-3, they agree with the closed forms, evaluated with mpmath, to 6·10^-15
// and 8·10^-12: the next terms), and ½η² from t − ln(1 + t) summed as a series (t = λ − 1), not as
// a difference.
constexpr double kTemmeA = 1e4;
double gamma_q_temme(double a, double x) {
  const double t = (x - a) / a;
  double half_eta2;
  if (std::abs(t) < 0.1) {  // t²/2 − t³/3 + t⁴/4 − …
    half_eta2 = 0.0;
    double power = t * t;
    for (int k = 2; k < 60; ++k, power *= -t) {
      const double term = power / k;
      half_eta2 += term;
      if (std::abs(term) < 1e-18 * half_eta2) break;
    }
  } else {
    half_eta2 = t - std::log1p(t);
  }
  const double eta = std::copysign(std::sqrt(2.0 * half_eta2), t);
  double c0, c1;
  if (std::abs(eta) < 2e-3) {
    c0 = -1.0 / 3.0 + eta * (1.0 / 12.0 + eta * (-2.0 / 135.0 + eta * (1.0 / 864.0)));
    c1 = -1.0 / 540.0 + eta * (-1.0 / 288.0 + eta * (1.0 / 378.0));
  } else {
    const double u = 1.0 / t, v = 1.0 / eta;
    c0 = u - v;
    c1 = v * v * v - u * u * u - u * u - u / 12.0;
  }
  const double erfc_part = 0.5 * std::erfc(eta * std::sqrt(0.5 * a));
  return erfc_part + std::exp(-a * half_eta2) / std::sqrt(2.0 * std::numbers::pi * a) * (c0 + c1 / a);
}
}  // namespace

double gamma_p(double a, double x) {
  if (x <= 0.0) return 0.0;
  // The series and the continued fraction below need O(√a) terms near x = a, more than their
  // caps once a is large (at a = 5·10⁶ the series stopped at P(a, a) = 0.17 instead of 0.50):
  // there, the uniform expansion. Away from x ≈ a both converge in a few dozen terms.
  if (a >= kTemmeA && std::abs(x - a) < 0.3 * a) return 1.0 - gamma_q_temme(a, x);
  const double lead = std::exp(a * std::log(x) - x - std::lgamma(a));
  if (x < a + 1.0) {  // series
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-16) break;
    }
    return std::min(1.0, sum * lead);
  }
  // Continued fraction for Q (modified Lentz).
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-16) break;
  }
  return std::max(0.0, 1.0 - lead * h);
}

double chi2_quantile(double p, double dof) {
  if (!(p > 0.0 && p < 1.0) || !(dof > 0.0)) throw std::invalid_argument("chi2_quantile: p in (0,1), dof > 0");
  const double a = dof / 2.0;
  double lo = 0.0, hi = std::max(1.0, dof);
  while (gamma_p(a, hi / 2.0) < p) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-14 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (gamma_p(a, mid / 2.0) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

namespace {
// Each term's σ² at τ and its power-law type (the ramp, deterministic, is given the RW FM EDF).
struct Share { PowerLaw type; double var; };
std::vector<Share> shares(const model::GyroNoise& n, double tau) {
  const double c = 2.0 * std::numbers::ln2 / std::numbers::pi;
  return {{PowerLaw::white_pm, 3.0 * n.quantization * n.quantization / (tau * tau)},
          {PowerLaw::white_fm, n.angle_random_walk * n.angle_random_walk / tau},
          {PowerLaw::flicker_fm, c * n.bias_instability * n.bias_instability},
          {PowerLaw::random_walk_fm, n.rate_random_walk * n.rate_random_walk * tau / 3.0},
          {PowerLaw::random_walk_fm, n.rate_ramp * n.rate_ramp * tau * tau / 2.0}};
}
}  // namespace

namespace {
// Mod σ² / σ² of each term for large m (white PM exactly 1/m); the ramp's second differences are
// constant, so its ratio is 1.
double modified_ratio(int term, std::int64_t m) {
  switch (term) {
    case 0: return 1.0 / static_cast<double>(m);
    case 1: return 0.5;
    case 2: return 0.674;
    case 3: return 0.824;
    default: return 1.0;
  }
}

std::pair<double, double> chi2_interval(double var, double edf, double confidence) {
  const double tail = (1.0 - confidence) / 2.0;
  return {std::sqrt(var * edf / chi2_quantile(1.0 - tail, edf)), std::sqrt(var * edf / chi2_quantile(tail, edf))};
}
}  // namespace

void attach_confidence(AllanResult& r, const model::GyroNoise& model, const AvarCovariance* covariance) {
  const bool have_model = model.quantization > 0.0 || model.angle_random_walk > 0.0 || model.bias_instability > 0.0 ||
                          model.rate_random_walk > 0.0 || model.rate_ramp > 0.0;
  // AVAR: with a model, edf = 2σ⁴/var(σ̂²) from the exact Gaussian variance of the mixture
  // (AvarCovariance's diagonal, which includes the correlation between the terms' parts); without
  // one, SP 1065's white FM.
  const std::size_t n = r.points.size();
  std::vector<double> var;
  if (have_model)
    var = covariance && covariance->size() == n ? covariance->variances(model) : AvarCovariance(r, true).variances(model);
  for (std::size_t i = 0; i < n; ++i) {
    AllanPoint& p = r.points[i];
    const double level = model::allan_variance(model, p.tau);
    const double v = have_model ? var[i] : 0.0;
    p.edf = have_model && v > 0.0 && level > 0.0 ? std::max(1.0, 2.0 * level * level / v)
                                                 : edf_overlapping(PowerLaw::white_fm, r.phase_points, p.m);
    std::tie(p.adev_lo, p.adev_hi) = chi2_interval(p.avar, p.edf, r.confidence);
    if (!(p.mvar > 0.0)) continue;
    // MDEV: Greenhall & Riley EDF per type; the mixture with the standard deviations of the
    // terms' parts added linearly, sd = Σ v_k √(2/edf_k) (their parts are positively correlated;
    // by Cauchy–Schwarz this is the upper bound of the variance, and for AVAR it is within a few
    // per cent of the exact value where two terms cross). Without a model: white FM.
    double total = 0.0, sd = 0.0;
    if (have_model) {
      const auto parts = shares(model, p.tau);
      for (std::size_t k = 0; k < parts.size(); ++k) {
        const double vk = parts[k].var * modified_ratio(static_cast<int>(k), p.m);
        total += vk;
        sd += vk / std::sqrt(edf_modified(parts[k].type, r.phase_points, p.m));
      }
    }
    p.mdev_edf = total > 0.0 && sd > 0.0 ? std::max(1.0, total * total / (sd * sd))
                                         : edf_modified(PowerLaw::white_fm, r.phase_points, p.m);
    std::tie(p.mdev_lo, p.mdev_hi) = chi2_interval(p.mvar, p.mdev_edf, r.confidence);
  }
}

// ---- Greenhall & Riley EDF, modified variances (d = 2, F = 1, S = m) ----

namespace {
double gh_sw(double t, int alpha) {
  const double a = std::abs(t);
  switch (alpha) {
    case 2: return -a;
    case 1: return t == 0.0 ? 0.0 : t * t * std::log(a);
    case 0: return a * a * a;
    case -1: return t == 0.0 ? 0.0 : t * t * t * t * std::log(a);
    case -2: return a * a * a * a * a;
    default: throw std::invalid_argument("edf_modified: unsupported noise type");
  }
}
double gh_sx(double t, double F, int alpha) { return F * F * (2.0 * gh_sw(t, alpha) - gh_sw(t - 1.0 / F, alpha) - gh_sw(t + 1.0 / F, alpha)); }
double gh_sz(double t, double F, int alpha) {
  return 6.0 * gh_sx(t, F, alpha) - 4.0 * gh_sx(t - 1.0, F, alpha) - 4.0 * gh_sx(t + 1.0, F, alpha) +
         gh_sx(t - 2.0, F, alpha) + gh_sx(t + 2.0, F, alpha);
}
double gh_basic_sum(double J, double M, double S, double F, int alpha) {
  const double s0 = gh_sz(0.0, F, alpha);
  double sum = s0 * s0 + (1.0 - J / M) * std::pow(gh_sz(J / S, F, alpha), 2);
  for (int j = 1; j < static_cast<int>(J); ++j) sum += 2.0 * (1.0 - j / M) * std::pow(gh_sz(j / S, F, alpha), 2);
  return sum;
}
}  // namespace

double edf_modified(PowerLaw type, std::int64_t phase_points, std::int64_t m_int) {
  const int alpha = static_cast<int>(type);
  const double N = static_cast<double>(phase_points), m = static_cast<double>(m_int), S = m, d = 2.0;
  const double M = 1.0 + std::floor(S * (N - 3.0 * m) / m);  // L = m/F + m d = 3m
  if (M < 1.0) return 1.0;
  const double J = std::min(M, (d + 1.0) * S);
  constexpr double kJmax = 100.0;
  const double r = M / S;
  double inv = 0.0;
  if (J <= kJmax) {
    inv = gh_basic_sum(J, M, S, 1.0, alpha) / (std::pow(gh_sz(0.0, 1.0, alpha), 2) * M);
  } else if (r > d + 1.0) {
    // Table 1, d = 2, by α = 2, 1, 0, −1, −2.
    static constexpr double a0[5] = {7.0 / 9.0, 0.997, 1.033, 1.048, 1.302};
    static constexpr double a1[5] = {1.0 / 2.0, 0.616, 0.607, 0.534, 0.535};
    const int row = 2 - alpha;
    inv = (a0[row] - a1[row] / r) / r;
  } else {
    inv = gh_basic_sum(kJmax, kJmax, kJmax / r, 1.0, alpha) / (std::pow(gh_sz(0.0, 1.0, alpha), 2) * kJmax);
  }
  return std::max(1.0, 1.0 / inv);
}

}  // namespace fogcal::calib
