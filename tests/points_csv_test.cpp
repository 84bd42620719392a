// Points CSV: exact round trip of random observations, the format as a spreadsheet sees it,
// one-line errors naming file, line and column.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/points_csv.hpp"
#include "input_error_of.hpp"

using namespace fogcal;

namespace {

/// A random double of magnitude below 2^max_exponent (and above 2^(max_exponent − 30)) with every
/// mantissa bit random; negative too unless `positive`. Within the reader's ranges when
/// 2^max_exponent is below the column's bound (docs/points-csv.md §Ranges).
double random_double(std::mt19937_64& rng, int max_exponent = 30, bool positive = false) {
  const std::uint64_t sign = positive ? 0 : (rng() & 1) << 63;
  const std::uint64_t exponent = static_cast<std::uint64_t>(1023 + max_exponent - 1 - static_cast<int>(rng() % 30)) << 52;
  return std::bit_cast<double>(sign | exponent | (rng() & 0x000FFFFFFFFFFFFFull));
}
Eigen::Vector3d random_vector(std::mt19937_64& rng, int max_exponent, bool positive = false) {
  return {random_double(rng, max_exponent, positive), random_double(rng, max_exponent, positive),
          random_double(rng, max_exponent, positive)};
}
std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

// With the default nominal scales (1e5 counts/s per g, 10 counts per arcsec) the bounds are about
// 1e6 counts/s (accelerometers, 10 g) and 4e7 counts/s (gyros, 20 rad/s): 2^19 and 2^25 are within.
calib::Observations random_observations(std::mt19937_64& rng, bool surveyed) {
  calib::Observations o;
  o.site.latitude = random_double(rng, 0);   // |L| < 1 rad
  o.site.height = random_double(rng, 9);     // |h| < 512 m
  if (surveyed) o.site.surveyed_gravity = 9.7 + random_double(rng, -4, true);
  // Per probe axis, and sometimes all three alike (written as one value).
  const bool alike = rng() % 2 == 0;
  for (int a = 0; a < 3; ++a) {
    o.nominal.accel[a] *= 1.0 + random_double(rng, -2);
    o.nominal.gyro[a] *= 1.0 + random_double(rng, -2);
  }
  if (alike) {
    o.nominal.accel.setConstant(o.nominal.accel[0]);
    o.nominal.gyro.setConstant(o.nominal.gyro[0]);
  }
  for (int k = 0; k < 30; ++k) {
    calib::StaticPoint p;
    p.up = static_cast<model::UpAxis>(rng() % 6);
    p.heading = random_double(rng, 3);
    p.encoder = {random_double(rng, 6), random_double(rng, 6), random_double(rng, 6)};
    p.accel_rate = random_vector(rng, 19);
    p.gyro_rate = random_vector(rng, 25);
    p.accel_spread = random_vector(rng, 19, true);
    p.gyro_spread = random_vector(rng, 25, true);
    p.samples = 1 + rng() % 100'000'000;
    p.duration = random_double(rng, 29, true);
    p.start_time = random_double(rng, 33, true);
    p.temperature = random_double(rng, 5);
    o.points.push_back(p);
  }
  for (int k = 0; k < 12; ++k) {
    calib::RateTurn t;
    t.up = static_cast<model::UpAxis>(rng() % 6);
    t.angle = random_double(rng, 5);
    t.duration = 4.0 + random_double(rng, 28, true);
    t.encoder = {random_double(rng, 6), random_double(rng, 6), random_double(rng, 6)};
    t.motion_start = std::ldexp(random_double(rng, 0, true), -1) * t.duration;
    t.peak_rate = random_double(rng, 4, true);
    t.accel = random_double(rng, 7, true);
    t.gyro_counts = random_vector(rng, 25);  // × a duration above 1 s: within
    t.accel_counts = random_vector(rng, 19);
    t.samples = 1 + rng() % 1000000;
    t.start_time = random_double(rng, 33, true);
    // From a generator of its own, so that the other columns' draws are those they always were;
    // every third turn NaN: not recorded (written empty).
    std::mt19937_64 temperature_rng(std::bit_cast<std::uint64_t>(t.start_time));
    if (k % 3 != 0) t.temperature = random_double(temperature_rng, 5);
    o.turns.push_back(t);
  }
  return o;
}

std::vector<std::uint64_t> all_bits(const calib::Observations& o) {
  std::vector<std::uint64_t> b = {bits(o.site.latitude), bits(o.site.height),
                                  o.site.surveyed_gravity ? bits(*o.site.surveyed_gravity) : 0xFFFFFFFFFFFFFFFFull,
                                  };
  const auto v = [&](const Eigen::Vector3d& x) {
    for (int k = 0; k < 3; ++k) b.push_back(bits(x[k]));
  };
  v(o.nominal.accel);
  v(o.nominal.gyro);
  for (const auto& p : o.points) {
    b.insert(b.end(), {static_cast<std::uint64_t>(p.up), bits(p.heading), bits(p.encoder.azimuth),
                       bits(p.encoder.inclination), bits(p.encoder.toolface), p.samples, bits(p.duration),
                       bits(p.start_time), bits(p.temperature)});
    v(p.accel_rate), v(p.gyro_rate), v(p.accel_spread), v(p.gyro_spread);
  }
  for (const auto& t : o.turns) {
    b.insert(b.end(), {static_cast<std::uint64_t>(t.up), bits(t.angle), bits(t.duration), bits(t.encoder.azimuth),
                       bits(t.encoder.inclination), bits(t.encoder.toolface), bits(t.motion_start),
                       bits(t.peak_rate), bits(t.accel), t.samples, bits(t.start_time), bits(t.temperature)});
    v(t.gyro_counts), v(t.accel_counts);
  }
  return b;
}

/// A static point and a turn as a bench records them (within every range), distinct by `k`.
calib::StaticPoint plausible_point(int k) {
  calib::StaticPoint p;
  p.samples = 600;
  p.duration = 60.0;
  p.start_time = 100.0 * k;
  p.accel_rate = {0.0, 0.0, -1e5};
  p.accel_spread = {30.0, 30.0, 30.0};
  p.gyro_spread = {5.0, 5.0, 5.0};
  p.temperature = 25.0;
  return p;
}
calib::RateTurn plausible_turn(int k) {
  calib::RateTurn t;
  t.angle = (k % 2 ? -2.0 : 2.0) * 3.14159265358979323846;
  t.duration = 43.1;
  t.motion_start = 1.0;
  t.peak_rate = 0.17;
  t.accel = 0.17;
  t.samples = 431;
  t.start_time = 1000.0 + 100.0 * k;
  return t;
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
  return test::input_error_of([&] { parse(text); }, text);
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
    // Any double the reader's range takes (non-zero, |angle| ≤ 3600°): exponents down to 2^-1074.
    do {
      t.angle = std::bit_cast<double>(rng() & 0x7FFFFFFFFFFFFFFFull) * ((k % 2) ? -1.0 : 1.0);
    } while (!(std::abs(t.angle) <= 62.0 && t.angle != 0.0));
    t.peak_rate = std::ldexp(std::uniform_real_distribution<double>(0.5, 1.0)(rng), -(k % 40));
    t.accel = 1.0;
    t.duration = 100.0;
    t.samples = 1000;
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
  calib::StaticPoint p = plausible_point(0);
  p.up = model::UpAxis::MinusY;
  o.points.push_back(p);
  calib::RateTurn t = plausible_turn(0);
  t.up = model::UpAxis::PlusZ;
  o.turns.push_back(t);
  const std::string csv = csv_of(o);
  std::istringstream in(csv);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 9u);
  EXPECT_EQ(lines[0], "# fogcal-points,2");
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
  o.points = {plausible_point(0), plausible_point(1)};
  o.turns = {plausible_turn(0)};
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
  EXPECT_EQ(error_of(replace_line(8, bad_number)), "pts.csv:8: azimuth_deg: '1.5x' is not a decimal number");
  EXPECT_EQ(error_of(replace_line(9, "static,+Q" + line_of(9).substr(9))),
            "pts.csv:9: up: '+Q' is not a position (+X, -X, +Y, -Y, +Z, -Z)");
  EXPECT_EQ(error_of(replace_line(10, "spin" + line_of(10).substr(4))), "pts.csv:10: kind: 'spin' is neither static nor turn");
  EXPECT_EQ(error_of(replace_line(10, "turn,+X,1")), "pts.csv:10: row: 3 fields, the header has 32");
  EXPECT_EQ(error_of(replace_line(1, "# fogcal-points,3")), "pts.csv:1: format: unsupported format '3', this fogcal reads 1 and 2");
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

// Format 2 keeps a turn's mean temperature (the fit over temperature evaluates its polynomials at
// it); empty is "not recorded" (NaN). A format-1 file (no turn temperature) still reads, and in it
// a turn's temperature must be empty, as format 1 said.
TEST(PointsCsv, TurnTemperatureIsKeptAndFormat1StillReads) {
  calib::Observations o;
  o.points = {plausible_point(0)};
  calib::RateTurn hot = plausible_turn(0), unknown = plausible_turn(1);
  hot.temperature = 64.987654321012345;
  o.turns = {hot, unknown};
  const std::string csv = csv_of(o);
  const auto back = parse(csv);
  ASSERT_EQ(back.turns.size(), 2u);
  EXPECT_EQ(bits(back.turns[0].temperature), bits(hot.temperature));
  EXPECT_TRUE(std::isnan(back.turns[1].temperature));
  // The same file as format 1: the turn without a temperature reads, the one with it is refused.
  std::string v1 = csv;
  v1.replace(0, std::string("# fogcal-points,2").size(), "# fogcal-points,1");
  std::istringstream in(v1);
  std::string line, without_hot;
  for (int n = 1; std::getline(in, line); ++n)
    if (n != 9) without_hot += line + "\n";
  const auto old = parse(without_hot);
  ASSERT_EQ(old.turns.size(), 1u);
  EXPECT_TRUE(std::isnan(old.turns[0].temperature));
  EXPECT_EQ(error_of(v1), "pts.csv:9: temperature_degC: must be empty in a turn row");
  // A turn's temperature has the static point's range.
  calib::Observations bad = o;
  bad.turns[0].temperature = 300.0;
  EXPECT_NE(error_of(csv_of(bad)).find("pts.csv:9: temperature_degC: 300 is outside -60 to 250"), std::string::npos)
      << error_of(csv_of(bad));
}

// What is not a measurement is refused by a range (docs/points-csv.md §Ranges) before it reaches a
// solver; the site's ranges are the bench file's.
TEST(PointsCsv, ValuesOutsideTheirPhysicalRangeAreRefused) {
  calib::Observations o;
  o.points = {plausible_point(0), plausible_point(1)};
  o.turns = {plausible_turn(0)};
  const std::string good = csv_of(o);
  ASSERT_NO_THROW(parse(good));
  const auto with_meta = [&](const std::string& key, const std::string& value) {
    std::string t = good;
    const std::size_t at = t.find("# " + key + ",");
    t.replace(at, t.find('\n', at) - at, "# " + key + "," + value);
    return t;
  };
  EXPECT_EQ(error_of(with_meta("latitude_deg", "999")), "pts.csv:2: latitude_deg: 999 is outside -90 to 90");
  EXPECT_EQ(error_of(with_meta("height_m", "1e7")), "pts.csv:3: height_m: 1e7 is outside -1000 to 10000");
  EXPECT_EQ(error_of(with_meta("gravity_m_per_s2", "98.1")),
            "pts.csv:4: gravity_m_per_s2: 98.1 is outside 9.7 to 9.9 (or 'normal')");
  EXPECT_EQ(error_of(with_meta("nominal_gyro_counts_per_rad", "1e308")),
            "pts.csv:6: nominal_gyro_counts_per_rad: must be positive, at most 1e12");
  // A column of a row: the header's index of `column` in line `n`, replaced by `value`.
  const auto with_field = [&](int n, const std::string& column, const std::string& value) {
    std::istringstream in(good);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    const auto split = [](const std::string& l) {
      std::vector<std::string> f;
      std::stringstream ss(l);
      for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
      if (!l.empty() && l.back() == ',') f.emplace_back();
      return f;
    };
    const auto header = split(lines[6]);
    auto fields = split(lines[static_cast<std::size_t>(n - 1)]);
    const auto i = static_cast<std::size_t>(std::find(header.begin(), header.end(), column) - header.begin());
    fields.at(i) = value;
    std::string row;
    for (std::size_t k = 0; k < fields.size(); ++k) row += (k ? "," : "") + fields[k];
    lines[static_cast<std::size_t>(n - 1)] = row;
    std::string out;
    for (const auto& l : lines) out += l + "\n";
    return out;
  };
  EXPECT_EQ(error_of(with_field(8, "accel_x_counts_per_s", "1e308")).rfind(
                "pts.csv:8: accel_x_counts_per_s: 1e308 is outside -997316 to 997316 (10 g at the nominal scale)", 0),
            0u)
      << error_of(with_field(8, "accel_x_counts_per_s", "1e308"));
  EXPECT_EQ(error_of(with_field(8, "gyro_spread_y_counts_per_s", "-1")).rfind("pts.csv:8: gyro_spread_y_counts_per_s: -1 is outside 0 to", 0), 0u);
  EXPECT_EQ(error_of(with_field(9, "duration_s", "0")), "pts.csv:9: duration_s: 0 must be above 0 and at most 1e+09 (seconds of probe clock)");
  EXPECT_EQ(error_of(with_field(9, "temperature_degC", "400")),
            "pts.csv:9: temperature_degC: 400 is outside -60 to 250 (degrees Celsius a probe works at)");
  EXPECT_EQ(error_of(with_field(9, "heading_deg", "1000")), "pts.csv:9: heading_deg: 1000 is outside -720 to 720 (a plan's headings)");
  EXPECT_EQ(error_of(with_field(9, "samples", "0")), "pts.csv:9: samples: 0 is outside 1 to 1e9 (frames of a step)");
  EXPECT_EQ(error_of(with_field(10, "turn_angle_deg", "0")), "pts.csv:10: turn_angle_deg: 0 must be non-zero, -3600 to 3600 (10 turns)");
  EXPECT_EQ(error_of(with_field(10, "motion_start_s", "50")), "pts.csv:10: motion_start_s: 50 is outside 0 to 43.1 (within the window)");
  EXPECT_EQ(error_of(with_field(10, "gyro_z_counts", "1e12")).rfind("pts.csv:10: gyro_z_counts: 1e12 is outside", 0), 0u);
  EXPECT_EQ(error_of(with_field(10, "peak_rate_deg_per_s", "-3")).rfind("pts.csv:10: peak_rate_deg_per_s: -3 must be above 0 and at most 1000", 0), 0u);
}

TEST(PointsCsv, OnlyDecimalNumbersAreRead) {
  calib::Observations o;
  o.points = {plausible_point(0)};
  std::string good = csv_of(o);
  for (const std::string bad : {"0x1p4", "0X10", "inf", "-infinity", "nan", "1e", "e5", ".", "+", "1.2.3", "1e+"}) {
    std::string t = good;
    const std::size_t at = t.find(",600,");  // the samples column is an integer: use temperature's
    ASSERT_NE(at, std::string::npos);
    t = good;
    const std::string temp = ",25,";
    t.replace(t.rfind(temp), temp.size(), "," + bad + ",");
    EXPECT_EQ(error_of(t), "pts.csv:8: temperature_degC: '" + bad + "' is not a decimal number") << bad;
  }
  for (const std::string ok : {"25", "+25", "25.", "25.0", ".25e2", "2.5E+1", "250e-1"}) {
    std::string t = good;
    const std::string temp = ",25,";
    t.replace(t.rfind(temp), temp.size(), "," + ok + ",");
    EXPECT_EQ(parse(t).points.at(0).temperature, 25.0) << ok;
  }
}

// The same row twice is one observation, not two: refused, naming both lines.
TEST(PointsCsv, AnIdenticalRowIsRefused) {
  calib::Observations o;
  o.points = {plausible_point(0), plausible_point(1), plausible_point(0)};
  EXPECT_EQ(error_of(csv_of(o)),
            "pts.csv:10: row: the same static row as line 8 (an identical row is not an independent observation)");
  o.points = {plausible_point(0)};
  o.turns = {plausible_turn(0), plausible_turn(0)};
  EXPECT_EQ(error_of(csv_of(o)),
            "pts.csv:10: row: the same turn row as line 9 (an identical row is not an independent observation)");
  o.turns = {plausible_turn(0), plausible_turn(1)};  // a +360° and a −360° turn: two observations
  EXPECT_EQ(parse(csv_of(o)).turns.size(), 2u);
}

// `fogcal points --csv FILE` (and every output file) is written whole or not at all, and never
// replaces what is not a regular file: a symlink, a FIFO, a device or a directory is refused, and
// no temporary stays behind.
TEST(PointsCsv, SavingReplacesOnlyARegularFileAndLeavesNoTemporary) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("fogcal-atomic-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  calib::Observations o;
  o.points = {plausible_point(0)};
  const auto refusal = [&](const std::string& path) {
    try {
      bench::save_points_csv(path, o);
    } catch (const bench::InputError& e) {
      return std::string(e.what());
    }
    return std::string("(saved)");
  };
  const auto temporaries = [&] {
    int n = 0;
    for (const auto& e : fs::directory_iterator(dir)) n += e.path().filename().string().find(".tmp.") != std::string::npos;
    return n;
  };
  const std::string target = (dir / "target.csv").string();
  std::ofstream(target) << "precious\n";
  const std::string link = (dir / "link.csv").string();
  fs::create_symlink(target, link);
  EXPECT_EQ(refusal(link), link + ": is a symbolic link, not a regular file; refusing to replace it");
  EXPECT_TRUE(fs::is_symlink(link));
  const std::string fifo = (dir / "fifo.csv").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  EXPECT_EQ(refusal(fifo), fifo + ": is a FIFO, not a regular file; refusing to replace it");  // and does not block
  EXPECT_EQ(refusal("/dev/null"), "/dev/null: is a character device, not a regular file; refusing to replace it");
  const std::string sub = (dir / "sub").string();
  fs::create_directory(sub);
  EXPECT_EQ(refusal(sub), sub + ": is a directory, not a regular file; refusing to replace it");
  EXPECT_EQ(refusal((dir / "missing" / "x.csv").string()),
            (dir / "missing" / "x.csv").string() + ": the directory " + (dir / "missing").string() + " does not exist");
  EXPECT_EQ(temporaries(), 0);
  {
    std::ifstream in(target);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line, "precious");
  }
  // A regular file is replaced; a new one is created.
  EXPECT_EQ(refusal(target), "(saved)");
  EXPECT_EQ(bench::load_points_csv(target).points.size(), 1u);
  EXPECT_EQ(refusal((dir / "new.csv").string()), "(saved)");
  EXPECT_EQ(bench::load_points_csv((dir / "new.csv").string()).points.size(), 1u);
  EXPECT_EQ(temporaries(), 0);
  fs::remove_all(dir);
}

}  // namespace
