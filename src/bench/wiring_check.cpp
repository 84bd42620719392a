#include "fogcal/bench/wiring_check.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <sstream>

#include "fogcal/model/units.hpp"

namespace fogcal::bench {

namespace {

using units::kDeg;
using units::kPi;

std::string deg(double rad, int precision = 1) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(precision);
  s << std::showpos << rad / kDeg;
  return s.str();
}

/// An angle wrapped to [−π, π].
double wrapped(double a) { return std::remainder(a, 2.0 * kPi); }

/// The difference of the gyros at two opposite headings: twice the horizontal earth rate in body
/// axes at the first (counts/s), with the 1σ of one of its components.
struct OppositePair {
  double azimuth = 0.0;
  Eigen::Vector3d rate = Eigen::Vector3d::Zero();
  double sigma = 0.0;
};

}  // namespace

std::optional<int> earth_rate_sense(const std::vector<calib::StaticPoint>& points, model::UpAxis up) {
  const Eigen::Vector3d u = model::up_vector(up);
  std::vector<OppositePair> pairs;
  for (std::size_t i = 0; i < points.size(); ++i)
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      const calib::StaticPoint &a = points[i], &b = points[j];
      if (a.up != up || b.up != up || a.samples < 2 || b.samples < 2) continue;
      if (std::abs(std::abs(wrapped(b.encoder.azimuth - a.encoder.azimuth)) - kPi) > 5.0 * kDeg) continue;
      OppositePair p;
      p.azimuth = a.encoder.azimuth;
      p.rate = a.gyro_rate - b.gyro_rate;
      p.rate -= u * u.dot(p.rate);  // the horizontal part
      const Eigen::Vector3d var = a.gyro_spread.cwiseAbs2() / static_cast<double>(a.samples) +
                                  b.gyro_spread.cwiseAbs2() / static_cast<double>(b.samples);
      p.sigma = std::sqrt(var.maxCoeff());
      pairs.push_back(p);
    }
  // The pair of pairs a quarter turn (or more than 45°) apart whose earth rates stand highest
  // above their noise; each must be 10σ above it for the sense to count.
  std::optional<int> sense;
  double best = 0.0;
  for (std::size_t i = 0; i < pairs.size(); ++i)
    for (std::size_t j = i + 1; j < pairs.size(); ++j) {
      const OppositePair &a = pairs[i], &b = pairs[j];
      const double s = std::sin(wrapped(b.azimuth - a.azimuth));
      if (std::abs(s) < std::sin(45.0 * kDeg)) continue;
      const double na = a.rate.norm(), nb = b.rate.norm();
      if (na < 10.0 * a.sigma || nb < 10.0 * b.sigma) continue;
      const double quality = std::min(na / a.sigma, nb / b.sigma) * std::abs(s);
      if (quality <= best) continue;
      // Turned from a to b by the stand's +Δ, a fixed vector turns by +Δ about up in body axes.
      const double c = u.dot(a.rate.cross(b.rate)) / (na * nb * s);
      if (std::abs(c) < 0.5) continue;  // neither sense: something else is wrong; say nothing here
      best = quality;
      sense = c > 0 ? 1 : -1;
    }
  return sense;
}

