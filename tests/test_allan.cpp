// Allan analysis: NBS14 test vector, allantools agreement, recovery of Q, N, B, K, R from the
// simulator's noise model, EDF/χ² sanity.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>

#include "fogcal/bench/allan_input.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/calib/allan.hpp"
#include "fogcal/calib/allan_psd.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/noise_source.hpp"

using namespace fogcal;

namespace {

std::vector<double> nbs14(int n) {
  std::vector<double> y;
  std::uint64_t v = 1234567890;
  for (int i = 0; i < n; ++i) {
    y.push_back(static_cast<double>(v) / 2147483647.0);
    v = (16807 * v) % 2147483647;
  }
  return y;
}

calib::AllanResult run(const std::vector<double>& x, std::vector<std::int64_t> m, double dt = 1.0,
                       std::int64_t block = 1 << 14) {
  calib::SpanPhaseSource src(x);
  calib::DeviationOptions o;
  o.sample_period = dt;
  o.block = block;
  return calib::allan_deviation(src, m, o);
}

}  // namespace

TEST(Allan, Nbs14OverlappingAndModified) {
  const auto x = calib::phase_from_rate(nbs14(1000), 1.0);
  const auto r = run(x, {1, 10, 100});
  ASSERT_EQ(r.points.size(), 3u);
  EXPECT_NEAR(r.points[0].adev, 0.2922319, 5e-8);
  EXPECT_NEAR(r.points[1].adev, 0.09159953, 5e-9);
  EXPECT_NEAR(r.points[2].adev, 0.03241343, 5e-9);
  // Modified Allan deviation of the same set (NIST SP 1065, Table 31).
  EXPECT_NEAR(r.points[0].mdev, 0.2922319, 5e-8);
  EXPECT_NEAR(r.points[1].mdev, 0.06172376, 5e-9);
  EXPECT_NEAR(r.points[2].mdev, 0.02170921, 5e-9);
}

TEST(Allan, BlockSizeAndMemoryLayoutDoNotChangeTheResult) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  std::vector<double> y(5000);
  for (double& v : y) v = g(rng);
  const auto x = calib::phase_from_rate(y, 0.5);
  const auto m = calib::averaging_factors(5000, calib::TauSpacing::all);
  const auto a = run(x, m, 0.5, 1 << 14), b = run(x, m, 0.5, 64);
  // A source without data(): read() into buffers.
  struct Copying final : calib::PhaseSource {
    const std::vector<double>& v;
    explicit Copying(const std::vector<double>& w) : v(w) {}
    std::int64_t size() const override { return static_cast<std::int64_t>(v.size()); }
    void read(std::int64_t first, std::span<double> out) const override {
      std::copy_n(v.begin() + first, out.size(), out.begin());
    }
  } copying(x);
  calib::DeviationOptions o;
  o.sample_period = 0.5;
  o.block = 100;
  const auto c = calib::allan_deviation(copying, m, o);
  ASSERT_EQ(a.points.size(), 1250u);
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    EXPECT_NEAR(a.points[i].adev, b.points[i].adev, 1e-12 * a.points[i].adev);
    EXPECT_NEAR(a.points[i].adev, c.points[i].adev, 1e-12 * a.points[i].adev);
    EXPECT_NEAR(a.points[i].mdev, c.points[i].mdev, 1e-9 * a.points[i].mdev);
  }
}

TEST(Allan, CountsAreExactAndTrendFree) {
  // A large constant count plus ±1 toggling: the phase is exact, the trend does not leak in.
  std::vector<std::int64_t> counts(4096);
  for (std::size_t i = 0; i < counts.size(); ++i) counts[i] = 1'000'000'000 + ((i % 2) ? 1 : -1);
  const auto x = calib::phase_from_counts(counts);
  const auto r = run(x, {1, 2, 4});
  // x alternates 0, −1, 0, −1, … so d_i at m = 1 is ±2 and at even m is 0.
  EXPECT_DOUBLE_EQ(r.points[0].avar, 4.0 / 2.0);
  EXPECT_EQ(r.points[1].avar, 0.0);
  EXPECT_EQ(r.points[2].avar, 0.0);
}

TEST(Allan, TauSpacings) {
  EXPECT_EQ(calib::averaging_factors(1000, calib::TauSpacing::octave),
            (std::vector<std::int64_t>{1, 2, 4, 8, 16, 32, 64, 128}));
  EXPECT_EQ(calib::averaging_factors(1000, calib::TauSpacing::decade),
            (std::vector<std::int64_t>{1, 2, 4, 10, 20, 40, 100, 200}));
  EXPECT_EQ(calib::averaging_factors(20, calib::TauSpacing::all).size(), 5u);
  EXPECT_THROW(calib::parse_tau_spacing("weekly"), std::invalid_argument);
}

