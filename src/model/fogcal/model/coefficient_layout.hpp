#pragma once
// The layout of the coefficient vector: the 33 engineering values of a CoefficientSet in one fixed
// order, as named blocks (docs/model.md §Engineering units). engineering_values(), the truth and
// coefficient files and the full fit's parameter vector all follow it; the fit appends its own
// blocks (stand, drift) with next_block(), so that every offset is derived, never typed.

#include <array>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fogcal::model {

/// How a block's elements are indexed and named (axes a, b ∈ {x, y, z}).
enum class BlockShape {
  Single,       // 1 element:  prefix.quantity
  PerAxis,      // 3 elements: prefix.a.quantity
  OffDiagonal,  // 6 elements: prefix.a.quantity_b for a ≠ b, row-major: xy, xz, yx, yz, zx, zy
  Matrix,       // 9 elements: prefix.a.quantity_b, row-major
};

constexpr int element_count(BlockShape shape) {
  switch (shape) {
    case BlockShape::Single: return 1;
    case BlockShape::PerAxis: return 3;
    case BlockShape::OffDiagonal: return 6;
    case BlockShape::Matrix: return 9;
  }
  return 0;
}

/// One named block of a parameter vector: elements [offset, offset + size()) in one unit.
struct ParameterBlock {
  std::string_view prefix;    // "accel", "gyro", "stand"
  std::string_view quantity;  // "bias", "scale_error", "misalign", "g_sens", ...
  std::string_view unit;      // the engineering unit of every element
  BlockShape shape = BlockShape::Single;
  int offset = 0;

  constexpr int size() const { return element_count(shape); }
  constexpr int end() const { return offset + size(); }
  /// Name of element k, 0 ≤ k < size(): e.g. "gyro.y.g_sens_z", "stand.north_offset".
  std::string element_name(int k) const;
};

/// The block that follows `previous` in the same vector.
constexpr ParameterBlock next_block(const ParameterBlock& previous, std::string_view prefix,
                                    std::string_view quantity, std::string_view unit, BlockShape shape) {
  return {prefix, quantity, unit, shape, previous.end()};
}

/// Element names of consecutive blocks, in order.
std::vector<std::string> element_names(std::span<const ParameterBlock> blocks);

/// The coefficient blocks, in engineering_values() order.
namespace coefficient_blocks {
inline constexpr ParameterBlock kAccelBias{"accel", "bias", "ug", BlockShape::PerAxis, 0};
inline constexpr ParameterBlock kAccelScaleError =
    next_block(kAccelBias, "accel", "scale_error", "ppm", BlockShape::PerAxis);
inline constexpr ParameterBlock kAccelMisalignment =
    next_block(kAccelScaleError, "accel", "misalign", "arcsec", BlockShape::OffDiagonal);
inline constexpr ParameterBlock kGyroBias = next_block(kAccelMisalignment, "gyro", "bias", "deg_per_h", BlockShape::PerAxis);
inline constexpr ParameterBlock kGyroGSensitivity =
    next_block(kGyroBias, "gyro", "g_sens", "deg_per_h_per_g", BlockShape::Matrix);
inline constexpr ParameterBlock kGyroScaleError =
    next_block(kGyroGSensitivity, "gyro", "scale_error", "ppm", BlockShape::PerAxis);
inline constexpr ParameterBlock kGyroMisalignment =
    next_block(kGyroScaleError, "gyro", "misalign", "arcsec", BlockShape::OffDiagonal);
inline constexpr std::array kAll{kAccelBias,  kAccelScaleError,  kAccelMisalignment, kGyroBias,
                                 kGyroGSensitivity, kGyroScaleError, kGyroMisalignment};
}  // namespace coefficient_blocks

/// Number of engineering values of a CoefficientSet.
inline constexpr int kCoefficientCount = coefficient_blocks::kGyroMisalignment.end();
static_assert(kCoefficientCount == 33);

}  // namespace fogcal::model
