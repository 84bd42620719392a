#include "fogcal/calib/error_prediction.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fogcal::calib {

namespace {

constexpr int kPerPoint = 6, kPerTurn = 6;

// A window of one observation on the common clock, with its weight: 1/T for a mean rate,
// 1 for an integrated count.
struct Window {
  double begin = 0.0, end = 0.0, weight = 1.0;
};

// ∫∫ exp(−|t − s|/τ) over two windows: G(b1−a2) + G(a1−b2) − G(b1−b2) − G(a1−a2),
// G(u) = τ|u| − τ² + τ² e^{−|u|/τ} (the double integral of the kernel from 0 to u).
double markov_double_integral(const Window& w1, const Window& w2, double tau) {
  auto g = [tau](double u) {
    const double a = std::abs(u);
    return tau * a - tau * tau + tau * tau * std::exp(-a / tau);
  };
  return g(w1.end - w2.begin) + g(w1.begin - w2.end) - g(w1.end - w2.end) - g(w1.begin - w2.begin);
}

// ∫∫ min(t, s) over two windows (a random walk started at time 0).
double min_double_integral(const Window& w1, const Window& w2) {
  // ∫∫ min = ∫_0^∞ |W1 ∩ [u, ∞)| · |W2 ∩ [u, ∞)| du.
  auto tail = [](const Window& w, double u) { return std::max(0.0, w.end - std::max(u, w.begin)); };
  const double top = std::min(w1.end, w2.end);
  // The integrand is piecewise quadratic in u with breakpoints at the window edges: Simpson's rule
  // on each piece is exact.
  double cuts[6] = {0.0, w1.begin, w2.begin, w1.end, w2.end, top};
  std::sort(cuts, cuts + 6);
  double sum = 0.0;
  for (int k = 0; k + 1 < 6; ++k) {
    const double a = std::max(0.0, cuts[k]), b = std::min(top, cuts[k + 1]);
    if (b <= a) continue;
    const double m = 0.5 * (a + b);
    sum += (b - a) / 6.0 *
           (tail(w1, a) * tail(w2, a) + 4.0 * tail(w1, m) * tail(w2, m) + tail(w1, b) * tail(w2, b));
  }
  return sum;
}

}  // namespace

Eigen::VectorXd observation_vector(const Observations& obs) {
  Eigen::VectorXd v(kPerPoint * obs.points.size() + kPerTurn * obs.turns.size());
  Eigen::Index k = 0;
  for (const StaticPoint& p : obs.points) {
    v.segment<3>(k) = p.accel_rate;
    v.segment<3>(k + 3) = p.gyro_rate;
    k += kPerPoint;
  }
  for (const RateTurn& t : obs.turns) {
    v.segment<3>(k) = t.gyro_counts;
    v.segment<3>(k + 3) = t.accel_counts;
    k += kPerTurn;
  }
  return v;
}

Observations with_observation_vector(const Observations& obs, const Eigen::VectorXd& v) {
  Observations out = obs;
  Eigen::Index k = 0;
  for (StaticPoint& p : out.points) {
    p.accel_rate = v.segment<3>(k);
    p.gyro_rate = v.segment<3>(k + 3);
    k += kPerPoint;
  }
  for (RateTurn& t : out.turns) {
    t.gyro_counts = v.segment<3>(k);
    t.accel_counts = v.segment<3>(k + 3);
    k += kPerTurn;
  }
  return out;
}

