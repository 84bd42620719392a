// The fogcal command line as scripts see it: the JSON contract of `fogcal simulate`, exit codes,
// one-line errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

#include "fogcal_cli.hpp"

namespace {

using Result = fogcal::test::CliResult;
Result run(const std::string& args) { return fogcal::test::run_fogcal(args); }

const std::string kPlan = std::string(" --plan ") + FOGCAL_SOURCE_DIR "/plans/six-position-24.toml";

TEST(Simulate, JsonContract) {
  const Result r = run("simulate" + kPlan + " --noise none --seed 3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j.contains("coefficients"));
  ASSERT_EQ(j["coefficients"].size(), 33u);
  for (const auto& c : j["coefficients"]) {
    for (const char* key : {"name", "unit", "truth", "estimate"}) EXPECT_TRUE(c.contains(key)) << key;
    EXPECT_FALSE(c.contains("rms_error"));
  }
  EXPECT_EQ(j["coefficients"][0]["name"], "accel.x.bias");
  EXPECT_EQ(j["coefficients"][0]["unit"], "ug");
}

TEST(Simulate, RunsAddRmsError) {
  const Result r = run("simulate" + kPlan + " --runs 3 --dwell-frames 50 --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["runs"], 3);
  for (const auto& c : j["coefficients"]) {
    ASSERT_TRUE(c.contains("rms_error"));
    EXPECT_GT(c["rms_error"].get<double>(), 0.0) << c["name"];
  }
}

// --method full (the default) adds coverage and the stand as the fit sees it; --method closed-form
// keeps the old output. Both: a top-level coverage_k2 and, with --runs, one per coefficient.
// The full fit's top-level coverage_k2 is the fraction of the n = 33 coefficients × 20 runs = 660
// (run, coefficient) pairs whose k = 2 interval holds the truth: binomial with p = 0.9545, mean
// 630.0 and σ = √(660 · 0.9545 · 0.0455) = 5.35 pairs, so within [608.6, 651.4] pairs, i.e.
// [0.922, 0.987], at 4σ (the 500-seed table in docs/benchmarks.md gives 95.2 %).
TEST(Simulate, MethodSelectsTheSolver) {
  const Result full = run("simulate" + kPlan + " --runs 20 --dwell-frames 50 --json");
  ASSERT_EQ(full.exit_code, 0) << full.out;
  const auto f = nlohmann::json::parse(full.out);
  EXPECT_EQ(f["method"], "full");
  ASSERT_TRUE(f.contains("coverage_k2"));
  {
    constexpr double n = 33.0 * 20.0, p = 0.9545;
    const double sigma = std::sqrt(n * p * (1.0 - p)) / n;
    EXPECT_GE(f["coverage_k2"].get<double>(), p - 4.0 * sigma);
    EXPECT_LE(f["coverage_k2"].get<double>(), p + 4.0 * sigma);
  }
  for (const char* key : {"tilt_arcmin", "tilt_direction_deg", "north_offset_deg"}) {
    ASSERT_TRUE(f["stand"].contains(key)) << key;
    for (const char* k : {"truth", "estimate", "error", "sigma", "rms_error", "coverage_k2"})
      EXPECT_TRUE(f["stand"][key].contains(k)) << key << "." << k;
  }
  EXPECT_DOUBLE_EQ(f["stand"]["tilt_arcmin"]["truth"].get<double>(), 6.0);
  for (const auto& c : f["coefficients"]) {
    ASSERT_TRUE(c.contains("coverage_k2")) << c["name"];
    EXPECT_GT(c["predicted_sigma"].get<double>(), 0.0) << c["name"];
  }
  const Result closed = run("simulate" + kPlan + " --runs 2 --dwell-frames 50 --method closed-form --json");
  ASSERT_EQ(closed.exit_code, 0) << closed.out;
  const auto c = nlohmann::json::parse(closed.out);
  EXPECT_EQ(c["method"], "closed-form");
  EXPECT_FALSE(c.contains("stand"));
  EXPECT_TRUE(c.contains("coverage_k2"));
  EXPECT_NE(run("simulate" + kPlan + " --method fancy 2>&1").exit_code, 0);
}

TEST(Simulate, SameSeedSameResult) {
  const Result a = run("simulate" + kPlan + " --seed 11 --dwell-frames 50 --json");
  const Result b = run("simulate" + kPlan + " --seed 11 --dwell-frames 50 --json");
  ASSERT_EQ(a.exit_code, 0);
  EXPECT_EQ(a.out, b.out);
}

TEST(Simulate, BadPlanIsOneLineAndExitTwo) {
  const Result r = run("simulate --plan /nonexistent.toml 2>&1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "fogcal: /nonexistent.toml: cannot open plan file\n");
}

TEST(Simulate, BadNoisePresetIsRefused) {
  const Result r = run("simulate" + kPlan + " --noise loud 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("--noise"), std::string::npos) << r.out;
}

}  // namespace

namespace {

// A probe truth read from a file: the JSON `fogcal simulate --json` prints is itself a truth file,
// so another seed (another stand) with the same truth must report the same truth values.
TEST(Simulate, TruthFileRoundTrip) {
  const std::string file = testing::TempDir() + "fogcal_truth.json";
  const Result first = run("simulate" + kPlan + " --noise none --seed 7 --json > " + file);
  ASSERT_EQ(first.exit_code, 0);
  const Result again = run("simulate" + kPlan + " --noise none --seed 99 --truth " + file + " --json");
  ASSERT_EQ(again.exit_code, 0) << again.out;
  std::ifstream in(file);
  const auto a = nlohmann::json::parse(in), b = nlohmann::json::parse(again.out);
  for (std::size_t k = 0; k < a["coefficients"].size(); ++k)
    EXPECT_NEAR(a["coefficients"][k]["truth"].get<double>(), b["coefficients"][k]["truth"].get<double>(),
                1e-9 * (1.0 + std::abs(a["coefficients"][k]["truth"].get<double>())))
        << a["coefficients"][k]["name"];
}

TEST(Simulate, BadTruthFileIsOneLineAndExitTwo) {
  const std::string file = testing::TempDir() + "fogcal_bad_truth.json";
  std::ofstream(file) << R"({"coefficients": [{"name": "accel.x.bias", "unit": "mg", "truth": 1}]})";
  const Result r = run("simulate" + kPlan + " --truth " + file + " 2>&1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "fogcal: " + file + ": accel.x.bias is in mg, expected ug\n");
}

// fogcal allan: the JSON contract (taus, adev, terms; MDEV with intervals), and --taus all refused
// beyond --max-taus with a one-line error and a non-zero exit.
TEST(Allan, JsonContractAndTauLimit) {
  const std::string file = testing::TempDir() + "fogcal_cli_allan.txt";
  {
    std::ofstream f(file);
    std::uint64_t v = 1234567890;  // NBS14 generator: 2000 rates
    for (int i = 0; i < 2000; ++i) {
      f << static_cast<double>(v) / 2147483647.0 << "\n";
      v = (16807 * v) % 2147483647;
    }
  }
  const Result r = run("allan " + file + " --rate 1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  for (const char* key : {"taus", "adev", "adev_lo", "adev_hi", "edf", "mdev", "mdev_lo", "mdev_hi", "mdev_edf"}) {
    ASSERT_TRUE(j.contains(key)) << key;
    EXPECT_EQ(j[key].size(), j["taus"].size()) << key;
  }
  for (std::size_t i = 0; i < j["taus"].size(); ++i) {
    EXPECT_LT(j["mdev_lo"][i].get<double>(), j["mdev"][i].get<double>());
    EXPECT_GT(j["mdev_hi"][i].get<double>(), j["mdev"][i].get<double>());
  }
  for (const char* t : {"Q", "N", "B", "K", "R"}) EXPECT_TRUE(j["terms"].contains(t)) << t;
  EXPECT_TRUE(j["fit"].contains("scale"));
  // The Welch PSD of the rate (docs/allan.md): segments of 128 samples (the largest power of two
  // ≤ 2000/8), 50 % overlap, so (2000 − 128)/64 + 1 = 30 of them; bins k/128 Hz, k = 1 … 64. The
  // input is white, uniform on (0, 1): variance 1/12, one-sided PSD 2σ²/f_s = 1/6 (rad/s)²/Hz. Each
  // interior bin averages 30 Hann periodograms (overlap ρ² = 1/9): relative σ √((1 + 2/9·29/30)/30)
  // = 0.20; over the 62 bins k = 2 … 63 (adjacent ones correlated by 4/9, next by 1/36) the mean
  // has σ ≤ 0.20·√(1.944/62) = 0.036, so it lies within 15 % of 1/6 (4σ).
  ASSERT_TRUE(j.contains("psd"));
  const auto& psd = j["psd"];
  EXPECT_EQ(psd["segment"], 128);
  EXPECT_EQ(psd["segments"], 30);
  ASSERT_EQ(psd["frequency_hz"].size(), 64u);
  ASSERT_EQ(psd["density"].size(), 64u);
  EXPECT_DOUBLE_EQ(psd["frequency_hz"][0].get<double>(), 1.0 / 128.0);
  EXPECT_DOUBLE_EQ(psd["frequency_hz"][63].get<double>(), 0.5);
  double mean = 0.0;
  for (std::size_t k = 1; k < 63; ++k) mean += psd["density"][k].get<double>() / 62.0;
  EXPECT_NEAR(mean, 1.0 / 6.0, 0.15 / 6.0);

  const Result all = run("allan " + file + " --rate 1 --taus all --max-taus 100 2>&1");
  EXPECT_NE(all.exit_code, 0);
  EXPECT_NE(all.out.find("--taus: all gives 500 τ for 2000 samples (limit --max-taus 100)"), std::string::npos) << all.out;
  const Result ok = run("allan " + file + " --rate 1 --taus all --json");
  ASSERT_EQ(ok.exit_code, 0) << ok.out;
  EXPECT_EQ(nlohmann::json::parse(ok.out)["taus"].size(), 500u);
}

// fogcal plan (docs/plan-design.md): the predicted stand time and σ as JSON, and a plan that
// cannot determine a coefficient refused in one line naming it, exit 2.
TEST(Plan, PredictJsonAndTheRefusalOfAnUnidentifiablePlan) {
  const std::string bench = std::string(" --bench ") + FOGCAL_SOURCE_DIR "/benches/sim.toml";
  const Result ok = run("plan predict" + bench + kPlan + " --json");
  ASSERT_EQ(ok.exit_code, 0) << ok.out;
  const auto j = nlohmann::json::parse(ok.out);
  ASSERT_EQ(j["parameters"].size(), 36u);  // 33 coefficients, the north offset and the tilt's two components
  EXPECT_EQ(j["parameters"][33]["name"], "stand.north_offset");
  EXPECT_GT(j["stand_time_s"].get<double>(), 1800.0);

  const std::string path = ::testing::TempDir() + "/z-only.toml";
  std::ofstream(path) << "[plan]\nname = \"z-only\"\ndwell_frames = 100\n"
                         "[[position]]\nup = \"+Z\"\nheadings_deg = [0, 90, 180, 270]\n"
                         "[[position]]\nup = \"-Z\"\nheadings_deg = [0, 90, 180, 270]\n";
  const Result bad = run("plan predict" + bench + " --plan " + path + " 2>&1");
  EXPECT_EQ(bad.exit_code, 2) << bad.out;
  EXPECT_EQ(std::count(bad.out.begin(), bad.out.end(), '\n'), 1) << bad.out;
  EXPECT_NE(bad.out.find(path + ": the plan cannot determine "), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("scale_error"), std::string::npos) << bad.out;
}

TEST(Plan, TimeNamesTheBenchKeyItNeeds) {
  const Result r = run(std::string("plan time --bench ") + FOGCAL_SOURCE_DIR "/benches/single-axis-example.toml" + kPlan + " 2>&1");
  EXPECT_EQ(r.exit_code, 2) << r.out;
  EXPECT_NE(r.out.find("single-axis-example.toml: turntable.azimuth: the stand-time model needs rate_deg_per_s"), std::string::npos)
      << r.out;
}

}  // namespace
