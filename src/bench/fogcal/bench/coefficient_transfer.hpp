#pragma once
// Whole coefficient files to and from a probe over bench::ProbeLink (docs/probe-protocol.md
// §The coefficient file): chunked writes, the commit, the read-back. `fogcal upload` uses them.

#include <chrono>
#include <cstdint>
#include <span>
#include <vector>

#include "fogcal/bench/probe_link.hpp"

namespace fogcal::bench {

/// Writes `file` into the probe's staging buffer in CoeffWrite chunks of up to 251 bytes, in
/// order. Nothing is committed: the probe's stored file is unchanged. Throws ProbeLinkError.
void stage_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout);
/// Commits the staged `file` with its length and CRC-32 (zlib). Throws ProbeLinkError; a refused
/// commit is Refused with the probe's result (BadCrc: the bytes received differ from `file`;
/// BadValue: the probe will not run the file) and leaves the probe's stored file unchanged.
void commit_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout);
/// Both: stage, then commit.
void write_coefficient_file(ProbeLink& link, std::span<const std::uint8_t> file, std::chrono::milliseconds timeout);

/// The probe's stored file, read with CoeffRead in chunks of 251 bytes until a shorter reply.
/// Throws ProbeLinkError.
std::vector<std::uint8_t> read_coefficient_file(ProbeLink& link, std::chrono::milliseconds timeout);

}  // namespace fogcal::bench