ObservationErrors observation_errors(const Observations& obs, const ProbeNoiseModel& noise,
                                     const model::CoefficientSet& c, double longest_correlation) {
  // Windows of every observation, and which channel each vector element belongs to.
  std::vector<Window> windows;
  for (const StaticPoint& p : obs.points) windows.push_back({p.start_time, p.start_time + p.duration, 1.0 / p.duration});
  for (const RateTurn& t : obs.turns) windows.push_back({t.start_time, t.start_time + t.duration, 1.0});
  const Eigen::Index n = static_cast<Eigen::Index>(kPerPoint * windows.size());
  ObservationErrors e{Eigen::VectorXd::Zero(n), Eigen::MatrixXd::Zero(n, n)};
  auto offset = [&](std::size_t w, bool gyro, int axis) {
    const bool point = w < obs.points.size();
    const int channel = point ? (gyro ? 3 : 0) : (gyro ? 0 : 3);
    return static_cast<Eigen::Index>(kPerPoint * w) + channel + axis;
  };

  for (int gyro = 0; gyro < 2; ++gyro) {
    for (int axis = 0; axis < 3; ++axis) {
      // The channel's rate noise in physical units, and its scale to counts.
      const double scale = gyro ? c.gyro.scale[axis] : c.accel.scale[axis];
      double white = 0.0, quantization = 0.0, walk = 0.0, ramp = 0.0, bias_instability = 0.0;
      if (gyro) {
        const model::GyroNoise& g = noise.gyro[axis];
        white = g.angle_random_walk;
        quantization = g.quantization;
        walk = g.rate_random_walk;
        ramp = g.rate_ramp;
        bias_instability = g.bias_instability;
      } else {
        white = noise.accel[axis].white;
        bias_instability = noise.accel[axis].bias_instability;
      }
      auto stages = model::flicker_stages(bias_instability, noise.sample_period);
      std::erase_if(stages, [&](const model::MarkovStage& s) { return s.tau > longest_correlation; });
      for (std::size_t i = 0; i < windows.size(); ++i) {
        const Window& wi = windows[i];
        const Eigen::Index oi = offset(i, gyro != 0, axis);
        // Rate ramp R·t: a mean error, R (b² − a²)/2 integrated.
        e.mean[oi] = scale * wi.weight * ramp * 0.5 * (wi.end * wi.end - wi.begin * wi.begin);
        for (std::size_t j = i; j < windows.size(); ++j) {
          const Window& wj = windows[j];
          double cov = 0.0;  // of the two windows' integrated rate noise, physical units
          if (i == j) {
            cov += white * white * (wi.end - wi.begin);
            cov += 2.0 * quantization * quantization;  // white angle noise at both window ends
          }
          for (const model::MarkovStage& s : stages)
            cov += s.sigma * s.sigma * markov_double_integral(wi, wj, s.tau);
          if (walk > 0.0) cov += walk * walk * min_double_integral(wi, wj);
          cov *= scale * scale;
          if (i == j && noise.quantized) cov += 1.0 / 6.0;  // carried remainders, uniform at both ends
          const Eigen::Index oj = offset(j, gyro != 0, axis);
          e.covariance(oi, oj) = e.covariance(oj, oi) = cov * wi.weight * wj.weight;
        }
      }
    }
  }
  return e;
}

Eigen::Matrix<double, 6, 6> window_rate_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& c,
                                                    double duration) {
  Observations one;
  StaticPoint p;
  p.duration = duration;  // from time 0: the rate random walk starts with the window
  one.points.push_back(p);
  const ObservationErrors e = observation_errors(one, noise, c, duration);
  return e.covariance;  // a point's vector is accel_rate(3), gyro_rate(3)
}

Eigen::Matrix<double, 6, 6> station_rate_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& c, double start,
                                                     double duration, const std::optional<TimeSpan>& calibration) {
  Observations both;
  StaticPoint station;
  station.start_time = start;
  station.duration = duration;
  both.points.push_back(station);
  if (calibration) {
    StaticPoint span;
    span.start_time = calibration->begin;
    span.duration = calibration->end - calibration->begin;
    both.points.push_back(span);
  }
  const ObservationErrors e = observation_errors(both, noise, c);
  Eigen::Matrix<double, 6, 6> out = e.covariance.topLeftCorner<6, 6>();
  if (calibration) {
    const Eigen::Matrix<double, 6, 6> cross = e.covariance.block<6, 6>(0, 6);
    out -= cross + cross.transpose();
  }
  return out;
}

