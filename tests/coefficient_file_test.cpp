// The coefficient file (docs/coefficient-file.md): the canonical form and its hash (checked by an
// independent Python reader too), JSON ↔ image round trips of random coefficient sets, refusals of
// changed or future files, the correction against the model's inverse, and the atomic writer.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "fogcal/bench/atomic_file.hpp"
#include "fogcal/bench/coefficient_file.hpp"
#include "input_error_of.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/bench/verification.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/sim/world.hpp"
#include "fogcal/bench/json_text.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
using namespace fogcal;

namespace {

struct TempDir : test::TempDir {
  TempDir() : test::TempDir("fogcal-coeff") {}
};

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

using test::input_error_of;

// A solution as `fogcal solve` would save it, for random true coefficients and a random SPD
// covariance of 36 parameters: enough to build a file whose every number is exercised.
bench::CoefficientFileSources random_sources(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  model::NominalScales nominal;
  const model::CoefficientSet c = sim::random_coefficients(rng, nominal);
  std::normal_distribution<double> n01;
  bench::CoefficientFileSources src;
  bench::RunHeader& h = src.run;
  h.id = static_cast<std::int64_t>(1 + seed % 1000);
  h.started_at = "2024-05-01T11:00:00.123Z";
  h.probe_serial = "FOG-" + std::to_string(seed);
  h.probe_firmware = "2.3.1 \"é\"\tbuild";  // quotes, a tab, non-ASCII: the canonical strings
  h.plan_name = "six-position-24";
  h.plan_hash = bench::sha256_hex("plan " + std::to_string(seed));
  h.bench_text = read_text(FOGCAL_SOURCE_DIR "/benches/sim.toml");
  h.site.latitude = 30.67 * units::kDeg;
  h.site.height = 500.0;
  h.stand_axes = 3;
  calib::FullFitResult& f = src.solution.fit;
  const auto ev = model::engineering_values(c);
  f.coefficients = model::from_engineering_values(ev, nominal);
  const int np = 36;
  Eigen::MatrixXd a(np, np);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = n01(rng);
  f.parameter_covariance = a * a.transpose() / np + Eigen::MatrixXd::Identity(np, np) * 0.1;
  for (std::size_t i = 0; i < ev.size(); ++i) {
    const double s = std::sqrt(f.parameter_covariance(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i)));
    f.values.push_back({ev[i].name, ev[i].unit, ev[i].value, s, 2.0 * s});
    f.parameter_names.push_back(ev[i].name);
    f.parameter_units.push_back(ev[i].unit);
  }
  for (const char* p : {"stand.north_offset", "stand.tilt_north", "stand.tilt_east"}) f.parameter_names.push_back(p);
  for (const char* u : {"deg", "arcmin", "arcmin"}) f.parameter_units.push_back(u);
  f.parameter_values = Eigen::VectorXd::Random(np);
  f.stand.tilt = 0.1 * units::kDeg;
  f.stand.tilt_sigma = 1e-5;
  f.stand.tilt_direction = 1.234;
  f.stand.tilt_direction_sigma = 0.01;
  f.stand.north_offset = 4.5;
  f.stand.north_offset_sigma = 2e-5;
  f.chi2 = 150.0 + n01(rng);
  f.dof = 144 - 36;
  f.chi2_per_dof = f.chi2 / f.dof;
  f.noise_model_weights = true;
  src.solution.id = 3;
  src.solution.run = h.id;
  src.solution.solved_at = "2024-05-01T11:30:00.000Z";
  src.solution.software_version = "0.1.0";
  src.solution.git_commit = "unknown";
  src.solution.noise_source = "benches/sim.toml [probe.noise]";
  src.temperatures = {{25.0, 24.5, 25.75}, {25.25, 24.0, 26.0}, 1234};
  src.created_utc = "2024-05-01T12:00:00Z";
  return src;
}

template <std::size_t N>
void expect_same_bits(const std::array<double, N>& a, const std::array<double, N>& b, const char* what) {
  for (std::size_t i = 0; i < N; ++i)
    EXPECT_EQ(std::bit_cast<std::uint64_t>(a[i]), std::bit_cast<std::uint64_t>(b[i])) << what << "[" << i << "]";
}

