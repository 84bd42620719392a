#pragma once
// Internal to the full fit: the forward model of every observation as a function of the parameter
// vector, templated on the scalar so that the Ceres adapter can differentiate it with Jets.
// No Ceres here. docs/model.md §Full fit.

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "fogcal/model/units.hpp"

namespace fogcal::calib::detail {

// Parameter vector: the 33 engineering values in model::engineering_values order and units, then
// the nuisance parameters. Misalignment parameters p give the axis component sin(p·1″), so the
// engineering value asin(·)/1″ is p itself: the covariance of the parameters is that of the
// engineering values.
constexpr int kEngineeringCount = 33;
constexpr int kNorthOffset = 33;  // deg
constexpr int kTiltNorth = 34;    // arcmin, rotation-vector component about north
constexpr int kTiltEast = 35;     // arcmin, about east
constexpr int kDrift = 36;        // 3 × °/h per hour, optional
constexpr int kMaxParameters = 39;

struct PreparedPoint {
  Eigen::Matrix3d table_to_body;  // (body_to_table)ᵀ
  double azimuth = 0.0;           // encoder, rad
  double mid_time = 0.0;          // s, window middle
};

struct PreparedTurn {
  Eigen::Matrix3d table_to_body;
  double cos_integral = 0.0, sin_integral = 0.0;  // ∫cos a(t) dt, ∫sin a(t) dt over the window
  double duration = 0.0;
  double time_integral = 0.0;  // ∫ t dt over the window, absolute time
  double angle = 0.0;          // encoder angle turned, rad
};

struct FitModel {
  Eigen::Vector3d specific_force_ned = Eigen::Vector3d::Zero();
  Eigen::Vector3d earth_rate_ned = Eigen::Vector3d::Zero();
  double nominal_accel = 1.0, nominal_gyro = 1.0;
  std::vector<PreparedPoint> points;
  std::vector<PreparedTurn> turns;
  int parameters = 36;  // 36, or 39 with the bias drift

  int residuals() const { return 6 * static_cast<int>(points.size() + turns.size()); }

  /// The observation vector (observation_vector() layout) the parameters predict.
  template <class T>
  void predict(const T* p, T* out) const;
};

template <class T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
template <class T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

// Unit rows from the off-diagonal parameters (arcsec): row a = (sin p_ab, ..., √(1 − Σ sin²)).
template <class T>
Mat3<T> axes_from(const T* misalign) {
  using std::sin;
  using std::sqrt;
  Mat3<T> u;
  int n = 0;
  for (int a = 0; a < 3; ++a) {
    T off = T(0.0);
    for (int b = 0; b < 3; ++b)
      if (a != b) {
        u(a, b) = sin(misalign[n++] * units::kArcsec);
        off += u(a, b) * u(a, b);
      }
    u(a, a) = sqrt(T(1.0) - off);
  }
  return u;
}

// Rotation by the rotation vector (x, y, 0), series near zero so that derivatives exist at 0.
template <class T>
Mat3<T> tilt_rotation(const T& x, const T& y) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T t2 = x * x + y * y;
  T a, b;  // sin θ/θ, (1 − cos θ)/θ²
  if (t2 < T(1e-4)) {
    a = T(1.0) - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0;
    b = T(0.5) - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0;
  } else {
    const T t = sqrt(t2);
    a = sin(t) / t;
    b = (T(1.0) - cos(t)) / t2;
  }
  Mat3<T> k;
  k << T(0.0), T(0.0), y, T(0.0), T(0.0), -x, -y, x, T(0.0);
  Mat3<T> r = Mat3<T>::Identity();
  r += a * k + b * (k * k);
  return r;
}

template <class T>
void FitModel::predict(const T* p, T* out) const {
  using std::cos;
  using std::sin;
  using namespace units;
  Vec3<T> k0, ka, d0, kg, drift = Vec3<T>::Zero();
  for (int j = 0; j < 3; ++j) {
    ka[j] = nominal_accel * (T(1.0) + p[3 + j] * kPpm);
    k0[j] = p[j] * kMicroG * ka[j];
    d0[j] = p[12 + j] * kDegPerHour;
    kg[j] = nominal_gyro * (T(1.0) + p[24 + j] * kPpm);
    if (parameters > kDrift) drift[j] = p[kDrift + j] * (kDegPerHour / kHour);
  }
  const Mat3<T> ua = axes_from(p + 6), ug = axes_from(p + 27);
  Mat3<T> dg;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) dg(i, k) = p[15 + 3 * i + k] * (kDegPerHour / kStandardGravity);
  const T psi = p[kNorthOffset] * kDeg;
  const T cpsi = cos(psi), spsi = sin(psi);
  const Mat3<T> tilt_t = tilt_rotation(p[kTiltNorth] * kArcmin, p[kTiltEast] * kArcmin).transpose();
  const Vec3<T> f_level = tilt_t * specific_force_ned.cast<T>();  // in the level table frame at azimuth −offset
  const Vec3<T> w_level = tilt_t * earth_rate_ned.cast<T>();

  T* o = out;
  for (const PreparedPoint& pt : points) {
    // Rz(−(ψ + A)) applied to the level-frame vectors.
    const T c = cpsi * cos(pt.azimuth) - spsi * sin(pt.azimuth);
    const T s = spsi * cos(pt.azimuth) + cpsi * sin(pt.azimuth);
    const Vec3<T> f_t(c * f_level[0] + s * f_level[1], -s * f_level[0] + c * f_level[1], f_level[2]);
    const Vec3<T> w_t(c * w_level[0] + s * w_level[1], -s * w_level[0] + c * w_level[1], w_level[2]);
    const Mat3<T> tb = pt.table_to_body.cast<T>();
    const Vec3<T> f_b = tb * f_t, w_b = tb * w_t;
    const Vec3<T> accel = k0 + ka.cwiseProduct(ua * f_b);
    const Vec3<T> gyro = kg.cwiseProduct(d0 + drift * pt.mid_time + dg * f_b + ug * w_b);
    for (int j = 0; j < 3; ++j) o[j] = accel[j];
    for (int j = 0; j < 3; ++j) o[3 + j] = gyro[j];
    o += 6;
  }
  for (const PreparedTurn& tn : turns) {
    // ∫ Rz(−(ψ + a(t))) dt from ∫cos a, ∫sin a.
    const T ic = cpsi * tn.cos_integral - spsi * tn.sin_integral;  // ∫cos(ψ + a)
    const T is = spsi * tn.cos_integral + cpsi * tn.sin_integral;  // ∫sin(ψ + a)
    const Vec3<T> f_t(ic * f_level[0] + is * f_level[1], -is * f_level[0] + ic * f_level[1],
                      f_level[2] * tn.duration);
    const Vec3<T> w_t(ic * w_level[0] + is * w_level[1], -is * w_level[0] + ic * w_level[1],
                      w_level[2] * tn.duration);
    const Mat3<T> tb = tn.table_to_body.cast<T>();
    const Vec3<T> force = tb * f_t;  // ∫ f_b dt
    const Vec3<T> rate = tb * w_t + (tn.angle * tn.table_to_body.col(2)).cast<T>();  // ∫ ω_b dt
    const Vec3<T> gyro = kg.cwiseProduct(d0 * tn.duration + drift * tn.time_integral + dg * force + ug * rate);
    const Vec3<T> accel = k0 * tn.duration + ka.cwiseProduct(ua * force);
    for (int j = 0; j < 3; ++j) o[j] = gyro[j];
    for (int j = 0; j < 3; ++j) o[3 + j] = accel[j];
    o += 6;
  }
}

}  // namespace fogcal::calib::detail
