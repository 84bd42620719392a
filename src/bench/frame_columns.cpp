// The `columns` frame chunk of the run store (docs/run-store.md §Frame chunks).
#include "frame_columns.hpp"

#include <zlib.h>

#include <array>
#include <cstring>
#include <stdexcept>
#include <type_traits>

namespace fogcal::bench::frame_columns {

namespace {

using wire::probe::DataFrame;

// A zlib stream kept from chunk to chunk (deflateInit allocates ≈ 270 KB, inflateInit ≈ 40 KB:
// once per thread, not once per column).
class Deflater {
 public:
  Deflater() {
    if (deflateInit(&z_, 6) != Z_OK) throw std::runtime_error("zlib: cannot start deflate");
  }
  ~Deflater() { deflateEnd(&z_); }
  Deflater(const Deflater&) = delete;
  Deflater& operator=(const Deflater&) = delete;
  void compress(std::span<const std::uint8_t> in, std::vector<std::uint8_t>& out) {
    deflateReset(&z_);
    const std::size_t at = out.size();
    out.resize(at + deflateBound(&z_, static_cast<uLong>(in.size())));
    z_.next_in = const_cast<Bytef*>(in.data());
    z_.avail_in = static_cast<uInt>(in.size());
    z_.next_out = out.data() + at;
    z_.avail_out = static_cast<uInt>(out.size() - at);
    if (deflate(&z_, Z_FINISH) != Z_STREAM_END) throw std::runtime_error("zlib: deflate did not finish");
    // Drop the unused tail (erase, not resize: GCC 12 at -O1 cannot see that this resize only
    // shrinks and warns of a huge memset, which -Werror makes an error).
    out.erase(out.end() - static_cast<std::ptrdiff_t>(z_.avail_out), out.end());
  }

 private:
  z_stream z_{};
};

class Inflater {
 public:
  Inflater() {
    if (inflateInit(&z_) != Z_OK) throw std::runtime_error("zlib: cannot start inflate");
  }
  ~Inflater() { inflateEnd(&z_); }
  Inflater(const Inflater&) = delete;
  Inflater& operator=(const Inflater&) = delete;
  /// The whole of `in` as one zlib stream into out (at most out.size() bytes); the bytes it
  /// inflated to, or −1 if `in` is not exactly one stream or inflates to more.
  std::ptrdiff_t inflate_all(std::span<const std::uint8_t> in, std::span<std::uint8_t> out) {
    inflateReset(&z_);
    z_.next_in = const_cast<Bytef*>(in.data());
    z_.avail_in = static_cast<uInt>(in.size());
    z_.next_out = out.data();
    z_.avail_out = static_cast<uInt>(out.size());
    if (inflate(&z_, Z_FINISH) != Z_STREAM_END || z_.avail_in != 0) return -1;
    return static_cast<std::ptrdiff_t>(out.size() - z_.avail_out);
  }

