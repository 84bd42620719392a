// Points CSV: exact round trip of random observations, the format as a spreadsheet sees it,
// one-line errors naming file, line and column.
#include <gtest/gtest.h>

#include <bit>
#include <random>
#include <sstream>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/points_csv.hpp"

using namespace fogcal;

namespace {

double random_double(std::mt19937_64& rng) {  // every mantissa bit random, magnitudes 2^-30..2^30
  const std::uint64_t sign = (rng() & 1) << 63;
  const std::uint64_t exponent = static_cast<std::uint64_t>(1023 - 30 + static_cast<int>(rng() % 61)) << 52;
  return std::bit_cast<double>(sign | exponent | (rng() & 0x000FFFFFFFFFFFFFull));
}
Eigen::Vector3d random_vector(std::mt19937_64& rng) { return {random_double(rng), random_double(rng), random_double(rng)}; }
std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

calib::Observations random_observations(std::mt19937_64& rng, bool surveyed) {
  calib::Observations o;
  o.site.latitude = random_double(rng);
  o.site.height = random_double(rng);
  if (surveyed) o.site.surveyed_gravity = std::abs(random_double(rng));
  o.nominal.accel = std::abs(random_double(rng));
  o.nominal.gyro = std::abs(random_double(rng));
  for (int k = 0; k < 30; ++k) {
    calib::StaticPoint p;
    p.up = static_cast<model::UpAxis>(rng() % 6);
    p.heading = random_double(rng);
    p.encoder = {random_double(rng), random_double(rng), random_double(rng)};
    p.accel_rate = random_vector(rng);
    p.gyro_rate = random_vector(rng);
    p.accel_spread = random_vector(rng);
    p.gyro_spread = random_vector(rng);
    p.samples = rng();
    p.duration = random_double(rng);
    p.start_time = random_double(rng);
    p.temperature = random_double(rng);
    o.points.push_back(p);
  }
  for (int k = 0; k < 12; ++k) {
    calib::RateTurn t;
    t.up = static_cast<model::UpAxis>(rng() % 6);
    t.angle = random_double(rng);
    t.duration = random_double(rng);
    t.encoder = {random_double(rng), random_double(rng), random_double(rng)};
    t.motion_start = random_double(rng);
    t.peak_rate = random_double(rng);
    t.accel = random_double(rng);
    t.gyro_counts = random_vector(rng);
    t.accel_counts = random_vector(rng);
    t.samples = rng() % 1000000;
    t.start_time = random_double(rng);
    o.turns.push_back(t);
  }
  return o;
}

std::vector<std::uint64_t> all_bits(const calib::Observations& o) {
  std::vector<std::uint64_t> b = {bits(o.site.latitude), bits(o.site.height),
                                  o.site.surveyed_gravity ? bits(*o.site.surveyed_gravity) : 0xFFFFFFFFFFFFFFFFull,
                                  bits(o.nominal.accel), bits(o.nominal.gyro)};
  const auto v = [&](const Eigen::Vector3d& x) {
    for (int k = 0; k < 3; ++k) b.push_back(bits(x[k]));
  };
  for (const auto& p : o.points) {
    b.insert(b.end(), {static_cast<std::uint64_t>(p.up), bits(p.heading), bits(p.encoder.azimuth),
                       bits(p.encoder.inclination), bits(p.encoder.toolface), p.samples, bits(p.duration),
                       bits(p.start_time), bits(p.temperature)});
    v(p.accel_rate), v(p.gyro_rate), v(p.accel_spread), v(p.gyro_spread);
  }
  for (const auto& t : o.turns) {
    b.insert(b.end(), {static_cast<std::uint64_t>(t.up), bits(t.angle), bits(t.duration), bits(t.encoder.azimuth),
                       bits(t.encoder.inclination), bits(t.encoder.toolface), bits(t.motion_start),
                       bits(t.peak_rate), bits(t.accel), t.samples, bits(t.start_time)});
    v(t.gyro_counts), v(t.accel_counts);
  }
  return b;
}

std::string csv_of(const calib::Observations& o) {
  std::ostringstream s;
  bench::write_points_csv(s, o);
  return s.str();
}

calib::Observations parse(const std::string& text) {
  std::istringstream in(text);
  return bench::parse_points_csv(in, "pts.csv");
}

std::string error_of(const std::string& text) {
  try {
    parse(text);
  } catch (const bench::InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

TEST(PointsCsv, RandomObservationsRoundTripBitForBit) {
  std::mt19937_64 rng(2024);
  for (int trial = 0; trial < 20; ++trial) {
    const auto o = random_observations(rng, trial % 2 == 0);
    const auto back = parse(csv_of(o));
    ASSERT_EQ(back.points.size(), o.points.size());
    ASSERT_EQ(back.turns.size(), o.turns.size());
    EXPECT_EQ(all_bits(back), all_bits(o)) << "trial " << trial;
  }
}

TEST(PointsCsv, DegreesAreExactForEveryDouble) {  // the long double path, on a dense sample of angles
  std::mt19937_64 rng(1);
  calib::Observations o;
  for (int k = 0; k < 20000; ++k) {
    calib::RateTurn t;
    t.angle = std::bit_cast<double>(rng() & 0x7FEFFFFFFFFFFFFFull) * ((k % 2) ? -1.0 : 1.0);  // any finite double
    t.peak_rate = std::ldexp(std::uniform_real_distribution<double>(0.5, 1.0)(rng), -(k % 40));
    o.turns.push_back(t);
  }
  const auto back = parse(csv_of(o));
  for (std::size_t k = 0; k < o.turns.size(); ++k) {
    ASSERT_EQ(bits(back.turns[k].angle), bits(o.turns[k].angle)) << o.turns[k].angle;
    ASSERT_EQ(bits(back.turns[k].peak_rate), bits(o.turns[k].peak_rate)) << o.turns[k].peak_rate;
  }
}

TEST(PointsCsv, LayoutForSpreadsheets) {
  calib::Observations o;
  o.site.latitude = 30.0 * 3.14159265358979323846 / 180.0;
  calib::StaticPoint p;
  p.up = model::UpAxis::MinusY;
  p.samples = 600;
  o.points.push_back(p);
  calib::RateTurn t;
  t.up = model::UpAxis::PlusZ;
  t.samples = 431;
  o.turns.push_back(t);
  const std::string csv = csv_of(o);
  std::istringstream in(csv);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 9u);
  EXPECT_EQ(lines[0], "# fogcal-points,1");
  ASSERT_TRUE(lines[1].starts_with("# latitude_deg,"));
  EXPECT_NEAR(std::stod(lines[1].substr(15)), 30.0, 1e-12);  // degrees, shortest exact text
  EXPECT_LE(lines[1].size(), 15u + 21u);
  EXPECT_EQ(lines[3], "# gravity_m_per_s2,normal");
  EXPECT_EQ(lines[6].substr(0, 68), "kind,up,heading_deg,azimuth_deg,inclination_deg,toolface_deg,accel_x");
  EXPECT_NE(lines[6].find(",gyro_spread_z_counts_per_s,samples,duration_s,start_time_s,temperature_degC,turn_angle_deg,"
                          "gyro_x_counts,"),
            std::string::npos);
  EXPECT_TRUE(lines[6].ends_with(",motion_start_s,peak_rate_deg_per_s,accel_deg_per_s2"));
  EXPECT_TRUE(lines[7].starts_with("static,-Y,0,0,0,0,")) << lines[7];
  EXPECT_TRUE(lines[7].ends_with(",,,,,,,,,,")) << lines[7];  // the ten turn columns empty
  EXPECT_TRUE(lines[8].starts_with("turn,+Z,,0,0,0,,")) << lines[8];
  // CRLF line ends and a BOM, as a spreadsheet saves it, still read.
  std::string crlf = "\xEF\xBB\xBF";
  for (const auto& l : lines) crlf += l + "\r\n";
  const auto back = parse(crlf);
  EXPECT_EQ(back.points.size(), 1u);
  EXPECT_EQ(back.turns.size(), 1u);
  EXPECT_EQ(back.turns[0].samples, 431u);
}

TEST(PointsCsv, ErrorsNameFileLineAndColumn) {
  calib::Observations o;
  o.points.resize(2);
  o.turns.resize(1);
  const std::string good = csv_of(o);
  const auto replace_line = [&](int n, const std::string& with) {
    std::istringstream in(good);
    std::string out, line;
    for (int k = 1; std::getline(in, line); ++k) out += (k == n ? with : line) + "\n";
    return out;
  };
  const auto line_of = [&](int n) {
    std::istringstream in(good);
    std::string line;
    for (int k = 1; k <= n; ++k) std::getline(in, line);
    return line;
  };
  std::string bad_number = line_of(8);
  bad_number.replace(bad_number.find(",0,0,0,"), 7, ",0,1.5x,0,");
  EXPECT_EQ(error_of(replace_line(8, bad_number)), "pts.csv:8: azimuth_deg: '1.5x' is not a number");
  EXPECT_EQ(error_of(replace_line(9, "static,+Q" + line_of(9).substr(9))),
            "pts.csv:9: up: '+Q' is not a position (+X, -X, +Y, -Y, +Z, -Z)");
  EXPECT_EQ(error_of(replace_line(10, "spin" + line_of(10).substr(4))), "pts.csv:10: kind: 'spin' is neither static nor turn");
  EXPECT_EQ(error_of(replace_line(10, "turn,+X,1")), "pts.csv:10: row: 3 fields, the header has 32");
  EXPECT_EQ(error_of(replace_line(1, "# fogcal-points,2")), "pts.csv:1: format: unsupported format '2', this fogcal reads 1");
  EXPECT_EQ(error_of("a,b\n1,2\n"), "pts.csv:1: format: not a fogcal points CSV (expected '# fogcal-points,1' first)");
  EXPECT_EQ(error_of(replace_line(2, "# latitude,30")), "pts.csv:2: latitude: unknown key");
  std::string header = line_of(7);
  EXPECT_EQ(error_of(replace_line(7, header.substr(0, header.rfind(',')))),
            "pts.csv:7: accel_deg_per_s2: column missing");
  EXPECT_EQ(error_of(replace_line(7, header + ",remark")), "pts.csv:7: remark: unknown column");
  std::string samples_bad = line_of(8);
  EXPECT_NE(error_of(replace_line(8, samples_bad.replace(samples_bad.find(",,"), 2, ",5,"))).find("must be empty"),
            std::string::npos);
  EXPECT_EQ(error_of(""), "pts.csv:1: format: not a fogcal points CSV (empty file)");
  for (const std::string& e : {error_of(replace_line(8, bad_number)), error_of("")})
    EXPECT_EQ(e.find('\n'), std::string::npos);
}

}  // namespace