void expect_same_correction(const wire::coeff::Correction& a, const wire::coeff::Correction& b) {
  bench::for_each_correction_array(
      [](const char* key, const char*, const auto& x, const auto& y) { expect_same_bits(x, y, key); }, a, b);
}

// Rewrites the hash after a deliberate change, as a forger (or a careless editor) would.
std::string with_recomputed_hash(nlohmann::json j) {
  j.erase("content_sha256");
  j["content_sha256"] = bench::sha256_hex(bench::json_text::canonical(j));
  return bench::json_text::pretty(j);
}

// ------------------------------------------------------------------ the canonical form
TEST(CoefficientFile, CanonicalFormIsTheDocumentedOne) {
  const auto j = nlohmann::json::parse(
      R"({"b": [1, 0.1, -0.0, 1e-5, 2.5e300, true, null, "é\n\u0001\"\\/"], "a": {"z": 1.0, "y": -7}, "content_sha256": "x"})");
  EXPECT_EQ(bench::json_text::canonical(j),
            R"({"a":{"y":-7,"z":1},"b":[1,0.10000000000000001,0,1.0000000000000001e-05,2.5000000000000001e+300,)"
            R"(true,null,"é\n\u0001\"\\/"],"content_sha256":"x"})");
  // The hash is over the canonical form without content_sha256.
  EXPECT_EQ(bench::canonical_coefficient_json(j.dump(), "t"),
            R"({"a":{"y":-7,"z":1},"b":[1,0.10000000000000001,0,1.0000000000000001e-05,2.5000000000000001e+300,)"
            R"(true,null,"é\n\u0001\"\\/"]})");
  // Pretty text reads back to the same canonical form (17 digits: the same doubles).
  EXPECT_EQ(bench::json_text::canonical(nlohmann::json::parse(bench::json_text::pretty(j))), bench::json_text::canonical(j));
}

// ------------------------------------------------------------------ JSON ↔ image
TEST(CoefficientFile, RandomFilesRoundTripThroughJsonAndImage) {
  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    bench::CoefficientFile file = bench::make_coefficient_file(random_sources(seed));
    const std::string text = bench::coefficient_file_json(file);
    ASSERT_EQ(file.content_sha256.size(), 64u);
    const bench::CoefficientFile back = bench::parse_coefficient_file(text, "f.json");
    EXPECT_EQ(back.content_sha256, file.content_sha256);
    EXPECT_EQ(back.probe_serial, file.probe_serial);
    EXPECT_EQ(back.probe_firmware, file.probe_firmware);
    EXPECT_EQ(back.bench_name, "fogcal-sim");
    EXPECT_EQ(back.plan_sha256, file.plan_sha256);
    EXPECT_EQ(back.run_id, file.run_id);
    EXPECT_EQ(back.solution_id, 3);
    EXPECT_EQ(back.gyro_temperature.max, 25.75);
    EXPECT_EQ(back.temperature_frames, 1234u);
    ASSERT_EQ(back.coefficients.size(), 33u);
    for (std::size_t i = 0; i < 33; ++i) {
      EXPECT_EQ(std::bit_cast<std::uint64_t>(back.coefficients[i].engineering.estimate),
                std::bit_cast<std::uint64_t>(file.coefficients[i].engineering.estimate));
      EXPECT_EQ(std::bit_cast<std::uint64_t>(back.coefficients[i].si.sigma),
                std::bit_cast<std::uint64_t>(file.coefficients[i].si.sigma));
      EXPECT_EQ(back.coefficients[i].si_unit, file.coefficients[i].si_unit);
    }
    EXPECT_EQ(back.parameter_names, file.parameter_names);
    EXPECT_EQ(back.correlation, file.correlation);
    EXPECT_EQ(back.covariance().rows(), 36);
    expect_same_correction(back.correction, file.correction);
    // The image: from the file read back equals the one from the file written; decoded, it is
    // the JSON's correction bit for bit (the image stores IEEE 754 binary64).
    const auto image = bench::encode_image(back);
    EXPECT_EQ(image, bench::encode_image(file));
    const wire::coeff::Image decoded = wire::coeff::decode(image, std::string_view(file.probe_serial));
    expect_same_correction(decoded.correction, back.correction);
    EXPECT_EQ(bench::to_hex(decoded.source_sha256), file.content_sha256);
    EXPECT_EQ(decoded.run_id, file.run_id);
    EXPECT_EQ(bench::format_utc_seconds(decoded.created_unix_s), "2024-05-01T12:00:00Z");
    EXPECT_EQ(decoded.flags, 0);
  }
}

