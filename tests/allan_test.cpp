// Allan analysis: NBS14 test vector, allantools agreement, recovery of Q, N, B, K, R from the
// simulator's noise model, EDF/χ² sanity.
#include <gtest/gtest.h>

#include <bit>
#include <charconv>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <cstring>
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
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal/sim/noise_source.hpp"
#include "fogcal/sim/world.hpp"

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

// Counts from memory as a CountStream, under the name a run store's record would have.
struct VectorCountStream final : bench::CountStream {
  const std::vector<std::int64_t>& v;
  std::string label;
  std::size_t at = 0;
  VectorCountStream(const std::vector<std::int64_t>& w, std::string name) : v(w), label(std::move(name)) {}
  std::size_t next(std::span<std::int64_t> out) override {
    const std::size_t n = std::min(out.size(), v.size() - at);
    std::copy_n(v.begin() + static_cast<std::ptrdiff_t>(at), n, out.begin());
    at += n;
    return n;
  }
  std::string name() const override { return label; }
};

// A phase source without data(): the kernel reads it through read() into buffers.
struct CopyingSource final : calib::PhaseSource {
  const std::vector<double>& v;
  explicit CopyingSource(const std::vector<double>& w) : v(w) {}
  std::int64_t size() const override { return static_cast<std::int64_t>(v.size()); }
  void read(std::int64_t first, std::span<double> out) const override {
    std::copy_n(v.begin() + first, out.size(), out.begin());
  }
};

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
  const CopyingSource copying(x);  // a source without data(): read() into buffers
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

