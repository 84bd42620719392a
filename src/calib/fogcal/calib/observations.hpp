#pragma once
// What a bench measures: static points and rate turns. Input to every solver.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <vector>

#include "fogcal/model/earth.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/sensor_model.hpp"

namespace fogcal::calib {

/// Stand angles read from the encoders, rad.
struct StandAngles {
  double azimuth = 0.0;
  double inclination = 0.0;
  double toolface = 0.0;
};

struct StaticPoint {
  model::UpAxis up = model::UpAxis::PlusZ;  // the position
  double heading = 0.0;                     // nominal heading of the plan, rad
  StandAngles encoder;                      // actual angles during the dwell
  Eigen::Vector3d accel_rate = Eigen::Vector3d::Zero();    // mean counts/s
  Eigen::Vector3d gyro_rate = Eigen::Vector3d::Zero();     // mean counts/s
  Eigen::Vector3d accel_spread = Eigen::Vector3d::Zero();  // std dev of one frame's count rate, counts/s
  Eigen::Vector3d gyro_spread = Eigen::Vector3d::Zero();
  std::size_t samples = 0;                  // frames averaged
  double duration = 0.0;                    // s, probe clock
  double start_time = 0.0;                  // s, probe clock
  double temperature = 0.0;                 // °C, mean
};

/// A ±360° turn of the azimuth axis, integrated from standstill to standstill. The motion is
/// described by its trapezoidal profile so that a solver can integrate the earth rate and gravity
/// seen by the rotating body exactly (docs/model.md §Rate turns).
struct RateTurn {
  model::UpAxis up = model::UpAxis::PlusZ;
  double angle = 0.0;                       // rad, signed stand azimuth angle turned (encoder)
  double duration = 0.0;                    // s, probe clock, of the integration window
  StandAngles encoder;                      // stand angles at the start of the window
  double motion_start = 0.0;                // s after the window start when the motion began
  double peak_rate = 0.0;                   // rad/s (> 0) of the trapezoidal profile
  double accel = 0.0;                       // rad/s² (> 0) of the profile
  Eigen::Vector3d gyro_counts = Eigen::Vector3d::Zero();   // integrated over the window
  Eigen::Vector3d accel_counts = Eigen::Vector3d::Zero();
  std::size_t samples = 0;
  double start_time = 0.0;
  /// °C, mean over the window; NaN where the bench did not record it (the joint fit over
  /// temperature needs it, docs/model.md §Temperature model).
  double temperature = std::numeric_limits<double>::quiet_NaN();
};

struct Observations {
  model::Site site;
  /// 3: a 3-axis stand whose inclination and toolface encoders pose the probe (fixture mount =
  /// identity); 1: an azimuth table on which the fixture is flipped by hand to put `up` up
  /// (mount = model::fixture_mount_for(up), inclination and toolface encoders read 0).
  int stand_axes = 3;
  model::NominalScales nominal;
  std::vector<StaticPoint> points;
  std::vector<RateTurn> turns;
};

/// Accumulates frames into a StaticPoint (Welford, so long dwells lose nothing to rounding).
class StaticAccumulator {
 public:
  void add(double frame_period, const Eigen::Vector3d& gyro_counts, const Eigen::Vector3d& accel_counts,
           double temperature);
  /// Fills the rate, spread, sample count, duration and temperature fields of `point`.
  void finish(StaticPoint& point) const;
  std::size_t samples() const { return n_; }

 private:
  std::size_t n_ = 0;
  double duration_ = 0.0;
  Eigen::Vector3d sum_gyro_ = Eigen::Vector3d::Zero(), sum_accel_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_g_ = Eigen::Vector3d::Zero(), m2_g_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_a_ = Eigen::Vector3d::Zero(), m2_a_ = Eigen::Vector3d::Zero();
  double temperature_sum_ = 0.0;
};

}  // namespace fogcal::calib
