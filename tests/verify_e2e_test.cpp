// What leaves the bench, end to end over loopback against fogcal-sim (`--noise default`):
// calibrate (fogcal run, solve), export, upload, verify at stations of a 3-axis stand (the
// probe's own attitude frames included), and the certificate (fogcal report). The verification
// must pass the paper's specification at every station, and the probe's attitude (its firmware's
// correction of every frame, averaged over its window) must agree with fogcal's computation from
// the same frames to the wire's rounding (docs/verification.md). The certificate is left in
// FOGCAL_CERTIFICATE_DIR for the rendering test (report_render_test, a ctest fixture).
//
// Why the specification must pass: its tolerances (inclination ±0.15°, azimuth ±1.5°) are more
// than 10 times the predicted U (k = 2) of this calibration (inclination ≈ 0.001°, azimuth
// ≈ 0.4–0.6° at 150 s a station), i.e. beyond 6σ at every station.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "e2e_harness.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal_cli.hpp"

namespace fs = std::filesystem;
using namespace fogcal;

namespace {

// 8 stations: near vertical (the gyro toolface is judged there), 10°, 60° and horizontal, at two
// azimuths; 150 s each, so that the probe's 120 s window lies wholly in the dwell.
constexpr const char* kStations = R"(
[plan]
name = "verify-e2e"
description = "Eight verification stations for the end-to-end test"
sample_rate_hz = 10.0
settle_s = 5.0
dwell_frames = 1500

[stations]
inclinations_deg = [0, 10, 60, 90]
azimuths_deg = [0, 180]
toolfaces_deg = [45]
)";

class VerifyEndToEnd : public test::EndToEnd {
 protected:
  test::CliResult fogcal(const std::string& args) { return test::run_fogcal(args); }
};