// P(a, x) where a record's shortest τ puts it: a = edf/2 of 10^4 … 10^8, x within ±6σ of a.
// The series and continued fraction alone needed more terms than their caps there (P(5·10^6,
// 5·10^6) came out 0.17; the upper bound of ADEV at τ0 of a 10^7-sample record, edf 6.7·10^6, was
// 1.3·10^-5 too low: half the width above the estimate it should have). References: mpmath at 40 digits (the series Σ x^n/(a+1)…(a+n), summed to 10^-35), not
// SciPy, whose gammainc errs by up to 2·10^-10 here (1.6·10^-10 at a = 5·10^7, P ≈ 10^-9). The
// bound: the expansion's next term is below 10^-13 for a ≥ 10^4 (allan.cpp), rounding ~10^-15.
TEST(Allan, GammaPAndQuantilesForManyDegreesOfFreedom) {
  struct Case { double a, x, p; };
  // For each a: 6σ below, the mean, 1σ above (x = a + z√a to three decimals).
  const Case cases[] = {
      {20000, 19151.472, 5.8372901020549477e-10}, {20000, 20000, 0.50094031623374932}, {20000, 20141.421, 0.84134614574673688},
      {1e5, 98102.633, 7.834813670706974e-10}, {1e5, 100000, 0.50042052211036518}, {1e5, 100316.228, 0.84134532711042452},
      {7.5e6, 7483568.323, 9.609983880011058e-10}, {7.5e6, 7500000, 0.50004855770806228}, {7.5e6, 7502738.613, 0.84134477021289648},
      {5e7, 49957573.593, 9.7660726465967137e-10}, {5e7, 50000000, 0.50001880631945368}, {5e7, 50007071.068, 0.84134475331248145},
  };
  for (const Case& c : cases) EXPECT_NEAR(calib::gamma_p(c.a, c.x), c.p, 1e-13) << "a = " << c.a << ", x = " << c.x;
  // The quantiles of the ADEV interval at τ0 (ν = 1.5·10^7, 68.3 %) and of a 95 % one (mpmath's
  // findroot on the same P); relative 10^-12 (a P error of 10^-13 moves them far less).
  EXPECT_NEAR(calib::chi2_quantile(0.1585, 1.5e7) / 14994519.25996185231, 1.0, 1e-12);
  EXPECT_NEAR(calib::chi2_quantile(0.8415, 1.5e7) / 15005480.741750244256, 1.0, 1e-12);
  EXPECT_NEAR(calib::chi2_quantile(0.025, 4e4) / 39447.535201214105145, 1.0, 1e-12);
  EXPECT_NEAR(calib::chi2_quantile(0.975, 4e4) / 40556.253396926667829, 1.0, 1e-12);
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
    GTEST_SKIP() << "skipped: no allantools venv at " << python() << ": run scripts/setup to create it";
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
// The bound: the fit reports each term's 1σ from the covariance (AᵀΣ⁻¹A)⁻¹ of the generalized
// NNLS, Σ the covariance of the σ̂² between τ at the fitted terms (calibrated over records in
// ReportedUncertaintiesAreCalibratedOverRecords); for an unbiased estimator with that variance,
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
  sim::Rng rng(seed);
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

// ---- Calibration of the reported uncertainties over many records ----
//
// 32 records of 2^18 samples at 100 Hz (44 min each), fixed seeds, from the simulator's noise
// model (sim::GyroNoiseSource: white angle, white rate, the Gauss-Markov flicker bank, rate random
// walk, ramp). The terms are chosen so that each dominates σ²(τ) over one to ten octaves of the
// record's m = 1 … 65536 (τ = 0.01 … 655 s): Q/N cross at m = 2, N/B at m = 2048, B/K at 8192, K/R
// at 32768. (The simulator's flicker bank starts at 10 sample periods, so its Allan variance
// reaches the IEEE plateau only from m ≈ 256 (0.94 at 128, 0.62 at 16): B must not matter below
// that at the precision reached for Q and N, or the bias shows as a model error, not as a wrong σ.)
//
// The fit is the unconstrained GLS (nonnegative = false) so that no estimate is truncated at zero:
// each fitted square c_k is then (to first order) a linear function of the σ̂²(τ), and if the
// covariance of the σ̂² between τ (AvarCovariance) is right, z = (c_k − c_true)/σ_c with
// σ_c² = [(AᵀΣ⁻¹A)⁻¹]_kk at the true terms has unit variance; Σ z² over M independent records is
// ≈ χ²_M. Bound: RMS(z) in [√(χ²_M(0.0005)/M), √(χ²_M(0.9995)/M)] = [0.61, 1.43] for M = 32, a
// two-sided 0.1 % test per term (the σ̂² at the longest τ are skewed, which widens the true spread
// of Σ z² a little beyond χ²_M). The earlier ×2 inflation gives RMS ≈ 0.5 and fails; dropping the
// off-diagonal covariance (same estimates) gives RMS 0.88, 1.21, 1.53, 1.24, 1.27 and reported/true
// σ_c of 1.27 (N) and 1.33 (B): B's RMS and the ±20 % check below fail.
// The reported σ is the same covariance at the fitted terms (a plug-in): for the well-identified
// terms (mean σ_c/c < 0.25: here Q, N, B) the reported σ of the value must pass the same RMS
// bound and match the true σ_c to ±20 %. (For K and R, identified to 60–90 % by this short
// record, the plug-in is lower on average, 0.88 and 0.70 of the true σ_c here: a record whose K
// or R comes out low also reports a low σ. docs/allan.md says so.)
TEST(Allan, ReportedUncertaintiesAreCalibratedOverRecords) {
  const double dt = 0.01;
  const std::size_t samples = std::size_t{1} << 18;
  const int records = 32;
  const double c = 2.0 * std::numbers::ln2 / std::numbers::pi;
  model::GyroNoise truth;
  truth.angle_random_walk = 2e-5;
  const double n2 = truth.angle_random_walk * truth.angle_random_walk;
  const double cross[4] = {2 * dt, 2048 * dt, 8192 * dt, 32768 * dt};  // s
  truth.quantization = std::sqrt(n2 * cross[0] / 3.0);                     // 3Q²/τ² = N²/τ
  truth.bias_instability = std::sqrt(n2 / (cross[1] * c));                 // N²/τ = cB²
  const double b2c = c * truth.bias_instability * truth.bias_instability;
  truth.rate_random_walk = std::sqrt(3.0 * b2c / cross[2]);                 // cB² = K²τ/3
  truth.rate_ramp = std::sqrt(2.0 * truth.rate_random_walk * truth.rate_random_walk / (3.0 * cross[3]));  // K²τ/3 = R²τ²/2
  const double want[5] = {truth.quantization, truth.angle_random_walk, truth.bias_instability,
                          truth.rate_random_walk, truth.rate_ramp};
  double sum_z2[5] = {}, sum_zv2[5] = {}, sum_rel[5] = {}, sum_ratio[5] = {};
  const auto m = calib::averaging_factors(static_cast<std::int64_t>(samples), calib::TauSpacing::octave);
  for (int rec = 0; rec < records; ++rec) {
    const auto x = simulate_phase(truth, dt, samples, 9000 + static_cast<std::uint64_t>(rec));
    auto r = run(x, m, dt);
    const calib::NoiseFit fit = calib::fit_noise_terms(r, 12, false);
    // The GLS covariance of the squares at the true terms, computed here from AvarCovariance:
    // V = (AᵀΣ⁻¹A)⁻¹, A the IEEE 952 basis at the record's τ.
    const calib::AvarCovariance cov(r);
    const auto S = cov.at(truth);
    const Eigen::Index n = static_cast<Eigen::Index>(r.points.size());
    Eigen::MatrixXd Sigma(n, n), A(n, 5);
    for (Eigen::Index i = 0; i < n; ++i) {
      const double tau = r.points[static_cast<std::size_t>(i)].tau;
      A.row(i) << 3.0 / (tau * tau), 1.0 / tau, c, tau / 3.0, tau * tau / 2.0;
      for (Eigen::Index j = 0; j < n; ++j) Sigma(i, j) = S[static_cast<std::size_t>(i * n + j)];
    }
    const Eigen::VectorXd d = Sigma.diagonal().cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd An = d.asDiagonal() * A;
    const Eigen::MatrixXd V = (An.transpose() * (d.asDiagonal() * Sigma * d.asDiagonal()).ldlt().solve(An)).inverse();
    for (int k = 0; k < 5; ++k) {
      const calib::Term& t = fit.terms[static_cast<std::size_t>(k)];
      const double z = (t.square - want[k] * want[k]) / std::sqrt(V(k, k));
      sum_z2[k] += z * z;
      sum_rel[k] += t.square_sigma / (want[k] * want[k]);
      sum_ratio[k] += t.square_sigma / std::sqrt(V(k, k));
      sum_zv2[k] += std::pow((t.value - want[k]) / t.sigma, 2);
    }
  }
  const double lo = std::sqrt(calib::chi2_quantile(0.0005, records) / records);
  const double hi = std::sqrt(calib::chi2_quantile(0.9995, records) / records);
  const char* names[5] = {"Q", "N", "B", "K", "R"};
  for (int k = 0; k < 5; ++k) {
    const double rms = std::sqrt(sum_z2[k] / records), rms_value = std::sqrt(sum_zv2[k] / records);
    std::printf("%s²: rms z %.3f (bounds %.2f–%.2f), mean σ_c/c %.3f, reported/true σ_c %.3f; %s: rms z %.3f\n",
                names[k], rms, lo, hi, sum_rel[k] / records, sum_ratio[k] / records, names[k], rms_value);
    EXPECT_GE(rms, lo) << names[k] << ": reported uncertainty too large";
    EXPECT_LE(rms, hi) << names[k] << ": reported uncertainty too small";
    if (sum_rel[k] / records < 0.25) {
      EXPECT_GE(rms_value, lo) << names[k];
      EXPECT_LE(rms_value, hi) << names[k];
      EXPECT_NEAR(sum_ratio[k] / records, 1.0, 0.2) << names[k];
    }
  }
}

// The diagonal of AvarCovariance for a single power-law type, as an EDF 2σ⁴/var(σ̂²), against
// Greenhall & Riley's asymptotic form for the overlapping AVAR (their Table 2, d = 2, and case 4
// for white PM): 1/edf = (a0 − a1/r)/r with r = (N − 2m)/m, an independent derivation of the same
// quantity. Valid for J = 3m > 100 and r > 3; their tabulated a0, a1 have 3–4 digits: 1.5 %.
TEST(AvarCovariance, DiagonalMatchesGreenhallRiley) {
  const std::int64_t samples = 1 << 16;
  calib::AllanResult r;
  r.phase_points = samples + 1;
  r.sample_period = 0.5;
  for (std::int64_t m : calib::averaging_factors(samples, calib::TauSpacing::octave)) {
    calib::AllanPoint p;
    p.m = m;
    p.tau = 0.5 * static_cast<double>(m);
    p.terms = r.phase_points - 2 * m;
    r.points.push_back(p);
  }
  const calib::AvarCovariance cov(r, true);
  struct Case { int type; double a0, a1; };
  const Case cases[] = {{0, 35.0 / 18.0, 1.0}, {1, 2.0 / 3.0, 1.0 / 3.0}, {2, 0.852, 0.375}, {3, 1.079, 0.368}};
  for (const Case& k : cases) {
    model::GyroNoise n{};
    (k.type == 0 ? n.quantization : k.type == 1 ? n.angle_random_walk : k.type == 2 ? n.bias_instability
                                                                                      : n.rate_random_walk) = 1.0;
    const auto S = cov.at(n);
    for (std::size_t i = 0; i < r.points.size(); ++i) {
      const auto& p = r.points[i];
      const double rr = static_cast<double>(p.terms) / static_cast<double>(p.m);
      if (3 * p.m <= 100 || rr <= 3.0) continue;
      const double level = model::allan_variance(n, p.tau);
      const double edf = 2.0 * level * level / S[i * r.points.size() + i];
      // White PM (case 4) has M = N − 2m terms in place of r.
      const double inv = k.type == 0 ? (k.a0 - k.a1 / rr) / static_cast<double>(p.terms) : (k.a0 - k.a1 / rr) / rr;
      EXPECT_NEAR(edf * inv, 1.0, 0.015) << "type " << k.type << " m " << p.m;
    }
  }
}

// Greenhall & Riley EDF of the modified AVAR against allantools' implementation (ci.edf_greenhall,
// modified=True), the three branches: J ≤ 100, the Table 1 asymptote, and the long-m sum.
TEST(Allan, ModifiedEdfAgreesWithAllantools) {
  if (!std::filesystem::exists(python())) GTEST_SKIP() << "skipped: no allantools venv at " << python();
  struct Case { calib::PowerLaw type; std::int64_t n, m; };
  const std::vector<Case> cases = {{calib::PowerLaw::white_pm, 1025, 4},    {calib::PowerLaw::white_fm, 1025, 8},
                                   {calib::PowerLaw::flicker_fm, 1025, 16}, {calib::PowerLaw::random_walk_fm, 1025, 2},
                                   {calib::PowerLaw::white_fm, 100001, 64}, {calib::PowerLaw::flicker_fm, 100001, 1024},
                                   {calib::PowerLaw::random_walk_fm, 4097, 1024}, {calib::PowerLaw::white_pm, 100001, 512}};
  std::ostringstream script;
  script << "from allantools import ci\n";
  for (const Case& c : cases)
    script << "print(repr(float(ci.edf_greenhall(alpha=" << static_cast<int>(c.type) << ", d=2, m=" << c.m << ", N=" << c.n
           << ", overlapping=True, modified=True))))\n";
  const auto path = std::filesystem::path(testing::TempDir()) / "fogcal_edf.py";
  std::ofstream(path) << script.str();
  FILE* p = popen((python() + " " + path.string()).c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::vector<double> want;
  double v;
  while (std::fscanf(p, "%lf", &v) == 1) want.push_back(v);
  pclose(p);
  ASSERT_EQ(want.size(), cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i)
    EXPECT_NEAR(calib::edf_modified(cases[i].type, cases[i].n, cases[i].m), want[i], 1e-9 * want[i]) << i;
}

// MDEV intervals bracket their points and are wider than the AVAR ones at the same τ (fewer terms).
TEST(Allan, ModifiedDeviationHasIntervals) {
  model::GyroNoise truth;
  truth.angle_random_walk = 1e-5;
  const auto x = simulate_phase(truth, 0.1, 1 << 14, 5);
  auto r = run(x, calib::averaging_factors(1 << 14, calib::TauSpacing::octave), 0.1);
  calib::fit_noise_terms(r);
  for (const auto& p : r.points) {
    EXPECT_LT(p.mdev_lo, p.mdev) << p.m;
    EXPECT_GT(p.mdev_hi, p.mdev) << p.m;
    EXPECT_GT(p.mdev_edf, 0.0);
    if (p.m > 1) {
      EXPECT_LT(p.mdev_edf, p.edf) << p.m;
    }
  }
}

// A plan's record step on the in-process bench: the frames reach the callback, whole and in
// order, and their gyro counts, streamed through the count hook of allan_input, give the world's
// angle random walk. Default noise (N = 0.005 °/√h on z, B, K, whole counts with the remainder
// carried), 2^15 frames at 10 Hz. Bound: the fit's reported σ, 4σ (the count quantization adds
// white phase noise the fit takes as Q; scale and misalignment errors ≤ 1e-3 change N by less
// than 0.1 %).
TEST(AllanRecordStep, FramesReachTheCallbackAndGiveTheWorldsNoise) {
  sim::WorldOptions wo;
  wo.seed = 17;
  sim::World world(sim::random_world(wo));
  const calib::Plan plan = bench::parse_plan(R"(
[plan]
name = "noise"
dwell_frames = 10
[[position]]
up = "+Z"
headings_deg = [90]
record = { frames = 32768, settle_s = 5, label = "noise-z" }
)",
                                             "noise.toml");
  std::vector<std::int64_t> counts;
  std::uint64_t last_sequence = 0;
  std::size_t calls = 0;
  bool ordered = true;
  const calib::Observations obs = sim::run_plan(world, plan, [&](std::size_t index, const sim::Frame& f, bool summarised) {
    const auto* step = std::get_if<calib::RecordStep>(&plan.steps[index]);
    if (!step || !summarised) return;  // the static point's frames, moving and settling
    EXPECT_EQ(step->label, "noise-z");
    if (calls++ > 0) ordered = ordered && f.sequence == last_sequence + 1;
    last_sequence = f.sequence;
    counts.push_back(static_cast<std::int64_t>(f.gyro_counts.z()));
    EXPECT_EQ(static_cast<double>(counts.back()), f.gyro_counts.z());  // whole counts
  });
  EXPECT_EQ(obs.points.size(), 1u);  // the static point; the record adds no observation
  ASSERT_EQ(counts.size(), 32768u);
  EXPECT_TRUE(ordered);
  EXPECT_NEAR(world.encoder(sim::kAzimuth), 90.0 * units::kDeg, 1e-4);

  VectorCountStream stream(counts, "noise.toml: record 'noise-z' gz");
  bench::AllanInputOptions io;
  io.kind = bench::AllanInputKind::counts;
  io.scale = 1.0 / world.config().probe.coefficients.nominal.gyro[0];  // rad per count
  io.memory_values = 4096;  // through the spill file
  const bench::AllanInput in = bench::allan_input_from_counts(stream, io);
  EXPECT_TRUE(in.phase->spilled());
  calib::DeviationOptions d;
  d.sample_period = world.sample_period();
  d.phase_scale = in.phase_scale;
  auto r = calib::allan_deviation(*in.phase, calib::averaging_factors(in.samples, calib::TauSpacing::octave), d);
  const calib::NoiseFit fit = calib::fit_noise_terms(r);
  const double n_true = world.config().probe.noise.gyro[2].angle_random_walk;
  const calib::Term& N = fit.terms[1];
  std::printf("N %.5g ± %.2g (truth %.5g) °/√h\n", N.paper_value, N.paper_sigma, n_true / units::kDegPerRootHour);
  EXPECT_LE(std::abs(N.value - n_true), 4.0 * N.sigma);
  EXPECT_LT(N.sigma, 0.05 * n_true);

  // A stream too short is a one-line error naming it.
  std::vector<std::int64_t> few(5, 1);
  VectorCountStream short_stream(few, "noise.toml: record 'noise-z' gz");
  try {
    bench::allan_input_from_counts(short_stream, io);
    FAIL();
  } catch (const bench::InputError& e) {
    EXPECT_STREQ(e.what(), "noise.toml: record 'noise-z' gz: only 5 samples; the Allan analysis needs at least 8");
  }
}

// ---- The one-pass kernel against the textbook sums ----

namespace {
// NIST SP 1065 eqs. (11) and (14), summed directly: O(N·m) per τ, in long double.
void direct_sums(const std::vector<double>& x, std::int64_t m, double& avar, double& mvar) {
  const auto N = static_cast<std::int64_t>(x.size());
  long double a = 0.0L;
  for (std::int64_t i = 0; i + 2 * m < N; ++i) {
    const long double d = static_cast<long double>(x[i + 2 * m]) - 2.0L * x[i + m] + x[i];
    a += d * d;
  }
  avar = static_cast<double>(a / (2.0L * m * m * (N - 2 * m)));
  long double s = 0.0L;
  for (std::int64_t j = 0; j + 3 * m <= N; ++j) {
    long double w = 0.0L;
    for (std::int64_t i = j; i < j + m; ++i) w += static_cast<long double>(x[i + 2 * m]) - 2.0L * x[i + m] + x[i];
    s += w * w;
  }
  mvar = N - 3 * m >= 0 ? static_cast<double>(s / (2.0L * m * m * m * m * (N - 3 * m + 1))) : 0.0;
}
}  // namespace

// Every path of the kernel (chained and single ADEV, moving-sum and running-sum MDEV, whole
// blocks and the last partial ones, memory and read(), one and several threads) gives the
// textbook sums. The phase is a random walk with white phase noise and an offset, N = 6001.
TEST(Allan, KernelMatchesDirectSums) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  std::vector<double> x(6001);
  double walk = 1234.5;
  for (double& v : x) v = (walk += g(rng)) + 0.3 * g(rng);
  std::vector<std::int64_t> m = calib::averaging_factors(6000, calib::TauSpacing::octave);
  for (std::int64_t extra : {3, 5, 100, 1499}) m.push_back(extra);
  std::vector<double> want_a, want_m;
  std::sort(m.begin(), m.end());
  for (std::int64_t f : m) {
    double a, mv;
    direct_sums(x, f, a, mv);
    want_a.push_back(a);
    want_m.push_back(mv);
  }
  const CopyingSource copying(x);
  calib::SpanPhaseSource span(x);
  for (const calib::PhaseSource* src : {static_cast<const calib::PhaseSource*>(&span), static_cast<const calib::PhaseSource*>(&copying)})
    for (std::int64_t block : {64, 100, 1024, 1 << 15})
      for (int threads : {1, 3}) {
        calib::DeviationOptions o;
        o.block = block;
        o.threads = threads;
        const auto r = calib::allan_deviation(*src, m, o);
        ASSERT_EQ(r.points.size(), m.size());
        for (std::size_t i = 0; i < m.size(); ++i) {
          EXPECT_NEAR(r.points[i].avar, want_a[i], 1e-11 * want_a[i]) << "m " << m[i] << " block " << block << " threads " << threads;
          EXPECT_NEAR(r.points[i].mvar, want_m[i], 1e-10 * want_m[i]) << "m " << m[i] << " block " << block << " threads " << threads;
        }
      }
}

