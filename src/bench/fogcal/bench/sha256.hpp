#pragma once
// SHA-256 (FIPS 180-4) from OpenSSL's libcrypto (EVP), for the plan hash a run records
// (docs/run-store.md) and the coefficient file's content hash (docs/coefficient-file.md).

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

struct evp_md_ctx_st;  // OpenSSL's EVP_MD_CTX, kept out of this header

namespace fogcal::bench {

using Sha256Digest = std::array<std::uint8_t, 32>;

/// Incremental SHA-256 (for data that arrives in pieces).
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void update(std::span<const std::uint8_t> bytes);
  void update(std::string_view text);
  /// The digest; the object must not be updated afterwards.
  Sha256Digest finish();

 private:
  struct Free {
    void operator()(evp_md_ctx_st* ctx) const;
  };
  std::unique_ptr<evp_md_ctx_st, Free> ctx_;
};

Sha256Digest sha256(std::span<const std::uint8_t> bytes);
/// Lower-case hex SHA-256 of `text` / of `bytes`.
std::string sha256_hex(std::string_view text);
std::string sha256_hex(std::span<const std::uint8_t> bytes);
/// Lower-case hex of a digest (64 characters).
std::string to_hex(const Sha256Digest& digest);
/// Reads 64 hex digits (either case) into `out`; false (and `out` unspecified) when `hex` is not that.
bool parse_sha256_hex(std::string_view hex, Sha256Digest& out);

}  // namespace fogcal::bench