std::optional<std::string> check_turn_wiring(const calib::RateTurn& turn, const model::ProbeType& type,
                                             const std::vector<calib::StaticPoint>& same_position,
                                             double scale_tolerance) {
  const model::NominalScales nominal = type.nominal();
  // A probe axis's gyro, and the data frame's channel that carries it when the type maps them.
  const auto channel = [&](Eigen::Index axis) -> std::string {
    const std::string name = axis == 0 ? "x" : axis == 1 ? "y" : "z";
    if (type.gyro.is_identity()) return name;
    const int c = type.gyro.channel_of(static_cast<int>(axis));
    return name + " (the frame's gyro channel " + std::to_string(c) + ", declared " +
           model::to_string(type.gyro.axis[static_cast<std::size_t>(c)]) + ")";
  };
  const Eigen::Vector3d u = model::up_vector(turn.up);
  const Eigen::Index up_axis = model::axis_index(turn.up);
  const Eigen::Vector3d g = turn.gyro_counts.cwiseQuotient(nominal.gyro);  // rad about each body axis
  // A positive azimuth turn rotates the body by −angle about its up axis (docs/conventions.md).
  const double seen = -u.dot(g);
  const std::string where = "the turn with " + model::to_string(turn.up) + " up: ";
  const std::string gyro = std::string("gyro ") + channel(up_axis) + " (the axis up, " + model::to_string(turn.up) + ")";
  Eigen::Index largest = 0;
  g.cwiseAbs().maxCoeff(&largest);
  if (largest != up_axis && std::abs(g[largest]) > 0.5 * std::abs(turn.angle))
    return where + "the stand's azimuth (axis 0) turned " + deg(turn.angle) + " deg and the probe's gyro " + channel(largest) +
           " saw " + deg(g[largest]) + " deg, " + gyro + " only " + deg(g[up_axis]) +
           " deg: the probe's channels are not mapped to its axes as the probe type declares ([probe.type]), or the probe "
           "is mounted with another axis up";
  const std::optional<int> earth = earth_rate_sense(same_position, turn.up);
  const double ratio = seen / turn.angle;
  if (ratio < -0.5) {
    const std::string what = "the stand reported a turn of " + deg(turn.angle) + " deg of its azimuth (axis 0) and the probe's " +
                             gyro + " saw it as " + deg(seen) +
                             " deg (fogcal's positive azimuth turns clockwise seen from above, docs/conventions.md)";
    if (earth && *earth < 0)
      return where + "azimuth axis (stand axis 0) reversed: " + what +
             ", and the earth rate across this position's headings turns the wrong way too, so the stand's sense is "
             "reversed, not the probe's: likely the azimuth motor and encoder wired the other way round, or a stand "
             "whose positive azimuth is counter-clockwise";
    if (earth && *earth > 0)
      return where + "probe gyro " + channel(up_axis) + " reversed: " + what +
             ", but the earth rate across this position's headings turns the right way, so the stand's sense is "
             "right: likely the probe's gyro " + channel(up_axis) + " of the opposite sign (its wiring, or a "
             "[probe.type] sign that does not match the probe)";
    return where + "azimuth axis (stand axis 0) or probe gyro " + channel(up_axis) + " reversed: " + what +
           ": likely the azimuth motor and encoder wired the other way round (or a stand whose positive azimuth is "
           "counter-clockwise), or the probe's gyro " + channel(up_axis) + " of the opposite sign; this position's "
           "headings could not tell which";
  }
  if (std::abs(ratio - 1.0) > scale_tolerance) {
    std::ostringstream s;
    s << where << gyro << " saw " << deg(seen) << " deg for the stand's " << deg(turn.angle)
      << " deg turn (ratio " << ratio << ", beyond " << scale_tolerance * 100.0 << " %): the probe's gyro scale is not "
      << "the probe type's nominal " << nominal.gyro[up_axis] << " counts per rad ([probe.type]), or the stand's azimuth "
      << "position is not in degrees of the table";
    return s.str();
  }
  if (earth && *earth < 0)
    return where + "the earth rate across this position's headings turns against the stand's azimuth, while the turn "
                   "shows the right sense on " + gyro + ": likely one of the probe's other two gyros of the opposite sign "
                   "(its wiring, or a [probe.type] sign that does not match the probe)";
  return std::nullopt;
}

std::optional<std::string> check_encoder_direction(int axis, double position_change, double counts_change) {
  if (std::abs(position_change) < 1.0 * kDeg) return std::nullopt;
  if (std::abs(counts_change + position_change) > 0.01 * std::abs(position_change)) return std::nullopt;
  return "stand axis " + std::to_string(axis) + ": its raw encoder counts went " + deg(counts_change) +
         " deg while its position went " + deg(position_change) +
         " deg: the counts run against the position (encoder channels swapped, or a counts sign other than "
         "docs/turntable-modbus.md's: counts increase with the position)";
}

}  // namespace fogcal::bench
