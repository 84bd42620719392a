#pragma once
// Allan analysis of a static record (the paper's §5; docs/allan.md): overlapping and modified
// Allan deviation from phase (angle), confidence intervals from equivalent degrees of freedom,
// and identification of the IEEE Std 952 terms Q, N, B, K, R. Pure computation: the phase comes
// from a PhaseSource, which may be memory or a file (src/bench).

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fogcal/model/noise_model.hpp"

namespace fogcal::calib {

class AvarCovariance;

/// Random-access phase (angle) samples x_0 … x_{n−1}, one sample period apart. read() and release()
/// may be called from several threads at once (the analyses share their work among threads).
class PhaseSource {
 public:
  virtual ~PhaseSource() = default;
  virtual std::int64_t size() const = 0;
  /// The whole record, when it is in memory or mapped (nullptr otherwise).
  virtual const double* data() const { return nullptr; }
  /// Copies x_first … x_{first+out.size()−1} into out.
  virtual void read(std::int64_t first, std::span<double> out) const = 0;
  /// The reader of data() is done with x_first … x_{first+count−1} for now (it may come back to
  /// them): a source whose data() maps a file drops those pages from the process's memory.
  virtual void release(std::int64_t first, std::int64_t count) const {
    (void)first;
    (void)count;
  }
};

/// A PhaseSource over memory the caller owns.
class SpanPhaseSource final : public PhaseSource {
 public:
  explicit SpanPhaseSource(std::span<const double> x) : x_(x) {}
  std::int64_t size() const override { return static_cast<std::int64_t>(x_.size()); }
  const double* data() const override { return x_.data(); }
  void read(std::int64_t first, std::span<double> out) const override;

