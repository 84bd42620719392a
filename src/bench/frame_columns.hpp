#pragma once
// The run store's `columns` frame chunk (schema version 5, docs/run-store.md §Frame chunks): a
// chunk's data frames as one column per payload field, each delta-coded, zigzag-mapped, written as
// LEB128 varints and zlib-compressed on its own, so that a reader can inflate one channel alone.
// Internal to fogcal_bench (the run store and its tests).
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fogcal/wire/probe_protocol.hpp"

namespace fogcal::bench::frame_columns {

/// The payload's fields in payload order: sequence, time, gyro x y z, accel x y z, the two
/// temperatures, status.
inline constexpr std::size_t kColumns = 11;
inline constexpr std::size_t kSequence = 0;
inline constexpr std::size_t kGyro = 2;  // gyro x; y and z follow
inline constexpr std::size_t kDirectoryBytes = 4 * kColumns;

/// The chunk of `frames` (at least one).
std::vector<std::uint8_t> encode(std::span<const wire::probe::DataFrame> frames);

/// Every frame of a chunk of `count` frames, appended to `out`; false if `blob` is not one.
bool decode(std::span<const std::uint8_t> blob, std::size_t count, std::vector<wire::probe::DataFrame>& out);

/// Only the sequences and one gyro axis's counts (0 x, 1 y, 2 z) of a chunk of
/// sequence.size() == gyro.size() frames (an empty `sequence`: the counts alone, of gyro.size()
/// frames); false if `blob` is not such a chunk. Thread-safe.
bool decode_gyro(std::span<const std::uint8_t> blob, std::size_t axis, std::span<std::uint32_t> sequence,
                 std::span<std::int32_t> gyro);

}  // namespace fogcal::bench::frame_columns