// A calibration over temperature: the file carries the polynomials with their σ, the reference
// temperature and the calibrated range (the gyro block's over the run); read back, they are the
// same bit for bit and the image (format 1.1) carries the section computed from them. A file
// without it is unchanged (the test above), and a wrong unit is refused by name.
TEST(CoefficientFile, TemperatureModelRoundTripsThroughJsonAndImage) {
  std::mt19937_64 rng(7);
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    bench::CoefficientFileSources src = random_sources(seed);
    src.temperatures.gyro = {55.0, 23.5, 86.25};
    calib::FullFitResult& fit = src.solution.fit;
    fit.temperature_model = sim::random_temperature_model(rng);
    for (const model::TemperatureTerm& t : fit.temperature_model->terms)
      for (int k = 1; k <= t.degree(); ++k) {
        const double v = t.slopes[static_cast<std::size_t>(k - 1)];
        fit.temperature_values.push_back({model::temperature_term_name(t.coefficient, k), model::temperature_term_unit(t.coefficient, k), v,
                                          0.01 * std::abs(v), 0.02 * std::abs(v)});
      }
    bench::CoefficientFile file = bench::make_coefficient_file(src);
    ASSERT_TRUE(file.temperature);
    EXPECT_EQ(file.temperature->min_degc, 23.5);
    EXPECT_EQ(file.temperature->max_degc, 86.25);
    ASSERT_TRUE(file.correction.temperature);
    const std::string text = bench::coefficient_file_json(file);
    const bench::CoefficientFile back = bench::parse_coefficient_file(text, "t.json");
    ASSERT_TRUE(back.temperature);
    ASSERT_EQ(back.temperature->terms.size(), fit.temperature_values.size());
    for (std::size_t i = 0; i < back.temperature->terms.size(); ++i) {
      EXPECT_EQ(back.temperature->terms[i].name, fit.temperature_values[i].name);
      EXPECT_EQ(std::bit_cast<std::uint64_t>(back.temperature->terms[i].value.estimate),
                std::bit_cast<std::uint64_t>(fit.temperature_values[i].value));
      EXPECT_EQ(back.temperature->terms[i].value.sigma, fit.temperature_values[i].sigma);
    }
    ASSERT_TRUE(back.correction.temperature);
    EXPECT_EQ(*back.correction.temperature, *file.correction.temperature);
    const auto image = bench::encode_image(back);
    EXPECT_EQ(image, bench::encode_image(file));
    const wire::coeff::Image decoded = wire::coeff::decode(image, std::string_view(file.probe_serial));
    EXPECT_EQ(decoded.minor, 1);
    ASSERT_TRUE(decoded.correction.temperature);
    EXPECT_EQ(*decoded.correction.temperature, *file.correction.temperature);
    expect_same_correction(decoded.correction, file.correction);
    if (seed == 1) {
      nlohmann::json j = nlohmann::json::parse(text);
      j["temperature_model"]["terms"][0]["unit"] = "mg_per_degC";
      try {
        bench::parse_coefficient_file(with_recomputed_hash(j), "t.json");
        FAIL() << "expected a refusal";
      } catch (const bench::InputError& e) {
        EXPECT_NE(std::string(e.what()).find("t.json: temperature_model.terms[0].unit: is mg_per_degC, expected ug_per_degC"),
                  std::string::npos) << e.what();
      }
    }
  }
}