 private:
  std::span<const double> x_;
};

/// Phase (rad, exactly as the cumulative sum x_{i+1} = x_i + τ0·(y_i − ȳ)) of a rate record y (rad/s).
std::vector<double> phase_from_rate(std::span<const double> rate, double sample_period);
/// Phase in counts of integer angle-increment counts: an exact 64-bit cumulative sum, less the
/// integer trend round(mean)·i so that it stays within ±2^53 (where doubles are exact integers).
/// Throws std::range_error if it cannot.
std::vector<double> phase_from_counts(std::span<const std::int64_t> counts);

enum class TauSpacing { octave, decade, all };
/// Averaging factors m (τ = m·τ0) for a record of `samples` rate samples (samples+1 phase points),
/// m ≤ samples/4 (Stable32's limit): octave 1,2,4,…; decade 1,2,4,10,20,40,…; all 1,2,3,….
std::vector<std::int64_t> averaging_factors(std::int64_t samples, TauSpacing spacing);
TauSpacing parse_tau_spacing(const std::string& name);  // throws std::invalid_argument

struct DeviationOptions {
  double sample_period = 1.0;  // τ0, s
  double phase_scale = 1.0;    // SI (rad) per unit of the phase samples
  bool modified = true;        // also the modified Allan deviation
  double confidence = 0.683;   // two-sided, for the χ² intervals
  std::int64_t block = 1 << 15;  // samples per block of the one-pass kernel
  int threads = 1;               // the record's blocks in this many contiguous ranges, one thread each
};

/// Power-law noise types by α (S_y ∝ f^α): the types the EDF formulas know.
enum class PowerLaw { white_pm = 2, flicker_pm = 1, white_fm = 0, flicker_fm = -1, random_walk_fm = -2 };

/// The power-law type of the noise at one τ, by the lag-1 autocorrelation of the phase decimated
/// by m (Riley & Greenhall 2004; the algorithm of Stable32 and of allantools' autocorr_noise_id,
/// docs/allan.md §Noise type): the decimated phase less its quadratic fit, differenced d = 0, 1, 2
/// times until δ = r1/(1 + r1) < 0.25 (r1 its lag-1 autocorrelation); α = 2 − 2(δ + d).
struct NoiseType {
  bool identified = false;       // false: fewer than kMinNoiseIdPoints decimated points
  int alpha = 0;                 // α rounded, 2 − round(2δ) − 2d: 2 white PM (Q), 1 flicker PM,
                                 // 0 white FM (N), −1 flicker FM (B), −2 random-walk FM (K)
  double alpha_estimate = 0.0;   // 2 − 2(δ + d)
  int differences = 0;           // d
  double delta = 0.0;            // δ
  std::int64_t points = 0;       // decimated points used
};
inline constexpr std::int64_t kMinNoiseIdPoints = 30;

struct AllanPoint {
  std::int64_t m = 0;     // averaging factor
  double tau = 0.0;       // s
  double avar = 0.0;      // overlapping Allan variance, (rad/s)²
  double adev = 0.0;      // rad/s
  std::int64_t terms = 0; // second differences summed
  double mvar = 0.0;      // modified Allan variance, (rad/s)² (0 when not computed)
  double mdev = 0.0;
  // Filled by attach_confidence():
  double edf = 0.0;       // equivalent degrees of freedom of avar
  double adev_lo = 0.0, adev_hi = 0.0;  // χ² confidence interval of adev
  double mdev_edf = 0.0;  // equivalent degrees of freedom of mvar (Greenhall & Riley)
  double mdev_lo = 0.0, mdev_hi = 0.0;  // χ² confidence interval of mdev (0 when not computed)
  NoiseType noise;        // filled by identify_noise()
};

struct AllanResult {
  std::int64_t phase_points = 0;  // N
  double sample_period = 0.0;
  double confidence = 0.683;
  std::vector<AllanPoint> points;
};

/// Overlapping (and modified) Allan variance at the given factors, all in one pass over the phase:
/// O(N · factors) work, memory O(block · distinct far lags), exact integer arithmetic when the phase
/// holds integers below 2^53.
AllanResult allan_deviation(const PhaseSource& phase, std::span<const std::int64_t> factors,
                            const DeviationOptions& options = {});

// ---- Degrees of freedom and χ² ----

/// Equivalent degrees of freedom of the overlapping AVAR at factor m of N phase points for one
/// power-law type: NIST SP 1065 §5.2.3 (Howe, Allan & Barnes 1981) "simple" formulas.
double edf_overlapping(PowerLaw type, std::int64_t phase_points, std::int64_t m);
/// Equivalent degrees of freedom of the modified AVAR at factor m of N phase points for one
/// power-law type: Greenhall & Riley (PTTI 2003), "Uncertainty of stability variances based on
/// finite differences", case 1 (modified variances, d = 2, F = 1, S = m).
double edf_modified(PowerLaw type, std::int64_t phase_points, std::int64_t m);
/// Lower regularized incomplete gamma P(a, x).
double gamma_p(double a, double x);
/// χ² quantile: x with P(χ²_ν ≤ x) = p, for real ν > 0.
double chi2_quantile(double p, double dof);
/// Fills edf and the χ² interval of every point, with the EDF of a mix of noise types
/// (`model` is the identified noise: each τ's EDF combines the types by their share of σ²);
/// likewise mdev_edf and the MDEV interval from the types' shares of Mod σ² when mvar > 0.
/// `covariance`: an AvarCovariance of the same points, whose variances are then used instead of
/// being computed again (one of another size is not used).
void attach_confidence(AllanResult& result, const model::GyroNoise& model, const AvarCovariance* covariance = nullptr);

// ---- Covariance of the σ̂²(τ) between τ ----

/// Covariance of the overlapping Allan variance estimates σ̂²(τ_i), σ̂²(τ_j) of one record, for a
/// Gaussian record with the given terms (docs/allan.md §Covariance): white PM (Q), white FM (N),
/// flicker FM (B), random-walk FM (K) as power-law processes through their generalized
/// covariances, the ramp (R) as the deterministic mean of the second differences. The model-free
/// part (lag sums per pair of τ and per pair of noise types) is computed once at construction,
/// O(points² · (a few thousand lags)); at() is then a small quadratic form per pair.
class AvarCovariance {
 public:
  /// `diagonal_only`: only the variances (O(points) instead of O(points²)); at() then has zeros
  /// off the diagonal. `threads`: the pairs of τ are shared among that many threads (the same
  /// result for any number).
  explicit AvarCovariance(const AllanResult& result, bool diagonal_only = false, int threads = 1);
  /// n×n, row-major, (rad/s)⁴, n = result.points.size().
  std::vector<double> at(const model::GyroNoise& noise) const;
  /// The n variances only.
  std::vector<double> variances(const model::GyroNoise& noise) const;
  std::size_t size() const { return n_; }