// The running-sum MDEV over a whole long block (8192 steps: its eight segments shortened to
// 952 steps so that they fall into different cache sets, 576 steps left to the scalar chain)
// gives the textbook sums too. N = 40001, block 8192: m = 8192 and 8200 are far factors.
TEST(Allan, LongBlockRunningSumMatchesDirectSums) {
  std::mt19937_64 rng(6);
  std::normal_distribution<double> g;
  std::vector<double> x(40001);
  double walk = -77.25;
  for (double& v : x) v = (walk += g(rng)) + 0.3 * g(rng);
  const std::vector<std::int64_t> m = {1, 2, 8192, 8200};
  calib::SpanPhaseSource span(x);
  for (int threads : {1, 2}) {
    calib::DeviationOptions o;
    o.block = 8192;
    o.threads = threads;
    const auto r = calib::allan_deviation(span, m, o);
    ASSERT_EQ(r.points.size(), m.size());
    for (std::size_t i = 0; i < m.size(); ++i) {
      double a, mv;
      direct_sums(x, m[i], a, mv);
      EXPECT_NEAR(r.points[i].avar, a, 1e-11 * a) << "m " << m[i] << " threads " << threads;
      EXPECT_NEAR(r.points[i].mvar, mv, 1e-10 * mv) << "m " << m[i] << " threads " << threads;
    }
  }
}

// ---- Text records ----