// The knowledge a verification takes from a file with a temperature model at a station's
// temperature T (bench::knowledge_at): each dependent coefficient v(T) = v0 + Σ a_k dt^k, and
// its covariance with every parameter p the sums of the file's covariances, written out here
// element by element (dt = T − T0): var v(T) = Σ_jk dt^j dt^k cov(a_j, a_k) with a_0 = v0, and
// cov(v(T), p) = Σ_k dt^k cov(a_k, p). A random SPD covariance over the 36 parameters and the
// terms; the file read back from its JSON (the correlation and σ, as fogcal verify reads it).
TEST(CoefficientFile, KnowledgeAtATemperatureCarriesThePolynomialsCovariance) {
  std::mt19937_64 rng(11);
  bench::CoefficientFileSources src = random_sources(5);
  calib::FullFitResult& fit = src.solution.fit;
  fit.temperature_model = sim::random_temperature_model(rng);
  std::vector<std::pair<int, int>> terms;  // (coefficient, power) of each term, in parameter order
  for (const model::TemperatureTerm& t : fit.temperature_model->terms)
    for (int k = 1; k <= t.degree(); ++k) {
      fit.parameter_names.push_back(model::temperature_term_name(t.coefficient, k));
      fit.parameter_units.push_back(model::temperature_term_unit(t.coefficient, k));
      terms.push_back({t.coefficient, k});
    }
  const auto np = static_cast<Eigen::Index>(fit.parameter_names.size());
  ASSERT_GT(np, 36);
  std::normal_distribution<double> n01;
  Eigen::MatrixXd a(np, np);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = n01(rng);
  fit.parameter_covariance = a * a.transpose() / static_cast<double>(np) + Eigen::MatrixXd::Identity(np, np) * 0.1;
  for (std::size_t i = 0; i < terms.size(); ++i) {
    const auto [c, k] = terms[i];
    const double sd = std::sqrt(fit.parameter_covariance(36 + static_cast<Eigen::Index>(i), 36 + static_cast<Eigen::Index>(i)));
    double v = 0.0;
    for (const model::TemperatureTerm& t : fit.temperature_model->terms)
      if (t.coefficient == c) v = t.slopes[static_cast<std::size_t>(k - 1)];
    fit.temperature_values.push_back({fit.parameter_names[36 + i], fit.parameter_units[36 + i], v, sd, 2.0 * sd});
  }
  bench::CoefficientFile made = bench::make_coefficient_file(src);
  const bench::CoefficientFile file = bench::parse_coefficient_file(bench::coefficient_file_json(made), "t.json");
  const Eigen::MatrixXd cov = file.covariance();
  const calib::CalibrationKnowledge at_reference = bench::knowledge_of(file, "t.json");

  const double reference = file.temperature->reference_degc;
  for (const double temperature : {reference, 55.0, 85.0, 10.0}) {
    const double dt = temperature - file.temperature->reference_degc;
    const calib::CalibrationKnowledge k = bench::knowledge_at(file, "t.json", temperature);
    // The rows of each coefficient in the file's parameters: a_0 = the coefficient itself, then
    // its terms with their powers.
    const auto rows_of = [&](int c) {
      std::vector<std::pair<Eigen::Index, int>> rows{{c, 0}};
      for (std::size_t i = 0; i < terms.size(); ++i)
        if (terms[i].first == c) rows.push_back({36 + static_cast<Eigen::Index>(i), terms[i].second});
      return rows;
    };
    for (int i = 0; i < calib::CalibrationKnowledge::kParameters; ++i) {
      double value = at_reference.values[i];
      for (std::size_t t = 0; t < terms.size(); ++t)
        if (terms[t].first == i) value += file.temperature->terms[t].value.estimate * std::pow(dt, terms[t].second);
      EXPECT_NEAR(k.values[i], value, 1e-12 * (1.0 + std::abs(value))) << i << " at " << temperature;
      for (int j = 0; j < calib::CalibrationKnowledge::kParameters; ++j) {
        double expected = 0.0;
        for (const auto& [ri, pi] : i < model::kCoefficientCount ? rows_of(i) : std::vector<std::pair<Eigen::Index, int>>{{i, 0}})
          for (const auto& [rj, pj] : j < model::kCoefficientCount ? rows_of(j) : std::vector<std::pair<Eigen::Index, int>>{{j, 0}})
            expected += std::pow(dt, pi) * std::pow(dt, pj) * cov(ri, rj);
        EXPECT_NEAR(k.covariance(i, j), expected, 1e-9 * std::sqrt(std::abs(k.covariance(i, i) * k.covariance(j, j))))
            << i << "," << j << " at " << temperature;
      }
    }
    if (temperature == reference) {
      EXPECT_EQ(k.covariance, at_reference.covariance);  // dt = 0: the file's own
    }
  }
}

