#include "fogcal/bench/coefficient_transfer.hpp"

#include <algorithm>
#include <string>

#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench {

namespace probe = wire::probe;

void stage_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout) {
  if (file.empty() || file.size() > probe::kCoeffFileMax)
    throw ProbeLinkError(ProbeLinkError::Kind::Protocol,
                         link.describe() + ": a coefficient file of " + std::to_string(file.size()) +
                             " bytes does not fit the probe (1 to 65536)");
  for (std::size_t at = 0; at < file.size(); at += probe::kCoeffChunkMax)
    link.coeff_write(static_cast<std::uint32_t>(at), file.subspan(at, std::min(probe::kCoeffChunkMax, file.size() - at)),
                     timeout);
}

void commit_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout) {
  link.coeff_commit(static_cast<std::uint32_t>(file.size()), probe::crc32(file), timeout);
}

void write_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout) {
  stage_coefficient_file(link, file, timeout);
  commit_coefficient_file(link, file, timeout);
}

std::vector<std::uint8_t> read_coefficient_file(ProbeLink& link, std::chrono::milliseconds timeout) {
  std::vector<std::uint8_t> file;
  constexpr auto kChunk = static_cast<std::uint8_t>(probe::kCoeffChunkMax);
  for (;;) {
    if (file.size() > probe::kCoeffFileMax)
      throw ProbeLinkError(ProbeLinkError::Kind::Protocol,
                           link.describe() + ": the probe's stored file reads longer than 65536 bytes");
    const probe::CoeffData d = link.coeff_read(static_cast<std::uint32_t>(file.size()), kChunk, timeout);
    file.insert(file.end(), d.bytes.begin(), d.bytes.end());
    if (d.bytes.size() < kChunk) return file;
  }
}

}  // namespace fogcal::bench
