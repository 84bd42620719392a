#include "fogcal/calib/allan_psd.hpp"

#include <complex>
#include <numbers>
#include <unsupported/Eigen/FFT>

namespace fogcal::calib {

Psd welch_psd(const PhaseSource& phase, double dt, double phase_scale, std::int64_t seg, std::int64_t max_segments) {
  Psd psd;
  const std::int64_t samples = phase.size() - 1;
  if (seg <= 0) {
    seg = 16;
    while (seg * 2 <= std::min<std::int64_t>(samples / 8, 1 << 16)) seg *= 2;
  }
  if (samples < seg || seg < 4) return psd;
  const auto L = static_cast<std::size_t>(seg);
  std::vector<double> window(L), x(L + 1), y(L);
  double wsum2 = 0.0;
  for (std::size_t i = 0; i < L; ++i) {
    window[i] = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * static_cast<double>(i) / static_cast<double>(L));
    wsum2 += window[i] * window[i];
  }
  std::vector<double> acc(L / 2 + 1, 0.0);
  std::vector<std::complex<double>> spectrum;
  Eigen::FFT<double> fft;
  // Segment starts: 50 % overlap, or max_segments spread evenly over a longer record.
  std::vector<std::int64_t> starts;
  for (std::int64_t start = 0; start + seg <= samples; start += seg / 2) starts.push_back(start);
  if (max_segments > 1 && static_cast<std::int64_t>(starts.size()) > max_segments) {
    starts.clear();
    for (std::int64_t k = 0; k < max_segments; ++k) starts.push_back(k * (samples - seg) / (max_segments - 1));
  }
  for (const std::int64_t start : starts) {
    phase.read(start, x);
    double mean = 0.0;
    for (std::size_t i = 0; i < L; ++i) mean += (y[i] = (x[i + 1] - x[i]) * phase_scale / dt);
    mean /= static_cast<double>(L);
    for (std::size_t i = 0; i < L; ++i) y[i] = (y[i] - mean) * window[i];
    fft.fwd(spectrum, y);
    for (std::size_t k = 0; k <= L / 2; ++k) acc[k] += std::norm(spectrum[k]);
    ++psd.segments;
  }
  const double fs = 1.0 / dt;
  for (std::size_t k = 1; k <= L / 2; ++k) {  // DC is meaningless after the mean removal
    const double one_sided = (k == L / 2) ? 1.0 : 2.0;
    psd.frequency.push_back(static_cast<double>(k) * fs / static_cast<double>(L));
    psd.density.push_back(one_sided * acc[k] / (fs * wsum2 * static_cast<double>(psd.segments)));
  }
  psd.segment = seg;
  return psd;
}

}  // namespace fogcal::calib