TEST(CoefficientFile, SiValuesAreTheEngineeringValuesConverted) {
  bench::CoefficientFile file = bench::make_coefficient_file(random_sources(5));
  const model::CoefficientSet c = file.coefficient_set();
  for (const bench::FileCoefficient& k : file.coefficients) {
    if (k.name == "accel.y.bias") {
      EXPECT_EQ(k.si_unit, "m_per_s2");
      EXPECT_NEAR(k.si.estimate, c.accel.bias[1] / c.accel.scale[1], 1e-15);
    } else if (k.name == "gyro.z.scale_error") {
      EXPECT_EQ(k.si_unit, "counts_per_rad");
      EXPECT_NEAR(k.si.estimate, c.gyro.scale[2], 1e-9);
      EXPECT_NEAR(k.si.sigma, k.engineering.sigma * 1e-6 * file.nominal.gyro[2], 1e-12);
    } else if (k.name == "gyro.x.g_sens_y") {
      EXPECT_EQ(k.si_unit, "rad_per_s_per_m_per_s2");
      EXPECT_NEAR(k.si.estimate, c.gyro.g_sensitivity(0, 1), 1e-20);
    } else if (k.name == "accel.z.misalign_x") {
      EXPECT_EQ(k.si_unit, "rad");
      EXPECT_NEAR(std::sin(k.si.estimate), c.accel.axes(2, 0), 1e-15);
    }
    EXPECT_DOUBLE_EQ(k.si.expanded, 2.0 * k.si.sigma);
  }
}

// The correction the file gives is the model's inverse (docs/model.md): two implementations, the
// image's plain-array `apply` and CoefficientSet::motion, agree to rounding on random probes.
TEST(CoefficientFile, CorrectionInvertsTheSensorModel) {
  std::mt19937_64 rng(99);
  std::normal_distribution<double> n01;
  for (int k = 0; k < 200; ++k) {
    const model::CoefficientSet c = sim::random_coefficients(rng);
    const wire::coeff::Correction corr = bench::correction_of(c);
    model::BodyMotion m;
    m.specific_force = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * 6.0;  // ~1 g
    m.rate = Eigen::Vector3d(n01(rng), n01(rng), n01(rng));                  // ~1 rad/s
    const model::CountRates r = c.count_rates(m);
    const auto out = wire::coeff::apply(corr, {r.accel[0], r.accel[1], r.accel[2]}, {r.gyro[0], r.gyro[1], r.gyro[2]});
    const model::BodyMotion inv = c.motion(r);
    for (int i = 0; i < 3; ++i) {
      // Rounding: counts of ~1e6 (accelerometer) and ~1e7 (gyro) carry ~1e-16 relative error.
      EXPECT_NEAR(out.specific_force[i], m.specific_force[i], 1e-12) << k;
      EXPECT_NEAR(out.rate[i], m.rate[i], 1e-12) << k;
      EXPECT_NEAR(out.specific_force[i], inv.specific_force[i], 1e-12) << k;
      EXPECT_NEAR(out.rate[i], inv.rate[i], 1e-12) << k;
    }
  }
}