namespace {
std::string temp_file(const std::string& name, const std::string& text) {
  const auto path = (std::filesystem::path(testing::TempDir()) / name).string();
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

std::vector<double> phase_of(const bench::AllanInput& in) {
  std::vector<double> x(static_cast<std::size_t>(in.phase->size()));
  in.phase->read(0, x);
  return x;
}

std::string input_error(const std::string& path, const bench::AllanInputOptions& o) {
  try {
    bench::load_allan_input(path, o);
  } catch (const bench::InputError& e) {
    return e.what();
  }
  return "no error";
}
}  // namespace

// A record published as one line (blanks or commas between the values) is one series: the same
// phase as the same values one per line.
TEST(AllanInput, OneLineRecordIsOneSeries) {
  std::string column, blanks, commas;
  for (int i = 0; i < 40; ++i) {
    const std::string v = std::to_string(0.25 * (i % 7) - 0.5);
    column += v + "\n";
    blanks += (i ? (i % 3 ? " " : "\t ") : "") + v;
    commas += (i ? ", " : "") + v;
  }
  bench::AllanInputOptions o;
  o.sample_period = 0.1;
  const auto want = phase_of(bench::load_allan_input(temp_file("fogcal_col.txt", column), o));
  for (const std::string& text : {blanks + "\n", commas + ",\r\n# trailing comment\n\n", "# header comment\n" + commas}) {
    const auto in = bench::load_allan_input(temp_file("fogcal_row.txt", text), o);
    EXPECT_EQ(in.samples, 40);
    EXPECT_EQ(in.column, text.front() == '#' ? "line 2" : "line 1");
    EXPECT_EQ(phase_of(in), want);
  }
  // Counts on one line, across the parser's buffer: 300000 values, ≈ 2 MB.
  std::string counts;
  for (int i = 0; i < 300000; ++i) counts += std::to_string(100 + (i % 11) - 5) + (i % 2 ? "," : ", ");
  bench::AllanInputOptions c;
  c.kind = bench::AllanInputKind::counts;
  const auto in = bench::load_allan_input(temp_file("fogcal_row_counts.txt", counts), c);
  EXPECT_EQ(in.samples, 300000);
  const auto x = phase_of(in);
  std::int64_t acc = 0;  // the exact phase less the trend 100 (the first 65536 counts' mean)
  bool exact = true;
  for (int i = 0; i < 300000; ++i) {
    acc += (i % 11) - 5;
    exact = exact && x[static_cast<std::size_t>(i) + 1] == static_cast<double>(acc);
  }
  EXPECT_TRUE(exact);

  const std::string two = temp_file("fogcal_row2.txt", blanks + "\n1 2 3\n");
  EXPECT_EQ(input_error(two, o), two + ":2: a second line of values after line 1's 40 (a record on one line; a table needs "
                                       "a header line naming its columns)");
  const std::string empty = temp_file("fogcal_row3.txt", "1, 2,, 3\n");
  EXPECT_EQ(input_error(empty, o), empty + ":1: value 3: empty");
  const std::string word = temp_file("fogcal_row4.txt", "1 2 x3 4\n");
  EXPECT_EQ(input_error(word, o), word + ":1: value 3: expected a number, got 'x3'");
}

// The record reader's numbers (bench::read_decimal_in_line, the line parse's, with its fast path
// for common decimals, which reads eight digits at a time and checks the end only where it loads
// eight bytes) are std::from_chars's, bit for bit and to the same end:
// formats at and past the fast path's edges (8, 15–21 digits, 2^53 ± 1, exponents ±22 and beyond,
// subnormals, -0, 'E', "1.", "1e", ".5") and 12 000 random values in seven printf formats; in a
// line, each followed by every way a field may end ('\n', "\r\n", tab, blank, ',', ';').
TEST(AllanInput, DecimalsReadAsFromChars) {
  std::mt19937_64 rng(21);
  std::uniform_int_distribution<int> exponent(-40, 40);
  std::vector<std::string> v = {"9007199254740992", "9007199254740993", "-9007199254740993e-3", "1e22", "1e23", "1e-22",
                                "1.5e-23", "123456789012345678", "1234567890123456789", "12345678901234567890",
                                "-0.0", "2.5", "1E5", "1e+05", "00012.5", "4.9e-324", "2.2250738585072014e-308",
                                "1.7976931348623157e308", "0.1", "0.30000000000000004", "1.", "7e0", "-1.25E-02",
                                "1e", "1e+", "2.5e-x", ".5", "-.5", "8e-1000", "3.0000000000000000001",
                                "-0", "0", "-0e5", "12345678", "87654321.5", "0.12345678", "1234567.8", "123456789.123456789",
                                "1234567890.123456789", "9999999999999999999", "18446744073709551616", "0.000000000000000000001",
                                "00000000000000000001", "1.234567890e-05", "-9.876543210e+22", "9.876543210e-23", "1e0000000022",
                                "1e-0022", "5e-324", "1e-400", "1e400", "+1", "--1", "-", "e5", "1.2.3", "12345678e", "1234567812345678e-22",
                                "5", "-5", "5e3", "-5e-3", "5.e3", "1e-05", "1e5x", "1.5e+22", "1.5e-23", "9.9e-2", "1e-7e", "12e12"};
  char b[64];
  for (int i = 0; i < 12000; ++i) {
    const double x = std::ldexp(static_cast<double>(rng() >> 11), exponent(rng) - 53) * (rng() % 2 ? 1.0 : -1.0);
    const char* formats[] = {"%.9e", "%.17g", "%.3f", "%g", "%.15e", "%.20e", "%.6E"};
    std::snprintf(b, sizeof b, formats[i % 7], x);
    v.push_back(b);
  }
  int differ = 0, read_in_line = 0;
  for (const std::string& t : v) {
    double want = 0.0;
    for (const std::string after : {"\n", "\r\n", "\t\n", " \n", ",\n", ";1\n", "\n1234567812345678\n"}) {
      const std::string line = t + after;  // as the line parse sees it: the field, then its line's end
      const char* le = line.data() + line.size();
      double in_line = 0.0;
      const auto [lend, lec] = std::from_chars(line.data(), le, want);
      const char* r = bench::read_decimal_in_line(line.data(), le, in_line);
      ASSERT_EQ(r, lec == std::errc() ? lend : nullptr) << t << " then " << after.size() << " bytes";
      if (!r) continue;
      ++read_in_line;
      differ += std::bit_cast<std::uint64_t>(in_line) != std::bit_cast<std::uint64_t>(want);
      EXPECT_EQ(std::bit_cast<std::uint64_t>(in_line), std::bit_cast<std::uint64_t>(want)) << t;
    }
  }
  EXPECT_EQ(differ, 0);
  EXPECT_GT(read_in_line, 7 * 12000);  // the random values, in every way a line goes on
}

// The line parse reads each line's value as std::from_chars does, whatever surrounds it: a file of
// values written plainly and the same values with a leading '+', blanks and tabs around them, CRLF
// line ends, comment and empty lines between them and a last line without '\n' give the same phase,
// bit for bit (both files are one block, so the phase depends on the values alone); and the values
// are the ones from_chars reads: the phase's first differences are τ0·(y − ȳ0) to rounding.
TEST(AllanInput, DecoratedLinesReadTheSameValues) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  std::string plain, decorated;
  std::vector<double> y;
  char b[64];
  for (int i = 0; i < 20000; ++i) {
    const double x = i % 97 == 0 ? -0.0 : i % 89 == 0 ? 1e-30 * g(rng) : 2e-5 + 1e-4 * g(rng);
    const char* formats[] = {"%.9e", "%.17g", "%.3e", "%.20e", "%.12f"};
    std::snprintf(b, sizeof b, formats[i % 5], x);
    double parsed = 0.0;
    std::from_chars(b, b + std::strlen(b), parsed);
    y.push_back(parsed);
    plain.append(b).push_back('\n');
    if (i % 4 == 0) decorated += " \t";
    if (b[0] != '-' && i % 3 == 0) decorated += '+';
    decorated += b;
    if (i % 5 == 0) decorated += "\t ";
    decorated += i % 2 ? "\r\n" : "\n";
    if (i % 1000 == 7) decorated += i % 2000 == 7 ? "# comment 1.5\n" : "  \r\n";
  }
  decorated.pop_back();  // the last line without its '\n'
  if (decorated.back() == '\r') decorated.pop_back();
  ASSERT_LT(decorated.size(), std::size_t{1} << 20);
  bench::AllanInputOptions o;
  o.sample_period = 0.01;
  const auto want = phase_of(bench::load_allan_input(temp_file("fogcal_plain.txt", plain), o));
  const auto got = phase_of(bench::load_allan_input(temp_file("fogcal_decorated.txt", decorated), o));
  ASSERT_EQ(want.size(), y.size() + 1);
  EXPECT_EQ(got, want);
  double mean = 0.0;
  for (double v : y) mean += v;
  mean /= static_cast<double>(y.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < y.size(); ++i)
    worst = std::max(worst, std::abs((want[i + 1] - want[i]) / o.sample_period - (y[i] - mean)));
  EXPECT_LT(worst, 1e-15);  // the phase's rounding (≈ 1e-17); a misread last digit of %.9e moves y by ≥ 1e-14
}