TEST_F(VerifyEndToEnd, CalibrateExportUploadVerifyAndCertify) {
  auto sim = start_sim(3, 100.0);
  const std::string probe = "tcp://" + sim->endpoints["probe_tcp"].get<std::string>();
  const std::string links = " --turntable tcp://" + sim->endpoints["modbus_tcp"].get<std::string>() + " --probe " + probe +
                            " --operator auto --sim-control " + sim->endpoints["control"].get<std::string>();
  const std::string bench = bench_file(3);

  // Calibrate: the 24-point plan at 30 s a point, and a noise record at the end (the
  // certificate's Allan deviation).
  const std::string calibration = short_plan(300);
  std::ofstream(calibration, std::ios::app) << "record = { frames = 2400, label = \"noise-z\" }\n";
  const test::CliResult run = fogcal("run --bench " + bench + " --plan " + calibration + " --store " + store_ + links + " 2>&1");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const test::CliResult solve = fogcal("solve --store " + store_ + " 2>&1");
  ASSERT_EQ(solve.exit_code, 0) << solve.out;
  const std::string json = (dir_ / "probe.json").string();
  const test::CliResult exported = fogcal("export --store " + store_ + " --out " + json + " --image " + (dir_ / "probe.bin").string() + " 2>&1");
  ASSERT_EQ(exported.exit_code, 0) << exported.out;
  const test::CliResult upload = fogcal("upload --probe " + probe + " " + json + " --store " + store_ + " 2>&1");
  ASSERT_EQ(upload.exit_code, 0) << upload.out;

  // Verify, the stations faster (the world clock only: the frames are the same).
  ASSERT_EQ(sim->control("time-scale 300"), "ok");
  const std::string plan = (dir_ / "stations.toml").string();
  std::ofstream(plan) << kStations;

  // What verify refuses, one line each, exit 2, before any run is begun.
  auto refused = [&](const std::string& args, const std::string& line) {
    const test::CliResult r = fogcal("verify " + args + " --store " + store_ + links + " 2>&1");
    EXPECT_EQ(r.exit_code, 2) << r.out;
    EXPECT_NE(r.out.find("fogcal: " + line), std::string::npos) << r.out;
    EXPECT_EQ(r.out.rfind("fogcal: "), r.out.find("fogcal: ")) << "one error line: " << r.out;
  };
  refused("--bench " + bench + " --plan " + calibration + " --coefficients " + json,
          (dir_ / "plan.toml").string() + ": a verification plan has verification stations only");
  refused("--bench " + bench + " --plan " + plan + " --coefficients " + (dir_ / "probe.bin").string(),
          (dir_ / "probe.bin").string() + ": verify needs the JSON coefficient file (its covariance gives the uncertainties), not the firmware image");
  std::string other_bench = test::slurp(bench);
  other_bench.replace(other_bench.find("name = \"fogcal-sim\""), 19, "name = \"lab-2\"");
  const std::string other = (dir_ / "lab-2.toml").string();
  std::ofstream(other) << other_bench;
  refused("--bench " + other + " --plan " + plan + " --coefficients " + json,
          json + " was calibrated on bench 'fogcal-sim' (its stand tilt and north offset), not on 'lab-2'");
  {
    const auto store = bench::RunStore::open_existing(store_);
    EXPECT_EQ(store->runs().size(), 1u) << "a refused verify begins no run";
  }
  const test::CliResult verify = fogcal("verify --bench " + bench + " --plan " + plan + " --coefficients " + json + " --store " +
                                        store_ + links + " --json 2>" + (dir_ / "verify.log").string());
  ASSERT_EQ(verify.exit_code, 0) << verify.out << test::slurp((dir_ / "verify.log").string());
  const nlohmann::json r = nlohmann::json::parse(verify.out);

  ASSERT_EQ(r["stations"].size(), 8u);
  EXPECT_TRUE(r["verdicts"]["specification"]["pass"].get<bool>()) << r["verdicts"].dump(1);
  for (const nlohmann::json& s : r["stations"]) {
    const std::string where = "station " + std::to_string(s["station"].get<int>());
    EXPECT_TRUE(s["fogcal"]["specification_pass"].get<bool>()) << where << ": " << s["fogcal"].dump(1);
    // The probe's own attitude: streamed, judged, and equal to fogcal's from the same frames.
    ASSERT_FALSE(s["probe"].is_null()) << where << ": " << s["probe_note"];
    EXPECT_TRUE(s["probe"]["specification_pass"].get<bool>()) << where << ": " << s["probe"].dump(1);
    EXPECT_LE(s["probe"]["largest_difference_udeg"].get<double>(), 0.5 + 1e-3) << where;
  }
  EXPECT_EQ(r["probe"]["stations_compared"], 8);
  EXPECT_TRUE(r["probe"]["agree_to_rounding"].get<bool>()) << r["probe"].dump(1);
  EXPECT_TRUE(r["probe"]["verdicts"]["specification"]["pass"].get<bool>());

  // Kept in the store with the file it verified.
  {
    const auto store = bench::RunStore::open_existing(store_);
    const auto v = store->verifications();
    ASSERT_EQ(v.size(), 1u);
    EXPECT_EQ(v[0].run, 2);
    EXPECT_EQ(v[0].calibration_run, 1);
    EXPECT_TRUE(v[0].specification);
    EXPECT_EQ(v[0].coefficients_sha256, nlohmann::json::parse(test::slurp(json))["content_sha256"]);
    EXPECT_EQ(nlohmann::json::parse(v[0].result)["stations"].size(), 8u);
  }

  // The certificate; bad input is one line, exit 2, and writes nothing.
  const std::string html = (dir_ / "certificate.html").string();
  const test::CliResult none = fogcal("report --store " + store_ + " --run 7 --out " + html + " 2>&1");
  EXPECT_EQ(none.exit_code, 2) << none.out;
  EXPECT_EQ(none.out, "fogcal: " + store_ + ": no run 7\n");
  EXPECT_FALSE(fs::exists(html));
  const test::CliResult report = fogcal("report --store " + store_ + " --run 2 --out " + html + " 2>&1");
  ASSERT_EQ(report.exit_code, 0) << report.out;
  const std::string text = test::slurp(html);
  EXPECT_NE(text.find("Calibration certificate"), std::string::npos);
  EXPECT_NE(text.find("SIM-11"), std::string::npos);
  for (const char* fetch : {"src=\"", "href=\"http", "url(", "@import", "<link", "<img"})  // nothing to fetch: no network
    EXPECT_EQ(text.find(fetch), std::string::npos) << "the certificate fetches something: " << fetch;
  EXPECT_EQ(text.find("<script"), std::string::npos);
  EXPECT_NE(text.find("Allan deviation of the gyros, noise record 'noise-z'"), std::string::npos);
  fs::create_directories(FOGCAL_CERTIFICATE_DIR);
  fs::copy_file(html, fs::path(FOGCAL_CERTIFICATE_DIR) / "certificate.html", fs::copy_options::overwrite_existing);
}

}  // namespace
