#pragma once
// Power spectral density of the rate by Welch averaging (Hann window, 50 % overlap), alongside the
// Allan deviation. docs/allan.md.

#include <cstdint>
#include <vector>

#include "fogcal/calib/allan.hpp"

namespace fogcal::calib {

struct Psd {
  std::vector<double> frequency;  // Hz
  std::vector<double> density;    // one-sided, (rad/s)²/Hz
  std::int64_t segment = 0;       // samples per segment
  std::int64_t segments = 0;      // segments averaged
};

/// Welch PSD of the rate y_i = (x_{i+1} − x_i)/τ0 · phase_scale, each segment's mean removed.
/// segment = 0 chooses the largest power of two ≤ min(samples/8, 2^16). Segments overlap by half;
/// with max_segments > 1, a record longer than that many such segments gives max_segments spread
/// evenly over it (the cost stays that of max_segments FFTs; each bin's relative standard error is
/// then ≈ 1/√max_segments). Memory O(segment).
Psd welch_psd(const PhaseSource& phase, double sample_period, double phase_scale = 1.0, std::int64_t segment = 0,
              std::int64_t max_segments = 0);

}  // namespace fogcal::calib
