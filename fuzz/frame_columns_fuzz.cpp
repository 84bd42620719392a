// Fuzz target: the run store's `columns` frame chunk decoder (bench::frame_columns, docs/run-store.md
// §Frame chunks), which reads a blob from disk that a damaged store may have changed. Input:
// bytes 0–1 the chunk's frame count (little-endian, modulo 4097: a store's chunks hold at most
// 4096 frames), byte 2 the gyro axis (modulo 4), the rest the blob.
//
// Properties:
//  1. decode and decode_gyro return true or false, never throw, never read outside the blob.
//  2. decode appends exactly `count` frames when it accepts, and leaves its output as it was when
//     it refuses.
//  3. What decode accepts, encode writes as a chunk that decodes to the same frames.
//  4. decode_gyro refuses axis 3 and mismatched spans; where decode accepts, decode_gyro accepts
//     the same blob and returns the same sequences and that axis's gyro counts; so does it with an
//     empty sequence span (the counts alone).
#include <array>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "frame_columns.hpp"
#include "fuzz_check.hpp"

namespace columns = fogcal::bench::frame_columns;
using fogcal::wire::probe::DataFrame;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  const std::size_t count = (data[0] | std::size_t{data[1]} << 8) % 4097;
  const std::size_t axis = data[2] % 4;
  // The blob in its own allocation, so that a read past its end is a sanitizer report.
  const std::vector<std::uint8_t> blob(data + 3, data + size);

  const DataFrame sentinel{.sequence = 7, .time_us = 11, .gyro = {1, 2, 3}, .accel = {4, 5, 6}};
  std::vector<DataFrame> frames = {sentinel};
  const bool accepted = columns::decode(blob, count, frames);
  if (!accepted) {
    FUZZ_CHECK(frames.size() == 1 && frames[0] == sentinel, "a refused chunk changed the output");
  } else {
    FUZZ_CHECK(frames.size() == 1 + count && frames[0] == sentinel, "an accepted chunk appended the wrong number of frames");
    frames.erase(frames.begin());
    if (count > 0) {
      const std::vector<std::uint8_t> again = columns::encode(frames);
      std::vector<DataFrame> back;
      FUZZ_CHECK(columns::decode(again, count, back) && back == frames, "encode(decode(blob)) decodes to other frames");
    }
  }

  std::vector<std::uint32_t> sequence(count);
  std::vector<std::int32_t> gyro(count);
  const bool gyro_accepted = columns::decode_gyro(blob, axis, sequence, gyro);
  if (axis > 2) {
    FUZZ_CHECK(!gyro_accepted, "decode_gyro accepted axis 3");
    return 0;
  }
  if (count > 0) {
    std::vector<std::int32_t> shorter(count - 1);
    FUZZ_CHECK(!columns::decode_gyro(blob, axis, sequence, shorter), "decode_gyro accepted spans of different sizes");
  }
  if (accepted) {
    FUZZ_CHECK(gyro_accepted, "decode accepted a chunk that decode_gyro refused");
    for (std::size_t j = 0; j < count; ++j) {
      FUZZ_CHECK(sequence[j] == frames[j].sequence, "decode_gyro's sequence differs from decode's");
      FUZZ_CHECK(gyro[j] == frames[j].gyro[axis], "decode_gyro's gyro counts differ from decode's");
    }
    std::vector<std::int32_t> alone(count);
    FUZZ_CHECK(columns::decode_gyro(blob, axis, {}, alone), "decode accepted a chunk whose counts alone decode_gyro refused");
    FUZZ_CHECK(alone == gyro, "decode_gyro's counts alone differ from its counts with the sequences");
  }
  return 0;
}