 private:
  static constexpr int kTypes = 4;  // Q², N², B², K² (the ramp enters through g_)
  std::size_t pair(std::size_t i, std::size_t j) const;  // storage index of (i, j)
  double element(std::size_t pair_index, const model::GyroNoise& noise) const;
  std::size_t n_ = 0;
  bool diagonal_only_ = false;
  std::vector<double> tau_;
  std::vector<double> G_;  // per pair (i ≤ j, or i = j only): kTypes×kTypes Σ_k count(k) r_a r_b / norm
  std::vector<double> g_;  // per pair: kTypes Σ_k count(k) r_a · μ_i μ_j / R² / norm
};

// ---- Identification of Q, N, B, K, R ----

struct Term {
  std::string name;       // "Q", "N", "B", "K", "R"
  double value = 0.0;     // SI (rad, rad/√s, rad/s, rad/s^1.5, rad/s²)
  double sigma = 0.0;     // 1σ uncertainty, SI
  std::string unit_si;
  double paper_value = 0.0, paper_sigma = 0.0;  // in the paper's Table 1 units
  std::string paper_unit;  // µrad, °/√h, °/h, °/h^1.5, °/h²
  bool at_bound = false;   // the fit put the term at zero; sigma is then a 1σ upper limit
  double square = 0.0, square_sigma = 0.0;  // the fitted square (Q², …; SI²) and its 1σ from (AᵀΣ⁻¹A)⁻¹
                                            // (negative only with nonnegative = false)
};

struct NoiseFit {
  model::GyroNoise noise;  // SI
  std::vector<Term> terms; // Q, N, B, K, R
  double chi2 = 0.0;       // weighted residual sum at the solution
  int dof = 0;             // points − free terms
  int iterations = 0;
  double scale = 1.0;      // factor on the covariance of the terms: χ²/dof when the fit is rejected
  double p_value = 1.0;    // P(χ²_dof ≥ chi2): how likely a χ² this large is if the five terms describe the record
  bool rejected = false;   // p_value < kFitRejection: the five-term model does not describe the record
};

/// Significance at which the term fit is rejected: χ² above the (1 − 0.01) quantile of χ²_dof.
inline constexpr double kFitRejection = 0.01;

/// Generalized non-negative least squares of σ²(τ) = 3Q²/τ² + N²/τ + (2 ln2/π)B² + K²τ/3 + R²τ²/2
/// (linear in the squares) with the full covariance of the σ̂²(τ) (AvarCovariance) at the
/// previous fit's terms, iterated from a diagonal first pass. Term uncertainties from
/// (AᵀΣ⁻¹A)⁻¹ (docs/allan.md §Fit). Updates the result's EDF and confidence intervals to the
/// final model.
/// `nonnegative = false` solves the unconstrained GLS (squares may come out negative; for tests of
/// the covariance).
/// `prepared`: fit_covariance() of the same points, computed beforehand (it needs only the factors,
/// the record length and τ0, so it can be built while the deviations are computed); its diagonal
/// also gives the final intervals' EDF when the fit used every point.
NoiseFit fit_noise_terms(AllanResult& result, int max_iterations = 12, bool nonnegative = true,
                         const AvarCovariance* prepared = nullptr);
/// The covariance fit_noise_terms uses for these points (m, τ, terms and τ0 are all it reads), on
/// `threads` threads.
AvarCovariance fit_covariance(const AllanResult& result, int threads = 1);

// ---- Noise type per τ ----

/// The power-law type's name ("white PM", …, "RW FM"; "α = k" outside 2 … −2).
std::string noise_type_name(int alpha);
/// Fills every point's `noise`. At most `max_points` decimated points per τ (the record's start:
/// m·max_points samples), which bounds the cost and the memory; δ's standard error is then
/// ≈ 1/√max_points, far below the 0.25 between types. `threads`: the τ are shared among that many
/// threads (the phase is read from all of them at once; the same result for any number).
void identify_noise(const PhaseSource& phase, AllanResult& result, std::int64_t max_points = std::int64_t{1} << 16,
                    int threads = 1);

}  // namespace fogcal::calib