 private:
  z_stream z_{};
};

Deflater& deflater() {
  thread_local Deflater d;
  return d;
}
Inflater& inflater() {
  thread_local Inflater i;
  return i;
}

// Unsigned w-bit integer of each column.
template <class U>
constexpr std::size_t max_varint_bytes = (8 * sizeof(U) + 6) / 7;

// Column k's value of a frame, as its field's bits.
std::uint64_t field(const DataFrame& f, std::size_t k) {
  switch (k) {
    case 0: return f.sequence;
    case 1: return f.time_us;
    case 2: case 3: case 4: return static_cast<std::uint32_t>(f.gyro[k - 2]);
    case 5: case 6: case 7: return static_cast<std::uint32_t>(f.accel[k - 5]);
    case 8: return static_cast<std::uint16_t>(f.gyro_temperature_cdeg);
    case 9: return static_cast<std::uint16_t>(f.accel_temperature_cdeg);
    default: return f.status;
  }
}

// Bytes per column value: sequence 4, time 8, counts 4, temperatures and status 2.
constexpr std::array<int, kColumns> kWidth = {4, 8, 4, 4, 4, 4, 4, 4, 2, 2, 2};

// d = u_j − u_{j−1} (mod 2^w, u_{−1} = 0) as a signed w-bit integer, zigzag-mapped, LEB128.
template <class U>
void put_varints(std::span<const DataFrame> frames, std::size_t k, std::vector<std::uint8_t>& out) {
  using S = std::make_signed_t<U>;
  U prev = 0;
  for (const DataFrame& f : frames) {
    const auto u = static_cast<U>(field(f, k));
    const auto d = static_cast<U>(u - prev);
    prev = u;
    auto z = static_cast<U>(static_cast<U>(d << 1) ^ static_cast<U>(static_cast<S>(d) >> (8 * sizeof(U) - 1)));
    while (z >= 0x80) {
      out.push_back(static_cast<std::uint8_t>(z | 0x80));
      z = static_cast<U>(z >> 7);
    }
    out.push_back(static_cast<std::uint8_t>(z));
  }
}

// The inverse: `count` values from exactly the bytes [p, end); false if they are not that.
template <class U>
bool get_varints(const std::uint8_t* p, const std::uint8_t* end, std::size_t count, U* out) {
  constexpr int bits = 8 * sizeof(U);
  U prev = 0;
  for (std::size_t j = 0; j < count; ++j) {
    if (p == end) return false;
    std::uint64_t z = *p++;
    if (z >= 0x80) [[unlikely]] {
      z &= 0x7f;
      int shift = 7;
      for (;;) {
        if (p == end || shift >= bits) return false;
        const std::uint64_t b = *p++;
        if (shift + 7 > bits && (b & 0x7f) >> (bits - shift) != 0) return false;  // more than w bits
        z |= (b & 0x7f) << shift;
        if (b < 0x80) break;
        shift += 7;
      }
    }
    const auto zu = static_cast<U>(z);
    const auto d = static_cast<U>(static_cast<U>(zu >> 1) ^ static_cast<U>(U{0} - static_cast<U>(zu & 1)));
    prev = static_cast<U>(prev + d);
    out[j] = prev;
  }
  return p == end;
}

// Where each column's section lies in the blob; false if the directory does not add up.
bool sections(std::span<const std::uint8_t> blob, std::array<std::span<const std::uint8_t>, kColumns>& out) {
  if (blob.size() < kDirectoryBytes) return false;
  std::size_t at = kDirectoryBytes;
  for (std::size_t k = 0; k < kColumns; ++k) {
    std::uint32_t n = 0;
    for (int b = 3; b >= 0; --b) n = (n << 8) | blob[4 * k + static_cast<std::size_t>(b)];
    if (n > blob.size() - at) return false;
    out[k] = blob.subspan(at, n);
    at += n;
  }
  return at == blob.size();
}

// Column k of `count` frames inflated and decoded into out.
template <class U>
bool column(std::span<const std::uint8_t> section, std::size_t count, std::vector<std::uint8_t>& scratch, U* out) {
  scratch.resize(count * max_varint_bytes<U>);
  const std::ptrdiff_t n = inflater().inflate_all(section, scratch);
  return n >= 0 && get_varints<U>(scratch.data(), scratch.data() + n, count, out);
}

}  // namespace

std::vector<std::uint8_t> encode(std::span<const DataFrame> frames) {
  std::vector<std::uint8_t> out(kDirectoryBytes), varints;
  varints.reserve(frames.size() * 10);
  for (std::size_t k = 0; k < kColumns; ++k) {
    varints.clear();
    if (kWidth[k] == 8) put_varints<std::uint64_t>(frames, k, varints);
    else if (kWidth[k] == 4) put_varints<std::uint32_t>(frames, k, varints);
    else put_varints<std::uint16_t>(frames, k, varints);
    const std::size_t before = out.size();
    deflater().compress(varints, out);
    const auto n = static_cast<std::uint32_t>(out.size() - before);
    for (int b = 0; b < 4; ++b) out[4 * k + static_cast<std::size_t>(b)] = static_cast<std::uint8_t>(n >> (8 * b));
  }
  return out;
}

bool decode(std::span<const std::uint8_t> blob, std::size_t count, std::vector<DataFrame>& out) {
  std::array<std::span<const std::uint8_t>, kColumns> s;
  if (!sections(blob, s)) return false;
  thread_local std::vector<std::uint8_t> scratch;
  thread_local std::vector<std::uint64_t> v64;
  thread_local std::vector<std::uint32_t> v32;
  thread_local std::vector<std::uint16_t> v16;
  v64.resize(count);
  v32.resize(count);
  v16.resize(count);
  const std::size_t first = out.size();
  out.resize(first + count);
  DataFrame* f = out.data() + first;
  for (std::size_t k = 0; k < kColumns; ++k) {
    bool ok = false;
    if (kWidth[k] == 8) ok = column<std::uint64_t>(s[k], count, scratch, v64.data());
    else if (kWidth[k] == 4) ok = column<std::uint32_t>(s[k], count, scratch, v32.data());
    else ok = column<std::uint16_t>(s[k], count, scratch, v16.data());
    if (!ok) {
      out.resize(first);
      return false;
    }
    for (std::size_t j = 0; j < count; ++j) {
      DataFrame& d = f[j];
      switch (k) {
        case 0: d.sequence = v32[j]; break;
        case 1: d.time_us = v64[j]; break;
        case 2: case 3: case 4: d.gyro[k - 2] = static_cast<std::int32_t>(v32[j]); break;
        case 5: case 6: case 7: d.accel[k - 5] = static_cast<std::int32_t>(v32[j]); break;
        case 8: d.gyro_temperature_cdeg = static_cast<std::int16_t>(v16[j]); break;
        case 9: d.accel_temperature_cdeg = static_cast<std::int16_t>(v16[j]); break;
        default: d.status = v16[j]; break;
      }
    }
  }
  return true;
}

bool decode_gyro(std::span<const std::uint8_t> blob, std::size_t axis, std::span<std::uint32_t> sequence,
                 std::span<std::int32_t> gyro) {
  std::array<std::span<const std::uint8_t>, kColumns> s;
  if (axis > 2 || (!sequence.empty() && sequence.size() != gyro.size()) || !sections(blob, s)) return false;
  thread_local std::vector<std::uint8_t> scratch;
  static_assert(sizeof(std::int32_t) == sizeof(std::uint32_t));
  return (sequence.empty() || column<std::uint32_t>(s[kSequence], sequence.size(), scratch, sequence.data())) &&
         column<std::uint32_t>(s[kGyro + axis], gyro.size(), scratch, reinterpret_cast<std::uint32_t*>(gyro.data()));
}

}  // namespace fogcal::bench::frame_columns