// A random probe with a random temperature model, and its inverse: at any temperature in the
// range, the image's temperature section applied by the firmware's equations
// (wire::coeff::at_temperature, apply) undoes the sensor model of the coefficients at that
// temperature (model::coefficients_at), to rounding.
TEST(CoefficientFile, TemperatureSectionInvertsTheSensorModelAtEveryTemperature) {
  std::mt19937_64 rng(98);
  std::normal_distribution<double> n01;
  std::uniform_real_distribution<double> range(-10.0, 85.0);
  for (int k = 0; k < 200; ++k) {
    const model::CoefficientSet c = sim::random_coefficients(rng);
    const model::TemperatureModel tm = sim::random_temperature_model(rng);
    wire::coeff::Correction corr = bench::correction_of(c);
    corr.temperature = bench::temperature_correction_of(c, tm, -10.0, 85.0);
    const double temperature = range(rng);
    const model::CoefficientSet at = model::coefficients_at(c, tm, temperature);
    model::BodyMotion m;
    m.specific_force = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * 6.0;
    m.rate = Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    const model::CountRates r = at.count_rates(m);
    const auto out = wire::coeff::apply(wire::coeff::at_temperature(corr, temperature), {r.accel[0], r.accel[1], r.accel[2]},
                                        {r.gyro[0], r.gyro[1], r.gyro[2]});
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(out.specific_force[i], m.specific_force[i], 1e-11) << k;
      EXPECT_NEAR(out.rate[i], m.rate[i], 1e-11) << k;
    }
    // Without the section (a 1.0 reader), the error at 85 °C is that of the polynomials: large.
    if (k == 0) {
      const model::CountRates hot = model::coefficients_at(c, tm, 85.0).count_rates(m);
      const auto stale = wire::coeff::apply(bench::correction_of(c), {hot.accel[0], hot.accel[1], hot.accel[2]},
                                            {hot.gyro[0], hot.gyro[1], hot.gyro[2]});
      EXPECT_GT((Eigen::Vector3d(stale.specific_force.data()) - m.specific_force).norm(), 100.0 * units::kMicroG);
    }
  }
  // A polynomial the image cannot carry is refused by name.
  model::TemperatureModel misalign;
  misalign.terms.push_back({model::coefficient_index("accel.x.misalign_y"), {1.0}});
  try {
    bench::temperature_correction_of(model::CoefficientSet::ideal(), misalign, 0.0, 50.0);
    FAIL() << "expected a refusal";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("accel.x.misalign_y"), std::string::npos) << e.what();
  }
}

// ------------------------------------------------------------------ refusals
TEST(CoefficientFile, ChangedContentIsRefusedRewrittenFormIsNot) {
  bench::CoefficientFile file = bench::make_coefficient_file(random_sources(8));
  const std::string text = bench::coefficient_file_json(file);
  // One digit of a coefficient changed.
  std::string changed = text;
  const std::size_t at = changed.find("\"estimate\": ", changed.find("\"gyro.x.bias\"") - 200);
  ASSERT_NE(at, std::string::npos);
  std::size_t digit = changed.find_first_of("123456789", at + 12);
  changed[digit] = changed[digit] == '9' ? '8' : static_cast<char>(changed[digit] + 1);
  const std::string e = input_error_of([&] { bench::parse_coefficient_file(changed, "f.json"); });
  EXPECT_TRUE(e.starts_with("f.json: content_sha256 mismatch: the file states ")) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos);
  // Another serial written in, the hash kept: refused too.
  std::string serial = text;
  serial.replace(serial.find(file.probe_serial), file.probe_serial.size(), "FOG-9999");
  EXPECT_TRUE(input_error_of([&] { bench::parse_coefficient_file(serial, "f.json"); }).starts_with("f.json: content_sha256 mismatch"));
  // Rewritten by another tool (other indentation, shortest numbers, members reordered): the same
  // content, accepted.
  const std::string rewritten = nlohmann::json::parse(text).dump(4);
  EXPECT_EQ(bench::parse_coefficient_file(rewritten, "f.json").content_sha256, file.content_sha256);
  // Not JSON, not an object.
  EXPECT_TRUE(input_error_of([&] { bench::parse_coefficient_file(text.substr(0, 500), "f.json"); })
                  .starts_with("f.json: not valid JSON: "));
  EXPECT_EQ(input_error_of([&] { bench::parse_coefficient_file("[1]", "f.json"); }),
            "f.json: not a JSON object (a coefficient file is one)");
  // A number past the double range (found by fuzz/coefficient_file_fuzz.cpp: nlohmann throws
  // out_of_range, not parse_error, and it escaped as an unnamed error).
  std::string huge = text;
  huge.replace(huge.find("\"estimate\": ") + 12, 1, "-7.9e962140, \"x\": 1");
  EXPECT_TRUE(input_error_of([&] { bench::parse_coefficient_file(huge, "f.json"); })
                  .starts_with("f.json: not valid JSON: number overflow parsing '-7.9e962140'"));
  // A future schema, hashed right: refused on the version.
  auto j = nlohmann::json::parse(text);
  j["schema_version"] = 2;
  EXPECT_EQ(input_error_of([&] { bench::parse_coefficient_file(with_recomputed_hash(j), "f.json"); }),
            "f.json: coefficient file schema_version 2 is newer than this fogcal reads (1)");
  // A field missing, hashed right.
  j = nlohmann::json::parse(text);
  j["run"].erase("plan_sha256");
  EXPECT_EQ(input_error_of([&] { bench::parse_coefficient_file(with_recomputed_hash(j), "f.json"); }),
            "f.json: run.plan_sha256: missing");
  // A correction that does not follow from the coefficients, hashed right.
  j = nlohmann::json::parse(text);
  j["correction"]["gyro_bias_rad_per_s"][1] = j["correction"]["gyro_bias_rad_per_s"][1].get<double>() * 1.001;
  EXPECT_EQ(input_error_of([&] { bench::parse_coefficient_file(with_recomputed_hash(j), "f.json"); }),
            "f.json: correction.gyro_bias_rad_per_s: does not follow from the coefficients (element 1)");
}