Eigen::MatrixXd drift_floor_covariance(const ProbeNoiseModel& noise, const model::CoefficientSet& c, double record_end,
                                       int windows, const std::vector<TimeSpan>& stations) {
  if (windows < 1 || !(record_end > 0.0)) throw std::invalid_argument("drift_floor_covariance: needs a record and windows >= 1");
  Observations all;
  for (int i = 0; i < windows; ++i) {
    StaticPoint p;
    p.start_time = record_end * i / windows;
    p.duration = record_end / windows;
    all.points.push_back(p);
  }
  for (const TimeSpan& s : stations) {
    StaticPoint p;
    p.start_time = s.begin;
    p.duration = s.end - s.begin;
    all.points.push_back(p);
  }
  const ObservationErrors e = observation_errors(all, noise, c);
  const Eigen::Index nr = windows, ns = static_cast<Eigen::Index>(stations.size());
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(kPerPoint * ns, kPerPoint * ns);
  for (Eigen::Index ch = 0; ch < kPerPoint; ++ch) {
    auto at = [&](Eigen::Index point) { return kPerPoint * point + ch; };
    Eigen::MatrixXd crr(nr, nr), crs(nr, ns), css(ns, ns);
    for (Eigen::Index a = 0; a < nr; ++a) {
      for (Eigen::Index b = 0; b < nr; ++b) crr(a, b) = e.covariance(at(a), at(b));
      for (Eigen::Index b = 0; b < ns; ++b) crs(a, b) = e.covariance(at(a), at(nr + b));
    }
    for (Eigen::Index a = 0; a < ns; ++a)
      for (Eigen::Index b = 0; b < ns; ++b) css(a, b) = e.covariance(at(nr + a), at(nr + b));
    // Ordinary kriging: the weights W minimise each station's error variance with Σ w = 1 (the
    // unknown constant bias cancels): [Crr 1; 1ᵀ 0] [W; λ] = [Crs; 1ᵀ].
    Eigen::MatrixXd lhs = Eigen::MatrixXd::Zero(nr + 1, nr + 1), rhs(nr + 1, ns);
    lhs.topLeftCorner(nr, nr) = crr;
    lhs.col(nr).head(nr).setOnes();
    lhs.row(nr).head(nr).setOnes();
    rhs.topRows(nr) = crs;
    rhs.row(nr).setOnes();
    const Eigen::MatrixXd w = lhs.fullPivLu().solve(rhs).topRows(nr);
    const Eigen::MatrixXd err = css - w.transpose() * crs - crs.transpose() * w + w.transpose() * crr * w;
    for (Eigen::Index a = 0; a < ns; ++a)
      for (Eigen::Index b = 0; b < ns; ++b) out(kPerPoint * a + ch, kPerPoint * b + ch) = err(a, b);
  }
  return out;
}

std::vector<double> predict_errors(const Observations& obs, const ProbeNoiseModel& noise,
                                   const model::CoefficientSet& c, const Solver& solver) {
  const ObservationErrors errors = observation_errors(obs, noise, c);
  const Eigen::VectorXd x = observation_vector(obs);
  auto values = [&](const Eigen::VectorXd& v) {
    const auto ev = model::engineering_values(solver(with_observation_vector(obs, v)));
    Eigen::VectorXd out(static_cast<Eigen::Index>(ev.size()));
    for (std::size_t k = 0; k < ev.size(); ++k) out[static_cast<Eigen::Index>(k)] = ev[k].value;
    return out;
  };
  const Eigen::Index m = values(x).size();
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(m, x.size());
  for (Eigen::Index k = 0; k < x.size(); ++k) {
    const double sigma = std::sqrt(errors.covariance(k, k));
    if (!(sigma > 0.0)) continue;  // an element without noise does not contribute
    Eigen::VectorXd plus = x, minus = x;
    plus[k] += sigma;
    minus[k] -= sigma;
    jacobian.col(k) = (values(plus) - values(minus)) / (2.0 * sigma);
  }
  const Eigen::MatrixXd cov = jacobian * errors.covariance * jacobian.transpose();
  const Eigen::VectorXd bias = jacobian * errors.mean;
  std::vector<double> out(static_cast<std::size_t>(m));
  for (Eigen::Index k = 0; k < m; ++k) out[static_cast<std::size_t>(k)] = std::sqrt(cov(k, k) + bias[k] * bias[k]);
  return out;
}

}  // namespace fogcal::calib