TEST(Allan, Chi2QuantilesAndEdf) {
  // Tabulated χ² quantiles.
  EXPECT_NEAR(calib::chi2_quantile(0.975, 1.0), 5.023886, 1e-5);
  EXPECT_NEAR(calib::chi2_quantile(0.025, 10.0), 3.246973, 1e-5);
  EXPECT_NEAR(calib::chi2_quantile(0.5, 100.0), 99.33412, 1e-4);
  // SP 1065 white FM: N = 1025 phase points, m = 1 → edf = (3·1024/2 − 2·1023/1025)·4/9.
  EXPECT_NEAR(calib::edf_overlapping(calib::PowerLaw::white_fm, 1025, 1), (1536.0 - 2046.0 / 1025.0) * 4.0 / 9.0, 1e-9);
}

// ---- allantools ----

namespace {
std::string python() { return std::string(FOGCAL_SOURCE_DIR) + "/.venv/bin/python"; }

std::vector<double> allantools(const std::string& data_file, const std::string& function, const std::string& type,
                               const std::vector<double>& taus, double rate) {
  std::ostringstream script;
  script << "import numpy as np, allantools\n"
         << "d = np.loadtxt('" << data_file << "')\n"
         << "t, dev, e, n = allantools." << function << "(d, rate=" << rate << ", data_type='" << type
         << "', taus=np.array([";
  for (double t : taus) script << t << ",";
  script << "]))\nprint(' '.join(repr(float(v)) for v in dev))\n";
  const auto script_path = std::filesystem::path(testing::TempDir()) / "fogcal_allantools.py";
  std::ofstream(script_path) << script.str();
  const std::string cmd = python() + " " + script_path.string();
  FILE* p = popen(cmd.c_str(), "r");
  std::vector<double> out;
  if (!p) return out;
  double v;
  while (std::fscanf(p, "%lf", &v) == 1) out.push_back(v);
  pclose(p);
  return out;
}
}  // namespace

TEST(Allan, AgreesWithAllantools) {
  if (!std::filesystem::exists(python()))
    GTEST_SKIP() << "no allantools venv at " << python() << ": run scripts/setup to create it";
  // White FM plus a random walk plus an offset: rate data, 20000 samples at 10 Hz.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g;
  std::vector<double> y(20000);
  double walk = 0.0;
  for (double& v : y) {
    walk += 0.01 * g(rng);
    v = 3.0 + g(rng) + walk;
  }
  const auto file = std::filesystem::path(testing::TempDir()) / "fogcal_allan_freq.txt";
  {
    std::ofstream f(file);
    f.precision(17);
    for (double v : y) f << v << "\n";
  }
  const double dt = 0.1;
  const auto m = calib::averaging_factors(20000, calib::TauSpacing::octave);
  const auto r = run(calib::phase_from_rate(y, dt), m, dt);
  std::vector<double> taus;
  for (const auto& p : r.points) taus.push_back(p.tau);
  const auto oadev = allantools(file.string(), "oadev", "freq", taus, 1.0 / dt);
  const auto mdev = allantools(file.string(), "mdev", "freq", taus, 1.0 / dt);
  ASSERT_EQ(oadev.size(), taus.size()) << "allantools produced no output";
  ASSERT_EQ(mdev.size(), taus.size());
  for (std::size_t i = 0; i < taus.size(); ++i) {
    EXPECT_NEAR(r.points[i].adev, oadev[i], 1e-9 * oadev[i]) << "tau " << taus[i];
    EXPECT_NEAR(r.points[i].mdev, mdev[i], 1e-9 * mdev[i]) << "tau " << taus[i];
  }

  // Integer counts as phase (allantools' default data type).
  std::vector<std::int64_t> counts(8192);
  for (auto& c : counts) c = 100 + static_cast<std::int64_t>(std::lround(5.0 * g(rng)));
  const auto x = calib::phase_from_counts(counts);
  const auto pfile = std::filesystem::path(testing::TempDir()) / "fogcal_allan_phase.txt";
  {
    std::ofstream f(pfile);
    std::int64_t acc = 0;
    f << 0 << "\n";
    for (auto c : counts) f << (acc += c) << "\n";  // the raw cumulative sum, trend and all
  }
  const auto mc = calib::averaging_factors(8192, calib::TauSpacing::octave);
  const auto rc = run(x, mc, 1.0);
  std::vector<double> tc;
  for (const auto& p : rc.points) tc.push_back(p.tau);
  const auto pa = allantools(pfile.string(), "oadev", "phase", tc, 1.0);
  ASSERT_EQ(pa.size(), tc.size());
  for (std::size_t i = 0; i < tc.size(); ++i) EXPECT_NEAR(rc.points[i].adev, pa[i], 1e-9 * pa[i]) << "tau " << tc[i];
}