TEST(CoefficientFile, FlaggedObservationsNeedTheOperatorsConsent) {
  bench::CoefficientFileSources src = random_sources(12);
  calib::ObservationDiagnostic d;
  d.kind = calib::ObservationDiagnostic::Kind::StaticPoint;
  d.index = 5;
  d.up = model::UpAxis::MinusY;
  d.heading = 90.0 * units::kDeg;
  d.normalised = 6.25;
  d.reacquire = true;
  src.solution.fit.diagnostics.push_back(d);
  EXPECT_EQ(input_error_of([&] { bench::make_coefficient_file(src); }),
            "run " + std::to_string(src.run.id) +
                ": the fit (solution 3) flags static point 5 (-Y up, 90.00 deg) at 6.25 sigma beyond 4 sigma: "
                "re-acquire, or export with --accept-flagged");
  src.accept_flagged = true;
  bench::CoefficientFile file = bench::make_coefficient_file(src);
  const bench::CoefficientFile back = bench::parse_coefficient_file(bench::coefficient_file_json(file), "f.json");
  ASSERT_EQ(back.flagged.size(), 1u);
  EXPECT_EQ(back.flagged[0].index, 5u);
  EXPECT_EQ(back.flagged[0].up, "-Y");
  EXPECT_TRUE(back.flagged_accepted);
  EXPECT_EQ(bench::image_of(back).flags, wire::coeff::flags::kFlaggedAccepted);
}

// An independent reader: Python's json and hashlib (tests/coefficient_hash_peer.py, written from
// the page) compute the same content_sha256 for a file with awkward strings and numbers.
TEST(CoefficientFile, PythonComputesTheSameHash) {
#ifndef FOGCAL_VENV_PYTHON
  GTEST_SKIP() << "no .venv (scripts/setup creates it)";
#else
  TempDir d;
  for (std::uint64_t seed : {21u, 22u, 23u}) {
    bench::CoefficientFile file = bench::make_coefficient_file(random_sources(seed));
    std::string name("c");  // (built by appends: GCC 12 warns falsely on "c" + to_string)
    name.append(std::to_string(seed)).append(".json");
    const std::string path = d.file(name);
    bench::write_file_atomically(path, bench::coefficient_file_json(file));
    std::string cmd(FOGCAL_VENV_PYTHON);
    cmd.append(" " FOGCAL_SOURCE_DIR "/tests/coefficient_hash_peer.py ").append(path);
    FILE* p = ::popen(cmd.c_str(), "r");
    ASSERT_TRUE(p);
    char buf[128] = {};
    const std::size_t n = std::fread(buf, 1, sizeof buf - 1, p);
    const int status = ::pclose(p);
    EXPECT_EQ(std::string(buf, n), file.content_sha256 + "\n");
    EXPECT_EQ(status, 0);
  }
#endif
}