// A file whose first line has printf's %.Pe shape is read through that shape's fast path (on x86-64
// with SSE4.1; elsewhere the general one): for every P of the fast path (1 … 9) and two beyond it,
// a file of %.Pe lines among which are lines without the shape (a '+', CRLF, 'E', a three-digit
// exponent, blanks, comments, |k| > 22) gives the same phase, bit for bit, as the same lines each
// after a blank, which only the general parse reads (one block each: the phase depends on the
// values alone), and a bad line is named alike. Then a file of 3 MB on one and on three threads,
// its first bad line named whichever thread meets it; and a file that has the shape only at its
// start, read by the general parse after the 16th line without it.
TEST(AllanInput, FixedPrecisionLinesReadAsTheGeneralParse) {
  std::mt19937_64 rng(31);
  std::normal_distribution<double> g;
  std::uniform_int_distribution<int> decade(-30, 30);
  bench::AllanInputOptions o;
  o.sample_period = 0.01;
  char b[64];
  for (int P = 1; P <= 11; ++P) {
    SCOPED_TRACE(P);
    std::string shaped, general;
    for (int i = 0; i < 20000; ++i) {
      const double x = i % 101 == 0 ? -0.0 : i % 211 == 0 ? 0.0 : g(rng) * std::pow(10.0, decade(rng));
      std::snprintf(b, sizeof b, "%.*e", P, x);
      std::string field = b, end = "\n";
      if (i % 97 == 3) field = (field[0] == '-' ? "" : "+") + field;
      if (i % 89 == 5) end = "\r\n";
      if (i % 83 == 7) field[field.find('e')] = 'E';
      if (i % 79 == 9) std::snprintf(b, sizeof b, "%.*e", P, 1e-150 * g(rng)), field = b;
      if (i % 73 == 11) end = " \t\n";
      shaped += field + end;
      general += " " + field + end;
      if (i % 1009 == 13) shaped += "# comment\n", general += "# comment\n";
      if (i % 1013 == 17) shaped += "\n", general += "\n";
    }
    ASSERT_LT(shaped.size(), std::size_t{1} << 20);
    const auto want = phase_of(bench::load_allan_input(temp_file("fogcal_general.txt", general), o));
    EXPECT_EQ(phase_of(bench::load_allan_input(temp_file("fogcal_shaped.txt", shaped), o)), want);
    ASSERT_EQ(want.size(), 20001u);
    auto insert_before_line = [](std::string& text, std::int64_t line, const std::string& what) {
      std::size_t at = 0;
      for (std::int64_t l = 1; l < line; ++l) at = text.find('\n', at) + 1;
      text.insert(at, what);
    };
    for (const std::string bad : {"1.5e-0x", "1.500000000e-05x", "2.5e-05 3", "nan", "1.0e-05.5"}) {
      std::string s = shaped, t = general;
      const std::int64_t line_no = 10001;
      insert_before_line(s, line_no, bad + "\n");
      insert_before_line(t, line_no, " " + bad + "\n");
      const std::string ps = temp_file("fogcal_shaped_bad.txt", s), pt = temp_file("fogcal_general_bad.txt", t);
      const std::string es = input_error(ps, o), et = input_error(pt, o), at = ":" + std::to_string(line_no) + ": ";
      ASSERT_EQ(et.substr(0, pt.size() + at.size()), pt + at) << et;
      EXPECT_EQ(es, ps + at + et.substr(pt.size() + at.size())) << bad;
    }
  }
  // Three blocks and more, on one and three threads.
  std::string text;
  for (int i = 0; i < 200000; ++i) {
    std::snprintf(b, sizeof b, "%.9e\n", 2e-5 + 1e-4 * g(rng));
    text += b;
  }
  const std::string path = temp_file("fogcal_shaped_long.txt", text);
  o.threads = 1;
  const auto one = phase_of(bench::load_allan_input(path, o));
  ASSERT_EQ(one.size(), 200001u);
  o.threads = 3;
  EXPECT_EQ(phase_of(bench::load_allan_input(path, o)), one);
  std::string bad = text;
  const std::size_t at = bad.find('\n', 2'500'000) + 1, late = bad.find('\n', 2'900'000) + 1;
  bad.replace(late + 4, 1, "x");
  bad.replace(at + 4, 1, "y");
  const std::int64_t line_no = std::count(bad.begin(), bad.begin() + static_cast<std::ptrdiff_t>(at), '\n') + 1;
  for (int threads : {1, 2, 3}) {
    o.threads = threads;
    const std::string bad_path = temp_file("fogcal_shaped_long_bad.txt", bad);
    const std::string e = input_error(bad_path, o);
    EXPECT_EQ(e.substr(0, e.find(": expected")), bad_path + ":" + std::to_string(line_no)) << threads << ": " << e;
  }
  // The shape at the start only: after 16 lines without it, the general parse.
  std::string mixed, plain;
  for (int i = 0; i < 5000; ++i) {
    const double x = 2e-5 + 1e-4 * g(rng);
    std::snprintf(b, sizeof b, i < 3 ? "%.9e\n" : "%.17g\n", x);
    mixed += b;
    plain += " ";
    plain += b;
  }
  o.threads = 1;
  EXPECT_EQ(phase_of(bench::load_allan_input(temp_file("fogcal_shaped_then_not.txt", mixed), o)),
            phase_of(bench::load_allan_input(temp_file("fogcal_plain_blank.txt", plain), o)));
}

// Counts are read as std::from_chars reads them: 1 to 15 digits of random sizes (the line parse's
// fast path), leading zeros, '+', blanks and CRLF around them give the same phase, bit for bit, and
// its steps are the counts themselves less one constant (the trend), exactly; 16 digits and more,
// and what is not an integer, are named as before.
TEST(AllanInput, CountsReadAsFromChars) {
  std::mt19937_64 rng(41);
  std::uniform_int_distribution<int> size(0, 14);
  std::vector<std::int64_t> c;
  std::string plain, decorated;
  char b[64];
  for (int i = 0; i < 30000; ++i) {
    std::int64_t v = static_cast<std::int64_t>(rng() % static_cast<std::uint64_t>(std::pow(10.0, size(rng) + 1)));
    if (i % 2) v = -c.back();  // the phase stays small: each count undone by the next
    else if (rng() % 2) v = -v;
    c.push_back(v);
    std::snprintf(b, sizeof b, "%lld", static_cast<long long>(v));
    plain.append(b).push_back('\n');
    std::string field = b;
    if (i % 7 == 1) field.insert(field[0] == '-' ? 1 : 0, "000");
    if (i % 11 == 2 && v >= 0) field = "+" + field;
    if (i % 13 == 3) field = " \t" + field + " ";
    decorated += field + (i % 17 == 4 ? "\r\n" : "\n");
  }
  ASSERT_LT(decorated.size(), std::size_t{1} << 20);  // one block: the phase depends on the counts alone
  bench::AllanInputOptions o;
  o.kind = bench::AllanInputKind::counts;
  const auto x = phase_of(bench::load_allan_input(temp_file("fogcal_counts_plain.txt", plain), o));
  EXPECT_EQ(phase_of(bench::load_allan_input(temp_file("fogcal_counts_decorated.txt", decorated), o)), x);
  ASSERT_EQ(x.size(), c.size() + 1);
  std::size_t wrong = 0;
  for (std::size_t i = 0; i < c.size(); ++i)
    wrong += static_cast<std::int64_t>(x[i + 1] - x[i]) - static_cast<std::int64_t>(x[1] - x[0]) != c[i] - c[0];
  EXPECT_EQ(wrong, 0u);
  const std::pair<std::string, std::string> bad[] = {
      {"1.5", "expected an integer count, got '1.5'"},
      {"12a", "expected an integer count, got '12a'"},
      {"--5", "expected an integer count, got '--5'"},
      {"+-5", "expected an integer count, got '+-5'"},
      {"-", "expected an integer count, got '-'"},
      {"99999999999999999999", "expected an integer count, got '99999999999999999999'"},
      {"4503599627370497", "count out of range (|c| > 2^52)"},
      {"-0004503599627370497", "count out of range (|c| > 2^52)"},
      {"12 13", "more than one value on the line (a file without a header has one column)"}};
  for (const auto& [line, what] : bad) {
    const std::string path = temp_file("fogcal_counts_bad.txt", "5\n-5\n" + line + "\n7\n");
    EXPECT_EQ(input_error(path, o), path + ":3: " + what);
  }
  // ±2^52 itself is within range (16 digits: from_chars), "-0" is 0.
  const auto edge = phase_of(bench::load_allan_input(
      temp_file("fogcal_counts_edge.txt", "0\n4503599627370496\n-4503599627370496\n-0\n1\n-1\n00\n-00000000000000\n"), o));
  ASSERT_EQ(edge.size(), 9u);
  const std::int64_t want[] = {0, 4503599627370496, -4503599627370496, 0, 1, -1, 0, 0};
  for (std::size_t i = 0; i < 8; ++i)
    EXPECT_EQ(static_cast<std::int64_t>(edge[i + 1] - edge[i]) - static_cast<std::int64_t>(edge[1] - edge[0]), want[i]) << i;
}

// The rate phase keeps the precision docs/allan.md §Precision promises, against a binary128
// reference, on two records of 600 000 samples (ten blocks, two threads): one whose mean (0.7 rad/s)
// is 7·10^5 times its noise (1e-6 rad/s), and one of the benchmark's white noise (2e-5 + 1e-4·g
// rad/s: exponents spread over decades, so y − μ and every partial sum round). Second differences x_{i+2m} − 2x_{i+m} + x_i, m = 1, 64, 4096,
// are compared with τ0·(Σ y_{i+m..i+2m−1} − Σ y_{i..i+m−1}), which no mean or trend enters.
// * The phase does not grow with the mean: max |x| < 16·M, M the largest |x| of the exact phase of
//   y less its mean (what is left is the trend (ȳ − ȳ0)·τ0·i, ȳ0 the first block's mean, whose
//   error σ/√65536 gives ≈ 3·M here; a phase summed without the mean taken out reaches 4200 rad).
// * Over the record, within 10 ulp of max |x|: each x is x0 + s·(L_i + c·(i+1)), five roundings of
//   at most ½ ulp of max |x| once placed, and four x make a second difference.
// * In the first block (the samples whose lines begin in the file's first MB), where x is τ0·L_i alone (x0 = 0, c = 0), within
//   6 ulp of the largest of the three |x| used: L_i rounded once (½ ulp of it, ≤ 1 ulp of τ0·L_i)
//   and the product once, 1.5 ulp of each x. No rounding is carried from value to value: a prefix
//   sum carried in double would add a random walk of roundings, ≈ ½·√m ulp.
TEST(AllanInput, RatePhaseIsPreciseAgainstAQuadReference) {
  for (const auto& [offset, sigma] : {std::pair{0.7, 1e-6}, std::pair{2e-5, 1e-4}}) {
  SCOPED_TRACE(offset);
  using quad = __float128;
  std::mt19937_64 rng(17);
  std::normal_distribution<double> g;
  const int n = 600000;
  std::string text;
  std::vector<double> y(n);
  char b[64];
  for (int i = 0; i < n; ++i) {
    std::snprintf(b, sizeof b, "%.17g\n", offset + sigma * g(rng));
    text += b;
    std::from_chars(b, b + std::strlen(b), y[static_cast<std::size_t>(i)]);
  }
  std::size_t first_block = 0;  // the samples whose lines begin in the first MB
  for (std::size_t at = 0; at < std::size_t{1} << 20; at = text.find('\n', at) + 1) ++first_block;
  bench::AllanInputOptions o;
  o.sample_period = 0.01;
  o.threads = 2;
  const auto x = phase_of(bench::load_allan_input(temp_file("fogcal_precise.txt", text), o));
  ASSERT_EQ(x.size(), y.size() + 1);
  std::vector<quad> p(y.size() + 1, 0);  // the prefix sums of y, to 2^-113 relative
  for (std::size_t i = 0; i < y.size(); ++i) p[i + 1] = p[i] + y[i];
  const quad mean = p.back() / n;
  double exact = 0.0, largest = 0.0;  // M, max |x|
  for (std::size_t i = 0; i <= y.size(); ++i) {
    exact = std::max(exact, std::abs(static_cast<double>((p[i] - mean * static_cast<quad>(i)) * o.sample_period)));
    largest = std::max(largest, std::abs(x[i]));
  }
  EXPECT_LT(largest, 16 * exact) << largest << " against M = " << exact;
  auto ulp = [](double v) { return std::nextafter(v, 2 * v + 1) - v; };
  for (std::size_t m : {1, 64, 4096}) {
    double worst = 0.0, worst_first = 0.0;  // in ulp of max |x|; in the first block, of the local |x|
    for (std::size_t i = 0; i + 2 * m < x.size(); ++i) {
      const quad got = static_cast<quad>(x[i + 2 * m]) - 2 * static_cast<quad>(x[i + m]) + static_cast<quad>(x[i]);
      const quad want = (p[i + 2 * m] - 2 * p[i + m] + p[i]) * static_cast<quad>(o.sample_period);
      const double error = std::abs(static_cast<double>(got - want));
      worst = std::max(worst, error / ulp(largest));
      if (i + 2 * m <= first_block)
        worst_first = std::max(worst_first, error / ulp(std::max({std::abs(x[i]), std::abs(x[i + m]), std::abs(x[i + 2 * m])})));
    }
    EXPECT_LT(worst, 10.0) << "m = " << m << ": " << worst << " ulp of " << largest;
    EXPECT_LT(worst_first, 6.0) << "m = " << m << " in the first block";
  }
  }
}

