#pragma once
// The simulated world: site, calibration stand and probe, with the truth a real bench hides.
// Time advances one probe frame at a time; the probe is the clock.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string>

#include "fogcal/model/earth.hpp"
#include "fogcal/model/noise_model.hpp"
#include "fogcal/model/positions.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/stand.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/noise_source.hpp"

namespace fogcal::sim {

enum class NoisePreset { None, Default, Table1 };
NoisePreset parse_noise_preset(const std::string& name);  // throws std::invalid_argument
const char* to_string(NoisePreset preset);

struct ProbeNoise {
  std::array<model::GyroNoise, 3> gyro{};
  std::array<model::AccelNoise, 3> accel{};
  double temperature_white = 0.0;  // °C per sample
  bool quantize = false;           // integer counts with the remainder carried (a real pulse output)
  static ProbeNoise preset(NoisePreset preset);
};

/// Stand axes: 0 azimuth (about the table's vertical), 1 inclination, 2 toolface (along the probe).
enum StandAxis : int { kAzimuth = 0, kInclination = 1, kToolface = 2 };

struct AxisDynamics {
  double max_rate = 20.0 * units::kDeg;   // rad/s
  double max_accel = 20.0 * units::kDeg;  // rad/s²
};

struct StandTruth {
  int axis_count = 3;               // 1: azimuth only, the fixture is flipped by hand; 3: full stand
  double north_offset = 0.0;        // heading of azimuth zero, clockwise from north, rad
  double tilt = 0.0;                // angle of the table's axis from the true vertical, rad
  double tilt_direction = 0.0;      // azimuth (from north) towards which the axis leans, rad
  double positioning_error = 0.0;   // each stop lands uniformly within ± this of its target, rad
  std::array<AxisDynamics, 3> dynamics{};
};

struct ProbeTruth {
  model::CoefficientSet coefficients;
  ProbeNoise noise;
  double sample_rate = 10.0;        // Hz
  double temperature = 25.0;        // °C
};

struct WorldConfig {
  model::Site site;
  StandTruth stand;
  ProbeTruth probe;
  std::uint64_t seed = 1;
};

/// Options for a randomly drawn world; defaults are the foundation issue's.
struct WorldOptions {
  std::uint64_t seed = 1;
  NoisePreset noise = NoisePreset::Default;
  int stand_axes = 3;
  double latitude = 30.67 * units::kDeg;             // rad
  double height = 500.0;                              // m
  double tilt = 6.0 * units::kArcmin;                 // rad
  double positioning_error = 10.0 * units::kArcsec;   // rad
  std::optional<double> north_offset;     // rad; random when empty
  std::optional<model::CoefficientSet> coefficients;  // random when empty
};

/// Plausible true coefficients: gyro bias 0.1–0.2 °/h, g-sensitivity ~0.05 °/h/g, scale errors
/// ~100 ppm, misalignment ~100″; accelerometer bias ≤ 1 mg, misalignment ~100″.
model::CoefficientSet random_coefficients(std::mt19937_64& rng, const model::NominalScales& nominal = {});
WorldConfig random_world(const WorldOptions& options);

/// One probe frame: counts accumulated over one sample period, stamped by the probe's clock.
struct Frame {
  std::uint64_t sequence = 0;
  double time = 0.0;                  // s, probe clock, at the end of the period
  Eigen::Vector3d gyro_counts = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_counts = Eigen::Vector3d::Zero();
  double temperature = 0.0;           // °C
};

using model::UpAxis;

class World {
 public:
  explicit World(const WorldConfig& config);

  const WorldConfig& config() const { return config_; }
  double time() const { return time_; }
  double sample_period() const { return 1.0 / config_.probe.sample_rate; }

  /// Start a trapezoidal move of `axis` to `target` (rad). It lands within the positioning error.
  void move_to(int axis, double target);
  /// Start a relative move (a ±360° turn is a relative move of ±2π) at the given peak rate and
  /// acceleration (rad/s, rad/s²); ends within the positioning error of the nominal end.
  void move_by(int axis, double delta, double rate, double accel);
  bool moving() const;
  /// Whether one axis is moving now.
  bool moving(int axis) const;
  /// Continuous rate: ramp `axis` from its present velocity to `rate` (rad/s, signed) at `accel`
  /// (rad/s², > 0) and hold that rate until told otherwise (the ±360° turns of a rate table).
  void run_at(int axis, double rate, double accel);
  /// Decelerate `axis` from its present velocity to rest at `decel` (rad/s², > 0).
  void stop(int axis, double decel) { run_at(axis, 0.0, decel); }
  /// Actual axis rate, rad/s.
  double velocity(int axis) const;
  /// Actual axis angle (what the encoder reads), rad.
  double encoder(int axis) const;

  /// The hand flip of a single-axis stand: mount the fixture so that `up` points up (a wrong flip
  /// is simply a mount with another axis up). On a 3-axis stand this sets the fixture on the
  /// toolface axis, which is normally left at its default (identity).
  void mount(UpAxis up);
  void mount_matrix(const Eigen::Matrix3d& body_to_stand) { mount_ = body_to_stand; }

  /// The probe's block temperature from now on (°C): a thermal chamber around it (fogcal-sim's).
  void set_probe_temperature(double degc) { config_.probe.temperature = degc; }

  /// Advance one sample period and return the probe's frame.
  Frame next_frame();

  /// Body-to-NED matrix at the current time (truth).
  Eigen::Matrix3d body_to_ned() const { return body_to_ned_at(time_); }

 private:
  struct Profile {  // trapezoidal move from p0 by delta starting at t0
    double t0 = 0.0, p0 = 0.0, delta = 0.0, rate = 0.0, accel = 0.0, t_acc = 0.0, t_flat = 0.0;
    // ramp: velocity v0 -> v1 at constant |accel| over t_acc, then v1 held (delta, t_flat unused)
    bool ramp = false;
    double v0 = 0.0, v1 = 0.0;
    double end_time() const;
    double position(double t) const;
    double velocity(double t) const;
  };
  Eigen::Matrix3d body_to_table_at(double t) const;
  Eigen::Matrix3d body_to_ned_at(double t) const;
  double axis_position(int axis, double t) const;
  bool axis_moving_during(int axis, double t0, double t1) const;

  WorldConfig config_;
  Rng rng_;  // fogcal/sim/gaussian.hpp: xoshiro256++ and the ziggurat normal
  double time_ = 0.0;
  std::uint64_t sequence_ = 0;
  std::array<Profile, 3> profile_{};
  Eigen::Matrix3d mount_ = Eigen::Matrix3d::Identity();   // body to the top of the stand's axes
  Eigen::Matrix3d tilt_ = Eigen::Matrix3d::Identity();    // table-level to NED tilt
  std::array<GyroNoiseSource, 3> gyro_noise_;
  std::array<AccelNoiseSource, 3> accel_noise_;
  Eigen::Vector3d gyro_remainder_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_remainder_ = Eigen::Vector3d::Zero();
};

/// Stand geometry lives in the model (the solvers use it too): fogcal/model/stand.hpp.
using model::fixture_mount_for;
using model::stand_pose_for;
using model::StandPose;

}  // namespace fogcal::sim
