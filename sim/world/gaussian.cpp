#include "fogcal/sim/gaussian.hpp"

#include <cmath>
#include <numbers>

namespace fogcal::sim {

namespace {

std::uint64_t splitmix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double density(double x) { return std::exp(-0.5 * x * x); }

// Area of each layer when the tail starts at r: the base strip r·f(r) plus the tail ∫_r^∞ f.
double layer_area(double r) { return r * density(r) + std::sqrt(std::numbers::pi / 2.0) * std::erfc(r / std::numbers::sqrt2); }

// Fill x[1..255], f[1..255] from r by the layer recurrence f(x[i+1]) = f(x[i]) + v / x[i] and
// return how far the top layer's area x[255]·(1 − f(x[255])) exceeds v (negative if the
// recurrence reached the top of the curve before 255 layers: r too small).
double close_layers(double r, ZigguratTables& t) {
  const int n = ZigguratTables::kLayers;
  t.r = r;
  t.v = layer_area(r);
  t.x[1] = r;
  t.f[1] = density(r);
  for (int i = 1; i < n - 1; ++i) {
    const double fi = t.f[i] + t.v / t.x[i];
    if (fi >= 1.0) return -1.0;
    t.f[i + 1] = fi;
    t.x[i + 1] = std::sqrt(-2.0 * std::log(fi));
  }
  return t.x[n - 1] * (1.0 - t.f[n - 1]) - t.v;
}

ZigguratTables build_tables() {
  ZigguratTables t;
  // Bisection for the r at which the 256 layers have equal area exactly (to double precision):
  // a larger r gives thinner layers and too large a top layer. r ≈ 3.6541528853610088.
  double lo = 3.0, hi = 4.0;
  for (int k = 0; k < 200 && hi - lo > 0.0; ++k) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    (close_layers(mid, t) > 0.0 ? hi : lo) = mid;
  }
  close_layers(hi, t);  // the side whose top layer is not short of v
  const int n = ZigguratTables::kLayers;
  t.x[0] = t.v / t.f[1];  // base layer: rectangle [0, r] × [0, f(r)] plus the tail, area v
  t.f[0] = 0.0;
  t.x[n] = 0.0;
  t.f[n] = 1.0;
  for (int i = 0; i < n; ++i) t.w[i] = t.x[i] * 0x1.0p-52;
  return t;
}

}  // namespace

void Xoshiro256pp::seed(std::uint64_t seed) {
  for (std::uint64_t& s : s_) s = splitmix64(seed);
}

const ZigguratTables& ZigguratTables::get() {
  static const ZigguratTables tables = build_tables();
  return tables;
}

double Rng::slow_path(int layer, double x) {
  if (layer == 0) {  // the tail beyond r (Marsaglia 1964): exact
    const double r = zig_->r;
    for (;;) {
      const double e = -std::log1p(-uniform()) / r;  // uniform() < 1: the logs are finite
      const double y = -std::log1p(-uniform());
      if (2.0 * y > e * e) return r + e;
    }
  }
  // Wedge between the inner rectangle and the curve: accept where a uniform height in the
  // layer falls under f(x).
  const double y = zig_->f[layer] + uniform() * (zig_->f[layer + 1] - zig_->f[layer]);
  return y < density(x) ? x : -1.0;
}

}  // namespace fogcal::sim