// inf and nan are numbers, not column names: a first line `inf` is an error, not a header.
TEST(AllanInput, NonFiniteValuesAreErrorsNotHeaders) {
  bench::AllanInputOptions o;
  for (const std::string v : {"inf", "-inf", "nan", "1e999"}) {
    const std::string path = temp_file("fogcal_inf.txt", v + "\n1\n2\n3\n4\n5\n6\n7\n8\n");
    EXPECT_EQ(input_error(path, o), path + ":1: expected a finite number, got '" + v + "'") << v;
  }
  const std::string later = temp_file("fogcal_inf2.txt", "gz\n1\n2\nnan\n");
  EXPECT_EQ(input_error(later, o), later + ":4: expected a finite number, got 'nan'");
  const std::string two = temp_file("fogcal_two.txt", "1\n2 3\n");
  EXPECT_EQ(input_error(two, o), two + ":2: more than one value on the line (a file without a header has one column)");
}

// Several threads parse a long file into the same phase, bit for bit, and report the same (the
// first) bad line.
TEST(AllanInput, ParallelParseGivesTheSamePhaseAndError) {
  std::mt19937_64 rng(9);
  std::normal_distribution<double> g;
  std::string text = "# rate record\nt,gz\n";
  char line[64];
  for (int i = 0; i < 700000; ++i) {  // ≈ 14 MB, past the threshold for parallel parsing
    std::snprintf(line, sizeof line, "%d,%.9e\n", i, 1e-4 * g(rng) + 2e-5);
    text += line;
    if (i % 100000 == 5) text += "# a comment line\n\n";
  }
  const std::string path = temp_file("fogcal_long.csv", text);
  bench::AllanInputOptions o;
  o.channel = "gz";
  o.sample_period = 0.01;
  const auto one = phase_of(bench::load_allan_input(path, o));
  o.threads = 3;
  const auto in = bench::load_allan_input(path, o);
  EXPECT_EQ(in.samples, 700000);
  EXPECT_EQ(phase_of(in), one);

  // Two bad lines: the first in the file is named, whichever thread meets it.
  std::string bad = text;
  const std::size_t at = bad.find("\n600000,") + 1, late = bad.find("\n650000,") + 1;
  bad.replace(late + 7, 1, "x");
  bad.replace(at + 7, 1, "y");
  const std::string bad_path = temp_file("fogcal_long_bad.csv", bad);
  const std::int64_t line_no = std::count(bad.begin(), bad.begin() + static_cast<std::ptrdiff_t>(at), '\n') + 1;
  for (int threads : {1, 2, 3}) {
    o.threads = threads;
    const std::string e = input_error(bad_path, o);
    EXPECT_EQ(e.substr(0, e.find(": expected")), bad_path + ":" + std::to_string(line_no)) << threads << ": " << e;
  }
}