// ---- Recovery of Q, N, B, K, R from the simulator's noise model ----
//
// Record: 2^22 samples at 10 Hz (4.2e5 s), octave τ from 0.1 s to 1.05e5 s (m ≤ N/4). The terms are
// chosen so that each one dominates σ²(τ) over about a decade: Q/N cross at τ = 3Q²/N² = 1 s,
// N/B at N²/((2ln2/π)B²) ≈ 300 s, B/K at 3(2ln2/π)B²/K² ≈ 3000 s, K/R at 2K²/(3R²) ≈ 1.5e4 s.
// The bound: the fit reports each term's 1σ from the covariance (AᵀWA)⁻¹ of the weighted NNLS,
// with var(σ̂²) = 2σ⁴/edf from the model's own EDF (SP 1065 formulas for the noise type of each
// term, mixed by share) and the Birge ratio; for an unbiased estimator with that variance,
// |estimate − truth| ≤ 3σ holds with 99.7 % probability per term. The seed is fixed.
namespace {
model::GyroNoise recovery_truth() {
  model::GyroNoise n;
  n.angle_random_walk = 1e-5;
  n.quantization = n.angle_random_walk / std::sqrt(3.0);
  const double c = 2.0 * std::numbers::ln2 / std::numbers::pi;
  n.bias_instability = std::sqrt(n.angle_random_walk * n.angle_random_walk / (300.0 * c));
  n.rate_random_walk = std::sqrt(3.0 * c * n.bias_instability * n.bias_instability / 3000.0);
  n.rate_ramp = std::sqrt(2.0 * n.rate_random_walk * n.rate_random_walk / (3.0 * 1.5e4));
  return n;
}

std::vector<double> simulate_phase(const model::GyroNoise& n, double dt, std::size_t samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  sim::GyroNoiseSource source(n, dt, rng);
  std::vector<double> x(samples + 1, 0.0);
  for (std::size_t i = 0; i < samples; ++i) x[i + 1] = x[i] + source.next(rng);
  return x;
}
}  // namespace

TEST(Allan, RecoversSimulatedTermsWithinReportedUncertainty) {
  const model::GyroNoise truth = recovery_truth();
  const double dt = 0.1;
  const std::size_t samples = std::size_t{1} << 22;
  const char* seed_env = std::getenv("FOGCAL_RECOVERY_SEED");
  const std::uint64_t seed = seed_env ? std::strtoull(seed_env, nullptr, 10) : 20240601;
  const auto x = simulate_phase(truth, dt, samples, seed);
  auto r = run(x, calib::averaging_factors(static_cast<std::int64_t>(samples), calib::TauSpacing::octave), dt);
  const calib::NoiseFit fit = calib::fit_noise_terms(r);
  const double want[5] = {truth.quantization, truth.angle_random_walk, truth.bias_instability,
                          truth.rate_random_walk, truth.rate_ramp};
  ASSERT_EQ(fit.terms.size(), 5u);
  for (int k = 0; k < 5; ++k) {
    const calib::Term& t = fit.terms[static_cast<std::size_t>(k)];
    std::printf("%s truth %.4e estimate %.4e sigma %.4e z %+.2f (%.4g ± %.2g %s)\n", t.name.c_str(), want[k],
                t.value, t.sigma, (t.value - want[k]) / t.sigma, t.paper_value, t.paper_sigma, t.paper_unit.c_str());
    EXPECT_LE(std::abs(t.value - want[k]), 3.0 * t.sigma) << t.name;
    EXPECT_LT(t.sigma, 0.5 * want[k]) << t.name << ": the record must identify the term, not just bound it";
  }
  std::printf("chi2 %.2f dof %d iterations %d\n", fit.chi2, fit.dof, fit.iterations);
  // Every confidence interval brackets its point.
  for (const auto& p : r.points) {
    EXPECT_LT(p.adev_lo, p.adev);
    EXPECT_GT(p.adev_hi, p.adev);
  }
}

TEST(AllanInput, ReadsChannelsAndNamesTheBadLine) {
  const auto dir = std::filesystem::path(testing::TempDir());
  const auto good = (dir / "fogcal_allan_in.csv").string();
  std::ofstream(good) << "# bench record\nt,gx,gy\n0,1.5,10\n0.1,2.5,11\n0.2,3.5,12\n0.3,4.5,13\n0.4,5.5,14\n"
                         "0.5,6.5,15\n0.6,7.5,16\n0.7,8.5,17\n";
  bench::AllanInputOptions o;
  o.channel = "gy";
  o.kind = bench::AllanInputKind::counts;
  o.memory_values = 1;  // force the spill to the temporary file
  const auto in = bench::load_allan_input(good, o);
  EXPECT_EQ(in.samples, 8);
  EXPECT_TRUE(in.phase->spilled());
  std::vector<double> x(9);
  in.phase->read(0, x);
  EXPECT_EQ(x[8], (10 + 11 + 12 + 13 + 14 + 15 + 16 + 17) - 8 * 14);  // exact sum less the trend 14·i
  const auto bad = (dir / "fogcal_allan_bad.csv").string();
  std::ofstream(bad) << "gx\n1\n2\n2.5\n";
  try {
    bench::AllanInputOptions c;
    c.kind = bench::AllanInputKind::counts;
    bench::load_allan_input(bad, c);
    FAIL() << "no error";
  } catch (const bench::InputError& e) {
    EXPECT_EQ(std::string(e.what()), bad + ":4: expected an integer count, got '2.5'");
  }
}