TEST(CoefficientFile, UtcTimes) {
  EXPECT_EQ(bench::parse_utc_seconds("2024-05-01T12:00:00Z"), 1714564800);
  EXPECT_EQ(bench::format_utc_seconds(1714564800), "2024-05-01T12:00:00Z");
  EXPECT_FALSE(bench::parse_utc_seconds("2024-04-31T12:00:00Z"));
  EXPECT_FALSE(bench::parse_utc_seconds("2024-05-01T12:00:00.000Z"));
  EXPECT_FALSE(bench::parse_utc_seconds("2024-05-01 12:00:00Z"));
}

// ------------------------------------------------------------------ the atomic writer
TEST(AtomicFile, WritesReplacesAndRefusesWhatIsNotARegularFile) {
  TempDir d;
  const std::string path = d.file("out.json");
  bench::write_file_atomically(path, std::string_view("first"));
  EXPECT_EQ(read_text(path), "first");
  bench::write_file_atomically(path, std::string_view("second, longer"));
  EXPECT_EQ(read_text(path), "second, longer");
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  const mode_t mask = ::umask(0);
  ::umask(mask);
  EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask);

  fs::create_symlink(path, d.file("link.json"));
  EXPECT_EQ(input_error_of([&] { bench::write_file_atomically(d.file("link.json"), std::string_view("x")); }),
            d.file("link.json") + ": is a symbolic link, not a regular file; refusing to replace it");
  ASSERT_EQ(::mkfifo(d.file("fifo").c_str(), 0600), 0);
  EXPECT_EQ(input_error_of([&] { bench::write_file_atomically(d.file("fifo"), std::string_view("x")); }),
            d.file("fifo") + ": is a FIFO, not a regular file; refusing to replace it");
  fs::create_directory(d.file("dir"));
  EXPECT_EQ(input_error_of([&] { bench::write_file_atomically(d.file("dir"), std::string_view("x")); }),
            d.file("dir") + ": is a directory, not a regular file; refusing to replace it");
  EXPECT_EQ(input_error_of([&] { bench::write_file_atomically("/dev/null", std::string_view("x")); }),
            "/dev/null: is a character device, not a regular file; refusing to replace it");
  EXPECT_EQ(input_error_of([&] { bench::write_file_atomically(d.file("no/such/dir/x.json"), std::string_view("x")); }),
            d.file("no/such/dir/x.json") + ": the directory " + d.file("no/such/dir") + " does not exist");
  EXPECT_EQ(read_text(path), "second, longer");
  EXPECT_EQ(d.names(), (std::vector<std::string>{"dir", "fifo", "link.json", "out.json"}));  // no temporary left
}

// A write that fails half-way (here: the file size limit, as a full disk would) leaves the old
// file as it was and no temporary behind.
TEST(AtomicFile, AFailedWriteLeavesTheOldFileAndNoTemporary) {
  TempDir d;
  const std::string path = d.file("out.bin");
  bench::write_file_atomically(path, std::string_view("old contents"));
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  const auto previous = ::signal(SIGXFSZ, SIG_IGN);  // EFBIG instead of the signal
  rlimit small = old;
  small.rlim_cur = 1000;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  std::string error;
  try {
    bench::write_file_atomically(path, std::string(5000, 'x'));
  } catch (const std::runtime_error& e) {
    error = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old);
  ::signal(SIGXFSZ, previous);
  EXPECT_TRUE(error.starts_with(path + ": cannot write: ")) << error;
  EXPECT_EQ(read_text(path), "old contents");
  EXPECT_EQ(d.names(), std::vector<std::string>{"out.bin"});
}

}  // namespace