// A spilled store written in the background, mapped after finish(): every value as appended,
// through data() and read(), also after release().
TEST(SpillStore, BackgroundWritesAndTheMapping) {
  bench::SpillStore s(1000, true);
  for (int i = 0; i < 1'000'000; ++i) s.append(0.5 * i);
  s.finish();
  ASSERT_TRUE(s.spilled());
  ASSERT_NE(s.data(), nullptr);
  std::vector<double> part(1000);
  s.read(123'456, part);
  EXPECT_EQ(part[0], 0.5 * 123'456);
  s.release(0, 1'000'000);
  bool same = true;
  for (int i = 0; i < 1'000'000; ++i) same = same && s.data()[i] == 0.5 * i;
  EXPECT_TRUE(same);
}

// ---- CountPhaseStore (the compact spill of an integer phase) ----

namespace {

// The phase of the given steps from x0, exact in 64 bits.
std::vector<std::int64_t> phase_of_steps(std::int64_t x0, const std::vector<std::int64_t>& steps) {
  std::vector<std::int64_t> x{x0};
  for (std::int64_t d : steps) x.push_back(x.back() + d);
  return x;
}

// Every window of the store against the values it was given, bit for bit: windows that begin and
// end at, just before and just after the block boundaries (the checkpoints), across several
// blocks, single values, and the whole record.
void expect_same_windows(const bench::CountPhaseStore& s, const std::vector<std::int64_t>& x) {
  const auto n = static_cast<std::int64_t>(x.size());
  ASSERT_EQ(s.size(), n);
  std::vector<double> all(x.size());
  s.read(0, all);
  bool same = true;
  for (std::size_t i = 0; i < x.size(); ++i) same = same && std::bit_cast<std::uint64_t>(all[i]) == std::bit_cast<std::uint64_t>(static_cast<double>(x[i]));
  EXPECT_TRUE(same) << "the whole record";
  const std::int64_t B = bench::CountPhaseStore::kBlock;
  for (std::int64_t edge = 0; edge <= n; edge += B)
    for (std::int64_t d : {-9, -8, -7, -1, 0, 1, 3, 8, 9})
      for (std::int64_t len : {1, 7, 8, 9, 15, 17, 4095, 4097, 2 * 4096 + 5}) {
        const std::int64_t first = edge + d;
        if (first < 0 || first + len > n) continue;
        std::vector<double> w(static_cast<std::size_t>(len));
        s.read(first, w);
        for (std::int64_t i = 0; i < len; ++i)
          if (w[static_cast<std::size_t>(i)] != static_cast<double>(x[static_cast<std::size_t>(first + i)])) {
            ADD_FAILURE() << "read(" << first << ", " << len << ") value " << i;
            return;
          }
      }
}

}  // namespace

// One block at each width: steps of ±100 about a slope of 10^6 (1 byte), ±20000 (2 bytes),
// alternating ±2·10^9 (4 bytes; their sums stay within 32 bits), steps beyond 32 bits (the values
// themselves, 8 bytes), residuals of 4 bytes whose prefix sum leaves 32 bits (8 bytes as well),
// ±1 about −3 (1 byte), ±20000 about 5·10^6 and ±2·10^9 about 10^12 (2 and 4 bytes with a slope),
// negative phase, and a short last block; in memory and spilled to the file. Every window reads
// back the very values appended.
TEST(CountPhaseStore, RoundTripsAtEveryWidthAndAcrossCheckpoints) {
  const std::int64_t B = bench::CountPhaseStore::kBlock;
  std::mt19937_64 rng(11);
  auto uniform = [&](std::int64_t lo, std::int64_t hi) { return std::uniform_int_distribution<std::int64_t>(lo, hi)(rng); };
  std::vector<std::int64_t> steps;
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(1'000'000 + uniform(-100, 100));           // block 0: 1 B
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(uniform(-20'000, 20'000));                 // block 1: 2 B
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(k % 2 ? 2'000'000'000 : -2'000'000'000);   // block 2: 4 B
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(uniform(-(std::int64_t{1} << 33), std::int64_t{1} << 33));  // 8 B
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(k < B / 2 ? 1'000'000'000 : -1'000'000'000);  // 8 B: Σ > 2^31
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(-3 + uniform(-1, 1));                      // block 5: 1 B
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(5'000'000 + uniform(-20'000, 20'000));     // 2 B, slope
  for (std::int64_t k = 0; k < B; ++k) steps.push_back(1'000'000'000'000 + (k % 2 ? 1 : -1) * 2'000'000'000);  // 4 B, slope
  for (std::int64_t k = 0; k < 1000; ++k) steps.push_back(uniform(-127, 127));                    // short last block
  const std::vector<std::int64_t> x = phase_of_steps(-123'456'789, steps);
  for (std::int64_t memory_values : {std::int64_t{1} << 21, std::int64_t{1}}) {
    bench::CountPhaseStore s(memory_values);
    s.append(x);
    s.finish();
    EXPECT_EQ(s.spilled(), memory_values == 1);
    const std::vector<int> widths = {1, 2, 4, 8, 8, 1, 2, 4, 1};
    for (std::size_t b = 0; b < widths.size(); ++b) EXPECT_EQ(s.width(static_cast<std::int64_t>(b)), widths[b]) << "block " << b;
    expect_same_windows(s, x);
  }
}

// A phase up to just inside ±2^53 is kept exactly (the decoder's ramp ends are checked, not
// assumed); a value beyond it is refused as today's SpillStore's callers refuse it.
TEST(CountPhaseStore, KeepsThePhaseExactUpTo2To53AndRefusesBeyond) {
  constexpr std::int64_t kExact = std::int64_t{1} << 53;
  for (std::int64_t sign : {1, -1}) {
    std::vector<std::int64_t> x;
    for (std::int64_t k = 0; k < 3 * bench::CountPhaseStore::kBlock + 77; ++k) x.push_back(sign * (kExact - 1 - 2 * (3 * 4096 + 77) + 2 * k + k % 3));
    bench::CountPhaseStore s(1);
    s.append(x);
    s.finish();
    EXPECT_EQ(s.width(0), 1);
    expect_same_windows(s, x);
    bench::CountPhaseStore beyond;
    beyond.append(0);
    beyond.append(sign * kExact);
    EXPECT_THROW(beyond.finish(), std::range_error);
  }
}

// A count stream whose phase leaves ±2^53 (even less its trend) is refused, naming the stream.
TEST(CountPhaseStore, StreamWhosePhaseLeaves2To53IsRefused) {
  std::vector<std::int64_t> counts(70'000, 0);
  counts.push_back(std::int64_t{1} << 52);
  counts.push_back(std::int64_t{1} << 52);
  VectorCountStream stream(counts, "big.db: record 'noise' gz");
  try {
    bench::allan_input_from_counts(stream, bench::AllanInputOptions{});
    ADD_FAILURE() << "accepted";
  } catch (const std::exception& e) {
    EXPECT_EQ(std::string(e.what()), "big.db: record 'noise' gz: cumulative count exceeds 2^53 even less its trend (docs/allan.md §Precision)");
  }
}

// 10^6 counts (100 + round(5·g), the make_record_store record) streamed into the compact spill
// (memory for 4096 values: the file is used) give the same ADEV and MDEV, bit for bit, at one and
// two threads, as the same phase held in memory as doubles: the phase itself is the same exact
// integers, and the deviations read the same values in the same order.
TEST(CountPhaseStore, DeviationsOfTheCompactSpillEqualThoseInMemoryBitForBit) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  std::vector<std::int64_t> counts(1'000'000);
  for (auto& c : counts) c = 100 + std::llround(5.0 * g(rng));
  VectorCountStream stream(counts, "r.db: record 'noise' gz");
  bench::AllanInputOptions io;
  io.kind = bench::AllanInputKind::counts;
  io.memory_values = 4096;
  const bench::AllanInput in = bench::allan_input_from_counts(stream, io);
  ASSERT_TRUE(in.phase->spilled());
  ASSERT_EQ(in.phase->data(), nullptr);  // read through read(): the decoder is what is tested
  // The phase in memory, made here: the exact sum less the trend of the first 65 536 counts.
  long double first = 0.0L;
  for (std::size_t i = 0; i < 65'536; ++i) first += static_cast<long double>(counts[i]);
  const auto trend = static_cast<std::int64_t>(std::llround(first / 65'536.0L));
  std::vector<double> x{0.0};
  std::int64_t acc = 0;
  for (std::int64_t c : counts) x.push_back(static_cast<double>(acc += c - trend));
  std::vector<double> read(x.size());
  in.phase->read(0, read);
  EXPECT_TRUE(read == x);
  const calib::SpanPhaseSource memory(x);
  const auto m = calib::averaging_factors(in.samples, calib::TauSpacing::octave);
  for (int threads : {1, 2}) {
    calib::DeviationOptions d;
    d.threads = threads;
    const calib::AllanResult a = calib::allan_deviation(*in.phase, m, d), b = calib::allan_deviation(memory, m, d);
    ASSERT_EQ(a.points.size(), b.points.size());
    for (std::size_t k = 0; k < a.points.size(); ++k) {
      EXPECT_EQ(std::bit_cast<std::uint64_t>(a.points[k].adev), std::bit_cast<std::uint64_t>(b.points[k].adev)) << "m " << a.points[k].m;
      EXPECT_EQ(std::bit_cast<std::uint64_t>(a.points[k].mdev), std::bit_cast<std::uint64_t>(b.points[k].mdev)) << "m " << a.points[k].m;
    }
  }
}

// ---- Noise type per τ ----

// Known power-law noise of the simulator's generator, one type at a time: white PM (white angle
// noise), white FM (white rate noise: angle random walk) and RW FM (rate random walk). 2^17
// samples, fixed seed; with ≥ 2^10 decimated points (m ≤ 128) δ's standard error is ≤ 0.03
// against the 0.25 that separates two types. RW FM's α estimate is −2.4 (δ = 0.2 at d = 2, the
// method's known value for it), which rounds to −2; at m = 1 the simulator's rate, averaged over
// the sample period, makes the second differences of the phase correlated (δ = 1/3), so m = 1 is
// left out for it. Flicker FM is tested against allantools below: the simulator's Gauss-Markov
// bank is flicker only over part of the τ range (docs/allan.md §Fit).
TEST(NoiseId, IdentifiesKnownPowerLawNoise) {
  struct Case { model::GyroNoise noise; int alpha; std::int64_t m_from, m_to; };
  model::GyroNoise q, n, k;
  q.quantization = 1e-6;
  n.angle_random_walk = 1e-5;
  k.rate_random_walk = 1e-6;
  const std::vector<Case> cases = {{q, 2, 1, 128}, {n, 0, 1, 128}, {k, -2, 2, 128}};
  for (const Case& c : cases) {
    const auto x = simulate_phase(c.noise, 0.1, std::size_t{1} << 17, 77);
    auto r = run(x, calib::averaging_factors(1 << 17, calib::TauSpacing::octave), 0.1);
    calib::SpanPhaseSource src(x);
    calib::identify_noise(src, r);
    for (const auto& p : r.points) {
      if (p.m < c.m_from || p.m > c.m_to) continue;
      ASSERT_TRUE(p.noise.identified) << p.m;
      EXPECT_EQ(p.noise.alpha, c.alpha) << "m " << p.m << " δ " << p.noise.delta << " d " << p.noise.differences;
    }
    // Too few decimated points: not identified.
    EXPECT_FALSE(r.points.back().noise.identified);
    EXPECT_LT(r.points.back().noise.points, calib::kMinNoiseIdPoints);
  }
  EXPECT_EQ(calib::noise_type_name(-1), "flicker FM");
}

// The same δ, d and α as allantools' autocorr_noise_id on the same phase: white FM with white
// PM and a drift (the quadratic fit and the differencing are exercised), and flicker FM from
// allantools' own Kasdin generator (b = −3, seeded), which both must call flicker FM (α = −1)
// where there are enough points.
TEST(NoiseId, AgreesWithAllantools) {
  if (!std::filesystem::exists(python())) GTEST_SKIP() << "no allantools venv at " << python();
  const auto dir = std::filesystem::path(testing::TempDir());
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  std::vector<double> mixed(20001);
  double walk = 0.0;
  for (std::size_t i = 0; i < mixed.size(); ++i) {
    const double t = static_cast<double>(i);
    mixed[i] = (walk += g(rng)) + 3.0 * g(rng) + 1e-3 * t + 2e-7 * t * t;
  }
  const auto mixed_file = dir / "fogcal_noise_id.txt", flicker_file = dir / "fogcal_noise_id_ffm.txt";
  {
    std::ofstream f(mixed_file);
    f.precision(17);
    for (double v : mixed) f << v << "\n";
  }
  auto python_run = [&](const std::string& text) {
    const auto path = dir / "fogcal_noise_id.py";
    std::ofstream(path) << text;
    FILE* p = popen((python() + " " + path.string()).c_str(), "r");
    std::string out;
    char buf[256];
    while (p && std::fgets(buf, sizeof buf, p)) out += buf;
    if (p) pclose(p);
    return out;
  };
  python_run("import numpy as np, allantools\nnp.random.seed(1)\nn = allantools.Noise(2**15, 1.0, -3)\nn.generateNoise()\n"
             "np.savetxt('" + flicker_file.string() + "', n.time_series, fmt='%.17g')\n");
  std::vector<double> flicker;
  {
    std::ifstream f(flicker_file);
    for (double v; f >> v;) flicker.push_back(v);
  }
  ASSERT_EQ(flicker.size(), std::size_t{1} << 15) << "allantools produced no flicker series";
  const std::vector<std::int64_t> m = {1, 2, 4, 16, 64, 256};
  for (const auto& [file, x] : {std::pair{mixed_file, mixed}, std::pair{flicker_file, flicker}}) {
    auto r = run(x, m);
    calib::SpanPhaseSource src(x);
    calib::identify_noise(src, r);
    std::ostringstream script;
    script << "import numpy as np\nfrom allantools import ci\nx = np.loadtxt('" << file.string() << "')\n";
    for (std::int64_t f : m)
      script << "a, al, d, rho = ci.autocorr_noise_id(x, " << f << ", data_type='phase')\nprint(a, d, repr(float(rho)))\n";
    std::istringstream out(python_run(script.str()));
    for (std::size_t i = 0; i < m.size(); ++i) {
      int alpha = 0, d = 0;
      double rho = 0.0;
      ASSERT_TRUE(out >> alpha >> d >> rho) << "allantools produced no output";
      ASSERT_TRUE(r.points[i].noise.identified);
      EXPECT_EQ(r.points[i].noise.alpha, alpha) << file << " m " << m[i];
      EXPECT_EQ(r.points[i].noise.differences, d) << file << " m " << m[i];
      EXPECT_NEAR(r.points[i].noise.delta, rho, 1e-9) << file << " m " << m[i];
      // Flicker's α estimate lies near −1.5, the boundary to RW FM: only with many points (here
      // ≥ 2048, m ≤ 16) is its rounding safe to assert.
      if (file == flicker_file && m[i] <= 16) {
        EXPECT_EQ(alpha, -1) << "m " << m[i];
      }
    }
  }
}

// ---- The term fit's χ² test ----

// A record the five terms describe is kept (p above 1 %); one with a sinusoidal rate that none
// of them has (period 200 s, amplitude 10 N/√τ0) is rejected, with the covariance scaled by χ²/ν.
// The threshold is the 99 % quantile of χ² with ν = points − free terms degrees of freedom.
TEST(AllanFit, RejectsAModelThatDoesNotDescribeTheRecord) {
  model::GyroNoise n;
  n.angle_random_walk = 1e-5;
  const double dt = 0.1;
  auto x = simulate_phase(n, dt, std::size_t{1} << 18, 21);
  auto r = run(x, calib::averaging_factors(1 << 18, calib::TauSpacing::octave), dt);
  const calib::NoiseFit good = calib::fit_noise_terms(r);
  EXPECT_FALSE(good.rejected) << good.chi2 << " / " << good.dof;
  EXPECT_GT(good.p_value, calib::kFitRejection);
  EXPECT_EQ(good.scale, 1.0);
  const double amplitude = 10.0 * n.angle_random_walk / std::sqrt(dt);  // rad/s
  for (std::size_t i = 1; i < x.size(); ++i)
    x[i] += amplitude * 200.0 / (2.0 * std::numbers::pi) * (1.0 - std::cos(2.0 * std::numbers::pi * dt * static_cast<double>(i) / 200.0));
  auto s = run(x, calib::averaging_factors(1 << 18, calib::TauSpacing::octave), dt);
  const calib::NoiseFit bad = calib::fit_noise_terms(s);
  EXPECT_TRUE(bad.rejected);
  EXPECT_GT(bad.chi2, calib::chi2_quantile(1.0 - calib::kFitRejection, bad.dof));
  EXPECT_LT(bad.p_value, calib::kFitRejection);
  EXPECT_DOUBLE_EQ(bad.scale, bad.chi2 / bad.dof);
}

// ---- Welch PSD ----

// With a cap on the segments (as `fogcal allan` uses, 64), a long record gives that many spread
// over it and the same level: white rate noise of σ per sample at τ0 has the one-sided density
// 2σ²τ0 (N² two-sided, N = σ√τ0). 2^22 samples (127 half-overlapping segments of 2^16 without the
// cap): the mean over the 32767 bins is within 1 % (its standard error is ≈ 1/√(64·32767) =
// 0.07 %, the Hann window's correlation between neighbouring bins doubles it at most).
TEST(WelchPsd, CappedSegmentsKeepTheLevel) {
  model::GyroNoise n;
  n.angle_random_walk = 1e-5;
  const double dt = 0.1;
  const auto x = simulate_phase(n, dt, std::size_t{1} << 22, 3);
  calib::SpanPhaseSource src(x);
  const calib::Psd psd = calib::welch_psd(src, dt, 1.0, 0, 64);
  EXPECT_EQ(psd.segment, 1 << 16);
  EXPECT_EQ(psd.segments, 64);
  ASSERT_EQ(psd.frequency.size(), static_cast<std::size_t>(1 << 15));
  EXPECT_DOUBLE_EQ(psd.frequency.back(), 0.5 / dt);
  double mean = 0.0;
  for (std::size_t k = 0; k + 1 < psd.density.size(); ++k) mean += psd.density[k];
  mean /= static_cast<double>(psd.density.size() - 1);
  const double want = 2.0 * n.angle_random_walk * n.angle_random_walk;  // 2σ²τ0 with σ = N/√τ0
  EXPECT_NEAR(mean, want, 0.01 * want);
}

namespace {

// welch_psd on white rate noise of known variance σ² at sample period dt: the one-sided PSD is
// 2σ²·dt at every frequency. N = 2^18 samples in segments of L = 256 with 50 % overlap give
// K = 2·1024 − 1 = 2047 Hann-windowed periodograms per bin. The estimator's variance: each
// periodogram of bin k (1 < k < L/2) is σ_k²·χ²(2)/2, relative variance 1; overlapping neighbours
// correlate by ρ² = (Σ w_n w_{n+L/2} / Σ w_n²)² = (1/3)² = 1/9 (Hann), so the average has relative
// variance (1 + 2ρ²(K−1)/K)/K = 5.97e-4, σ = 2.44 %. Each bin must lie within 4.5σ (126 bins: a
// false alarm ≈ 1e-3). Adjacent bins correlate too (Hann: |ρ|² = 4/9, next 1/36), so the mean over
// the M = 126 bins has σ ≤ 2.44 % · √((1 + 2·4/9 + 2/36)/M) = 0.30 %: within 1.2 % (4σ).
// Bin 1 expects 5/6 of the density (the segment mean removed leaks through the window's first
// sidelobe: 1 − |W(1)|²/(L Σw²) = 1 − (1/16)/(3/8)); the Nyquist bin, not doubled (as scipy's
// welch), 1/2 of it with twice the relative variance (a real DFT value: χ²(1)).
TEST(WelchPsd, WhiteNoiseOfKnownVariance) {
  constexpr std::size_t kSamples = 1 << 18;
  constexpr std::int64_t kSegment = 256;
  const double dt = 0.1, sigma = 0.01;  // s, rad/s
  std::mt19937_64 rng(8675309);
  std::normal_distribution<double> gauss(0.0, sigma);
  std::vector<double> x(kSamples + 1, 0.0);  // angle, rad
  for (std::size_t i = 0; i < kSamples; ++i) x[i + 1] = x[i] + gauss(rng) * dt;
  const calib::SpanPhaseSource src(x);
  const calib::Psd psd = calib::welch_psd(src, dt, 1.0, kSegment);
  const double expected = 2.0 * sigma * sigma * dt;
  const std::int64_t k_segments = 2 * static_cast<std::int64_t>(kSamples) / kSegment - 1;
  ASSERT_EQ(psd.segment, kSegment);
  ASSERT_EQ(psd.segments, k_segments);
  ASSERT_EQ(psd.frequency.size(), static_cast<std::size_t>(kSegment / 2));
  ASSERT_EQ(psd.density.size(), psd.frequency.size());
  const double k = static_cast<double>(k_segments);
  const double rel_sigma = std::sqrt((1.0 + 2.0 / 9.0 * (k - 1.0) / k) / k);
  double sum = 0.0;
  for (std::size_t i = 0; i < psd.density.size(); ++i) {
    const std::size_t bin = i + 1;
    EXPECT_DOUBLE_EQ(psd.frequency[i], static_cast<double>(bin) / (static_cast<double>(kSegment) * dt));
    double mean = expected, sd = rel_sigma;
    if (bin == 1) mean *= 5.0 / 6.0;
    if (bin == static_cast<std::size_t>(kSegment / 2)) {
      mean *= 0.5;
      sd *= std::sqrt(2.0);
    }
    EXPECT_NEAR(psd.density[i] / mean, 1.0, 4.5 * sd) << "bin " << bin;
    if (bin > 1 && bin < static_cast<std::size_t>(kSegment / 2)) sum += psd.density[i];
  }
  const double m = static_cast<double>(kSegment / 2 - 2);
  const double mean_sigma = rel_sigma * std::sqrt((1.0 + 2.0 * 4.0 / 9.0 + 2.0 / 36.0) / m);
  EXPECT_NEAR(sum / m / expected, 1.0, 4.0 * mean_sigma);
}

}  // namespace
