// What leaves the bench, end to end: `fogcal solve` keeps its solution, `fogcal export` writes the
// coefficient file and image from it, the file's equations applied as written recover the truth,
// `fogcal inspect` verifies either file, `fogcal upload` stores it in fogcal-sim's probe over
// loopback (read back, Identify), and every bad file is refused by upload, inspect and the
// simulated probe with one line. docs/coefficient-file.md.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "fogcal/bench/coefficient_file.hpp"
#include "fogcal/bench/coefficient_transfer.hpp"
#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/probe_frame.hpp"
#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "fogcal_cli.hpp"
#include "sim_process.hpp"
#include "store_fixture.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
using namespace fogcal;
using namespace std::chrono_literals;

namespace {

using Result = test::CliResult;
Result fogcal_cli(const std::string& args) { return test::run_fogcal(args); }

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

std::vector<std::uint8_t> read_bytes(const std::string& path) {
  const std::string t = read_text(path);
  return {t.begin(), t.end()};
}

void write_bytes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

void reseal(std::vector<std::uint8_t>& b) {  // recompute an image's CRC-32 field (bytes 16–19)
  const std::uint32_t crc = wire::coeff::image_crc32(b);
  for (std::size_t i = 0; i < 4; ++i) b[wire::coeff::kCrcOffset + i] = static_cast<std::uint8_t>(crc >> (8 * i));
}

void expect_one_line_error(const Result& r, const std::string& starts_with, int code = 2) {
  EXPECT_EQ(r.exit_code, code) << r.out;
  EXPECT_TRUE(r.out.starts_with("fogcal: " + starts_with)) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
}

std::vector<std::string> sim_args(int seed) {
  return {"--time-scale", "50", "--noise", "none", "--seed", std::to_string(seed)};
}

std::string tcp_uri(test::SimProcess& sim) { return "tcp://" + sim.endpoints["probe_tcp"].get<std::string>(); }

// The dot files a failed or finished atomic write might leave: there must be none.
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().starts_with(".")) out.push_back(e.path().filename().string());
  return out;
}

class Delivery : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("fogcal-delivery");
    const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/six-position-24.toml";
    const std::string plan_text = read_text(plan_path);
    const std::string bench_text = read_text(FOGCAL_SOURCE_DIR "/benches/sim.toml");
    calib::Plan plan = bench::parse_plan(plan_text, plan_path);
    calib::Plan short_plan = plan;
    for (auto& st : short_plan.steps)
      if (auto* p = std::get_if<calib::StaticStep>(&st)) p->dwell_frames = 30;
    // Probe SIM-17 on a noise-free world with the default 6′ tilt and 10″ stops: the full fit is
    // exact there (docs/model.md §Full fit), so the file must recover the truth.
    sim::WorldOptions o;
    o.seed = 17;
    o.noise = sim::NoisePreset::None;
    world_ = new sim::World(sim::random_world(o));
    {
      auto store = bench::RunStore::open(file("runs.db"));
      test_fixture::fill_store(*store, *world_, short_plan, plan_text, {}, bench_text);
      o.seed = 18;
      sim::World unsolved(sim::random_world(o));
      test_fixture::fill_store(*store, unsolved, short_plan, plan_text, {}, bench_text);  // run 2, never solved
      o.seed = 19;
      sim::World partial(sim::random_world(o));
      test_fixture::fill_store(*store, partial, short_plan, plan_text, 10, bench_text);  // run 3, steps 11.. missing
    }
    {  // Run 1 of flagged.db: default noise, static point 5 carries the rates of point 13 (another position).
      auto store = bench::RunStore::open(file("flagged.db"));
      sim::WorldOptions n;
      n.seed = 31;
      sim::World world(sim::random_world(n));
      const calib::Observations clean = sim::run_plan(world, plan);
      sim::World again(sim::random_world(n));
      std::size_t point = 0;
      test_fixture::fill_store(*store, again, plan, plan_text, {}, bench_text, [&](bench::StepRecord& r) {
        if (auto* p = std::get_if<calib::StaticPoint>(&r.summary)) {
          if (point == 5) {
            p->accel_rate = clean.points[13].accel_rate;
            p->gyro_rate = clean.points[13].gyro_rate;
          }
          ++point;
        }
      });
    }
    solve_ = new Result(fogcal_cli("solve --store " + file("runs.db") + " --run 1 --json"));
    exported_ = new Result(fogcal_cli("export --store " + file("runs.db") + " --run 1 --out " + file("probe.json") +
                                      " --image " + file("probe.bin")));
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete world_;
    delete solve_;
    delete exported_;
  }
  static std::string file(const std::string& name) { return dir_->file(name); }

  static test::TempDir* dir_;
  static sim::World* world_;
  static Result* solve_;
  static Result* exported_;
};
test::TempDir* Delivery::dir_ = nullptr;
sim::World* Delivery::world_ = nullptr;
Result* Delivery::solve_ = nullptr;
Result* Delivery::exported_ = nullptr;

// ------------------------------------------------------------------ solve keeps, export writes
TEST_F(Delivery, SolveKeepsItsSolutionAndExportWritesFromIt) {
  ASSERT_EQ(solve_->exit_code, 0) << solve_->out;
  const auto s = nlohmann::json::parse(solve_->out);
  EXPECT_EQ(s["weights"], "noise model");  // the run's bench file (benches/sim.toml) has [probe.noise]
  EXPECT_EQ(s["solution_id"], 1);
  // Every parameter, stand included, named in the covariance and correlation.
  const auto& names = s["parameter_covariance"]["parameters"];
  ASSERT_EQ(names.size(), 36u);
  EXPECT_EQ(names[33], "stand.north_offset");
  EXPECT_EQ(s["parameter_covariance"]["units"][34], "arcmin");
  EXPECT_EQ(s["parameter_correlation"]["matrix"].size(), 36u);
  EXPECT_NEAR(s["parameter_correlation"]["matrix"][35][35].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(s["correlation"].size(), 33u);  // the contract's 33×33 stays
  // Residuals of every point and turn per channel, in counts and physical units.
  const auto& d = s["diagnostics"];
  ASSERT_EQ(d.size(), 24u + 6u);
  for (const auto& e : d) {
    ASSERT_EQ(e["residuals"].size(), 6u);
    const bool point = e["kind"] == "static";
    EXPECT_EQ(e["residuals"][0]["channel"], "accel.x");
    EXPECT_EQ(e["residuals"][0]["counts_unit"], point ? "counts_per_s" : "counts");
    EXPECT_EQ(e["residuals"][0]["physical_unit"], "ug");
    EXPECT_EQ(e["residuals"][5]["channel"], "gyro.z");
    EXPECT_EQ(e["residuals"][5]["physical_unit"], point ? "deg_per_h" : "arcsec");
    // Noise-free observations and an exact model: rounding only (seen ≤ 5e-8 counts of up to 1.3e7).
    for (const auto& r : e["residuals"]) EXPECT_LT(std::abs(r["counts"].get<double>()), 1e-6) << e.dump();
  }
  EXPECT_TRUE(s["stand"]["tilt_arcmin"].contains("expanded_uncertainty_k2"));
  // The table says what σ and U are and gives the stand's σ.
  const Result table = fogcal_cli("solve --store " + file("runs.db") + " --run 1");
  ASSERT_EQ(table.exit_code, 0) << table.out;
  const std::size_t header = table.out.find("coefficient ");
  ASSERT_NE(header, std::string::npos) << table.out;
  const std::string line = table.out.substr(header, table.out.find('\n', header) - header);
  EXPECT_LT(line.find(" unit "), line.find(" estimate")) << line;  // the columns of `fogcal simulate`
  EXPECT_LT(line.find(" estimate"), line.find(" pred_sigma")) << line;
  EXPECT_LT(line.find(" pred_sigma"), line.find(" U(k=2)")) << line;
  EXPECT_NE(table.out.find("stand.north_offset_deg"), std::string::npos);
  EXPECT_NE(table.out.find("(pred_sigma: 1-sigma standard uncertainty"), std::string::npos);
  EXPECT_NE(table.out.find("solution 2 saved in "), std::string::npos);

  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const auto j = nlohmann::json::parse(read_text(file("probe.json")));
  EXPECT_EQ(j["schema_version"], 1);
  EXPECT_EQ(j["probe"]["serial"], "SIM-17");
  EXPECT_EQ(j["run"]["id"], 1);
  EXPECT_EQ(j["solution"]["id"], 1);  // the latest solution when it was exported
  EXPECT_EQ(j["bench"]["name"], "fogcal-sim");
  EXPECT_EQ(j["convention"]["id"], "fogcal-conventions-1");
  EXPECT_EQ(j["site"]["gravity_source"], "WGS-84 normal gravity");
  EXPECT_EQ(j["temperature_degc"]["gyro_block"]["min"], 25.0);
  EXPECT_EQ(j["software"]["git_commit"].get<std::string>().empty(), false);
  {
    auto store = bench::RunStore::open_existing(file("runs.db"));
    EXPECT_EQ(j["run"]["plan_sha256"], store->run(1).plan_hash);
  }
  EXPECT_TRUE(j["flagged_observations"].empty());
  EXPECT_EQ(j["correlation"]["parameters"].size(), 36u);
  EXPECT_EQ(j["coefficients"][12]["name"], "gyro.x.bias");
  EXPECT_EQ(j["coefficients"][12]["si"]["unit"], "rad_per_s");
  // The image is the JSON's, generated: the same bytes as the image of the file read back.
  const bench::LoadedCoefficientFile from_json = bench::load_coefficient_file(file("probe.json"));
  EXPECT_EQ(read_bytes(file("probe.bin")), from_json.image_bytes);
  EXPECT_EQ(bench::to_hex(from_json.image.source_sha256), j["content_sha256"]);
  EXPECT_TRUE(temporaries(dir_->dir()).empty());
}

// ------------------------------------------------------------------ the file's equations
// The correction applied exactly as docs/coefficient-file.md writes it, with the numbers read from
// the JSON by this test (no fogcal code between the file and the arithmetic), to frames of the
// same simulated probe at poses and rates the calibration never saw: the true specific force and
// angular rate come back. The world is noise-free and the fit exact to ~1e-9 of its σ (σ of the
// accelerometer bias ~3 µg, of the gyro bias ~0.003 °/h, of misalignments ~1″), so what is left
// is rounding: seen ≤ 1.3e-14 m/s² and 1.0e-15 rad/s at rest; in the 20 °/s turn ≤ 9e-13 m/s²
// (the truth's 1000-midpoint mean against the simulator's 3-point Gauss–Legendre over the frame's
// 2°) and ≤ 4e-13 rad/s (1e-12 of the 0.35 rad/s rate: the rotation angle extracted from two
// attitude matrices). Bounds: 1e-10 m/s² (10 pg) and 1e-12 rad/s at rest, 1e-11 rad/s turning —
// against 5e-3 m/s² for a misalignment of 100″ left uncorrected, or 5e-7 rad/s for a bias of 0.1 °/h.
TEST_F(Delivery, ApplyingTheFilesEquationsRecoversTheTruth) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const auto j = nlohmann::json::parse(read_text(file("probe.json")));
  const auto& k = j["correction"];
  ASSERT_EQ(k["equations"].size(), 4u);
  EXPECT_EQ(k["equations"][1]["symbols"], "f = A · (n_a − k0)");
  auto vec = [](const nlohmann::json& a) { return Eigen::Vector3d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>()); };
  auto mat = [&](const nlohmann::json& a) {
    Eigen::Matrix3d m;
    for (int r = 0; r < 3; ++r) m.row(r) = vec(a[r]).transpose();
    return m;
  };
  const Eigen::Vector3d k0 = vec(k["accel_bias_counts_per_s"]);
  const Eigen::Matrix3d A = mat(k["accel_matrix_m_per_s2_per_count_per_s"]);
  const Eigen::Vector3d Kg = vec(k["gyro_scale_counts_per_rad"]);
  const Eigen::Vector3d d0 = vec(k["gyro_bias_rad_per_s"]);
  const Eigen::Matrix3d Dg = mat(k["gyro_g_sensitivity_rad_per_s_per_m_per_s2"]);
  const Eigen::Matrix3d G = mat(k["gyro_axis_matrix"]);
  sim::World& w = *world_;
  const double T = w.sample_period();
  auto correct = [&](const sim::Frame& f, Eigen::Vector3d& force, Eigen::Vector3d& rate) {
    const Eigen::Vector3d na = f.accel_counts / T, ng = f.gyro_counts / T;  // step 1
    force = A * (na - k0);                                                  // step 2
    const Eigen::Vector3d wg = ng.cwiseQuotient(Kg) - d0 - Dg * force;      // step 3
    rate = G * wg;                                                          // step 4
  };
  const Eigen::Vector3d f_n = w.config().site.specific_force_ned(), w_n = w.config().site.earth_rate();
  auto settle = [&] {
    while (w.moving()) w.next_frame();
    w.next_frame();
  };
  // At rest, at poses off the plan's: near vertical, tilted, upside down.
  const double poses[][3] = {{211, 37, 123}, {10, 90, 300}, {100, 150, 45}, {300, 0.5, 10}, {47, 179, 200}};
  for (const auto& p : poses) {
    w.move_to(sim::kAzimuth, p[0] * units::kDeg);
    w.move_to(sim::kInclination, p[1] * units::kDeg);
    w.move_to(sim::kToolface, p[2] * units::kDeg);
    settle();
    const sim::Frame f = w.next_frame();
    const Eigen::Matrix3d c_bn = w.body_to_ned().transpose();
    Eigen::Vector3d force, rate;
    correct(f, force, rate);
    EXPECT_LT((force - c_bn * f_n).norm(), 1e-10) << p[0] << " " << p[1] << " " << p[2];
    EXPECT_LT((rate - c_bn * w_n).norm(), 1e-12) << p[0] << " " << p[1] << " " << p[2];
  }
  // Turning at 20 °/s about the stand's azimuth axis, the probe inclined: the body rate is the
  // turn plus the earth rate, both seen along axes no sensor is aligned with.
  w.move_to(sim::kInclination, 60.0 * units::kDeg);
  w.move_to(sim::kToolface, 30.0 * units::kDeg);
  settle();
  w.run_at(sim::kAzimuth, 20.0 * units::kDeg, 20.0 * units::kDeg);
  for (int i = 0; i < 20; ++i) w.next_frame();  // past the 1 s ramp
  for (int i = 0; i < 5; ++i) {
    const Eigen::Matrix3d c0 = w.body_to_ned();
    const sim::Frame f = w.next_frame();
    const Eigen::Matrix3d c1 = w.body_to_ned();
    const Eigen::AngleAxisd turn(c0.transpose() * c1);  // in the body, over the frame
    const Eigen::Vector3d phi = turn.angle() * turn.axis();
    Eigen::Vector3d f_mean = Eigen::Vector3d::Zero(), w_mean = Eigen::Vector3d::Zero();
    constexpr int kN = 1000;
    for (int s = 0; s < kN; ++s) {  // the frame's mean of C_n^b(t) f_n and C_n^b(t) ω_ie
      const Eigen::Matrix3d c = c0 * Eigen::AngleAxisd(turn.angle() * (s + 0.5) / kN, turn.axis()).toRotationMatrix();
      f_mean += c.transpose() * f_n / kN;
      w_mean += c.transpose() * w_n / kN;
    }
    Eigen::Vector3d force, rate;
    correct(f, force, rate);
    EXPECT_NEAR(phi.norm() / T, 20.0 * units::kDeg, 1e-9);
    EXPECT_LT((force - f_mean).norm(), 1e-10) << i;
    EXPECT_LT((rate - (phi / T + w_mean)).norm(), 1e-11) << i;
  }
  w.stop(sim::kAzimuth, 20.0 * units::kDeg);
  settle();
}

// ------------------------------------------------------------------ export refuses
TEST_F(Delivery, ExportRefusesWhatItCannotStandBehind) {
  const std::string db = file("runs.db");
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 2 --out " + file("x.json") + " 2>&1"),
                        db + ": run 2 has no saved solution; run `fogcal solve --store " + db + " --run 2` first");
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 3 --out " + file("x.json") + " 2>&1"),
                        db + ": run 3 is incomplete: steps 11-30 of 30 not completed; nothing exported");
  EXPECT_FALSE(fs::exists(file("x.json")));
  // Targets that are not regular files.
  fs::create_symlink(file("probe.json"), file("link.json"));
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 1 --out " + file("link.json") + " 2>&1"),
                        file("link.json") + ": is a symbolic link, not a regular file; refusing to replace it");
  ASSERT_EQ(::mkfifo(file("fifo.json").c_str(), 0600), 0);
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 1 --out " + file("fifo.json") + " 2>&1"),
                        file("fifo.json") + ": is a FIFO, not a regular file; refusing to replace it");
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 1 --out " + dir_->dir().string() + " 2>&1"),
                        dir_->dir().string() + ": is a directory, not a regular file; refusing to replace it");
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 1 --out " + file("y.json") + " --image " +
                                   file("y.json") + " 2>&1"),
                        file("y.json") + ": --out and --image name the same file");
  expect_one_line_error(fogcal_cli("export --store " + db + " --run 1 --out " + file("y.json") + " --image " +
                                   file("fifo.json") + " 2>&1"),
                        file("fifo.json") + ": is a FIFO, not a regular file; refusing to replace it");
  EXPECT_FALSE(fs::exists(file("y.json")));  // the JSON is not written when the image cannot be
  EXPECT_TRUE(temporaries(dir_->dir()).empty());
  fs::remove(file("link.json"));
  fs::remove(file("fifo.json"));

  // A fit that flags a point beyond 4σ: refused, unless the operator accepts it; then it is in the file.
  const std::string flagged = file("flagged.db");
  const Result solved = fogcal_cli("solve --store " + flagged + " --json");
  ASSERT_EQ(solved.exit_code, 0) << solved.out;
  ASSERT_EQ(nlohmann::json::parse(solved.out)["reacquire"].size(), 1u) << solved.out;
  const Result refused = fogcal_cli("export --store " + flagged + " --out " + file("flagged.json") + " 2>&1");
  expect_one_line_error(refused, flagged + ": run 1: the fit (solution 1) flags static point 5 (");
  EXPECT_NE(refused.out.find("beyond 4 sigma: re-acquire, or export with --accept-flagged"), std::string::npos);
  EXPECT_FALSE(fs::exists(file("flagged.json")));
  const Result accepted = fogcal_cli("export --store " + flagged + " --out " + file("flagged.json") + " --image " +
                                     file("flagged.bin") + " --accept-flagged");
  ASSERT_EQ(accepted.exit_code, 0) << accepted.out;
  const auto j = nlohmann::json::parse(read_text(file("flagged.json")));
  ASSERT_EQ(j["flagged_observations"].size(), 1u);
  EXPECT_EQ(j["flagged_observations"][0]["index"], 5);
  EXPECT_EQ(j["flagged_accepted"], true);
  const auto img = nlohmann::json::parse(fogcal_cli("inspect --json " + file("flagged.bin")).out);
  EXPECT_EQ(img["image"]["flags"], 1);
}

// ------------------------------------------------------------------ inspect
TEST_F(Delivery, InspectVerifiesAndPrintsEitherFile) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const Result js = fogcal_cli("inspect --json " + file("probe.json"));
  const Result bs = fogcal_cli("inspect --json " + file("probe.bin"));
  ASSERT_EQ(js.exit_code, 0) << js.out;
  ASSERT_EQ(bs.exit_code, 0) << bs.out;
  const auto a = nlohmann::json::parse(js.out), b = nlohmann::json::parse(bs.out);
  EXPECT_EQ(a["kind"], "json");
  EXPECT_EQ(b["kind"], "image");
  EXPECT_EQ(a["image"], b["image"]);  // the JSON's image is the image exported
  EXPECT_EQ(b["image"]["probe_serial"], "SIM-17");
  EXPECT_EQ(b["image"]["bytes"], 424);
  EXPECT_EQ(b["image"]["source_sha256"], a["content_sha256"]);
  const Result text = fogcal_cli("inspect " + file("probe.json"));
  ASSERT_EQ(text.exit_code, 0);
  EXPECT_NE(text.out.find("(verified)"), std::string::npos);
  EXPECT_NE(text.out.find("gyro.z.misalign_y"), std::string::npos);
  EXPECT_EQ(fogcal_cli("inspect --serial SIM-17 " + file("probe.bin")).exit_code, 0);
}

// One byte changed, a truncated image, an image for another serial, a future major version: each
// refused by inspect with one line and exit code 2.
TEST_F(Delivery, InspectRefusesBadFilesWithOneLine) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const auto good = read_bytes(file("probe.bin"));
  auto changed = good;
  changed[200] ^= 0x04;
  write_bytes(file("changed.bin"), changed);
  expect_one_line_error(fogcal_cli("inspect " + file("changed.bin") + " 2>&1"),
                        file("changed.bin") + ": coefficient image CRC-32 mismatch: stored 0x");
  write_bytes(file("truncated.bin"), std::vector<std::uint8_t>(good.begin(), good.begin() + 300));
  expect_one_line_error(fogcal_cli("inspect " + file("truncated.bin") + " 2>&1"),
                        file("truncated.bin") + ": truncated coefficient image: 300 of 424 bytes");
  auto future = good;
  future[4] = 2;
  reseal(future);
  write_bytes(file("future.bin"), future);
  expect_one_line_error(fogcal_cli("inspect " + file("future.bin") + " 2>&1"),
                        file("future.bin") + ": coefficient image format 2.0 is not readable here (major version 1 only)");
  expect_one_line_error(fogcal_cli("inspect --serial SIM-18 " + file("probe.bin") + " 2>&1"),
                        file("probe.bin") + ": coefficient image is made for probe 'SIM-17', not 'SIM-18'");
  std::string json = read_text(file("probe.json"));
  const std::size_t at = json.find("\"gyro_bias_rad_per_s\": [") + 25;
  const std::size_t digit = json.find_first_of("123456789", at);
  json[digit] = json[digit] == '1' ? '2' : '1';
  std::ofstream(file("changed.json")) << json;
  expect_one_line_error(fogcal_cli("inspect " + file("changed.json") + " 2>&1"),
                        file("changed.json") + ": content_sha256 mismatch: the file states ");
  std::ofstream(file("notes.txt")) << "not a coefficient file\n";
  expect_one_line_error(fogcal_cli("inspect " + file("notes.txt") + " 2>&1"),
                        file("notes.txt") + ": neither a coefficient image (\"FGCI\" magic) nor a JSON coefficient file");
}

// ------------------------------------------------------------------ upload
TEST_F(Delivery, UploadStoresReadsBackAndTheProbeSaysWhichFileItRuns) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  test::SimProcess sim(sim_args(17));
  auto link = bench::make_probe_link(tcp_uri(sim));
  link->open();
  auto before = link->next_frame(2000ms);
  ASSERT_TRUE(before);
  EXPECT_TRUE(before->status & wire::probe::data_status::kCoefficientsInvalid);  // no file yet
  auto id = link->identify(1000ms);
  EXPECT_EQ(id.protocol_minor, 2);  // 1.2: the stored file and the probe's type
  ASSERT_TRUE(id.coefficient_file);
  ASSERT_TRUE(id.probe_type);
  EXPECT_TRUE(id.probe_type->known);
  EXPECT_FALSE(bench::type_disagreement(model::ProbeType{}, *id.probe_type));  // the simulated type
  EXPECT_FALSE(id.coefficient_file->valid);

  const Result up = fogcal_cli("upload --probe " + tcp_uri(sim) + " " + file("probe.json") + " --store " + file("runs.db"));
  ASSERT_EQ(up.exit_code, 0) << up.out;
  EXPECT_NE(up.out.find("fogcal upload: probe SIM-17 at " + tcp_uri(sim) + " now runs "), std::string::npos) << up.out;
  const auto image = read_bytes(file("probe.bin"));
  id = link->identify(1000ms);
  ASSERT_TRUE(id.coefficient_file);
  EXPECT_TRUE(id.coefficient_file->valid);
  EXPECT_EQ(id.coefficient_file->length, image.size());
  EXPECT_EQ(id.coefficient_file->crc32, wire::coeff::file_crc32(image));
  EXPECT_EQ(id.coefficient_file->image_major, 1);
  const auto j = nlohmann::json::parse(read_text(file("probe.json")));
  EXPECT_EQ(bench::to_hex(id.coefficient_file->source_sha256), j["content_sha256"]);
  EXPECT_EQ(bench::read_coefficient_file(*link, 1000ms), image);
  // Frames now say the coefficients are valid: every frame on a connection opened after the
  // commit (those `link` holds may have been queued before it).
  auto after = bench::make_probe_link(tcp_uri(sim));
  after->open();
  for (int k = 0; k < 5; ++k) {
    auto f = after->next_frame(2000ms);
    ASSERT_TRUE(f);
    EXPECT_FALSE(f->status & wire::probe::data_status::kCoefficientsInvalid) << k;
  }
  // The image itself uploads as well.
  const Result bin = fogcal_cli("upload --probe " + tcp_uri(sim) + " " + file("probe.bin") + " --store " + file("runs.db"));
  ASSERT_EQ(bin.exit_code, 0) << bin.out;
  auto store = bench::RunStore::open_existing(file("runs.db"));
  const auto uploads = store->uploads();
  ASSERT_GE(uploads.size(), 2u);
  const bench::UploadRecord& u = uploads[uploads.size() - 2];
  EXPECT_EQ(u.result, "ok");
  EXPECT_EQ(u.run, 1);
  EXPECT_EQ(u.probe_serial, "SIM-17");
  EXPECT_EQ(u.source_sha256, j["content_sha256"]);
  EXPECT_EQ(u.image_crc32, wire::coeff::file_crc32(image));
  EXPECT_EQ(u.image_sha256, bench::sha256_hex(image));
  EXPECT_EQ(u.image_bytes, image.size());
}

TEST_F(Delivery, UploadRefusesBadFilesAndSaysWhenTheProbeRefusesACommit) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const auto good = read_bytes(file("probe.bin"));
  // Another serial: the probe identifies as SIM-18.
  {
    test::SimProcess other(sim_args(18));
    const std::string uri = tcp_uri(other);
    expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("probe.json") + " --store " + file("runs.db") + " 2>&1"),
                          file("probe.json") + " is made for probe 'SIM-17', but the probe at " + uri +
                              " is 'SIM-18': not uploaded");
    auto store = bench::RunStore::open_existing(file("runs.db"));
    EXPECT_EQ(store->uploads().back().result, "refused");
    EXPECT_EQ(other.status()["coeff_file_bytes"], 0);
  }
  test::SimProcess sim(sim_args(17));
  const std::string uri = tcp_uri(sim);
  // Damaged files never reach the probe.
  auto changed = good;
  changed[300] ^= 0x10;
  write_bytes(file("up-changed.bin"), changed);
  expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("up-changed.bin") + " 2>&1"),
                        file("up-changed.bin") + ": coefficient image CRC-32 mismatch");
  write_bytes(file("up-truncated.bin"), std::vector<std::uint8_t>(good.begin(), good.end() - 1));
  expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("up-truncated.bin") + " 2>&1"),
                        file("up-truncated.bin") + ": truncated coefficient image: 423 of 424 bytes");
  auto future = good;
  future[4] = 9;
  reseal(future);
  write_bytes(file("up-future.bin"), future);
  expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("up-future.bin") + " 2>&1"),
                        file("up-future.bin") + ": coefficient image format 9.0 is not readable here");
  std::string json = read_text(file("probe.json"));
  json.replace(json.find("\"SIM-17\""), 8, "\"SIM-71\"");  // a serial "corrected" by hand
  std::ofstream(file("up-changed.json")) << json;
  expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("up-changed.json") + " 2>&1"),
                        file("up-changed.json") + ": content_sha256 mismatch");
  EXPECT_EQ(sim.status()["coeff_file_bytes"], 0);

  // A good file first; then a different one (a later solution of the same run) whose transfer
  // the probe receives damaged: the commit is refused and the first file stays.
  ASSERT_EQ(fogcal_cli("upload --probe " + uri + " " + file("probe.bin")).exit_code, 0);
  ASSERT_EQ(fogcal_cli("solve --store " + file("runs.db") + " --run 1").exit_code, 0);
  ASSERT_EQ(fogcal_cli("export --store " + file("runs.db") + " --run 1 --out " + file("later.json")).exit_code, 0);
  ASSERT_EQ(sim.control("coeff-corrupt-write 1"), "ok");
  expect_one_line_error(fogcal_cli("upload --probe " + uri + " " + file("later.json") + " --store " + file("runs.db") + " 2>&1"),
                        uri + ": the probe refused the commit (BadCrc: the bytes it received differ from the file); "
                              "its stored coefficient file is unchanged",
                        1);
  auto link = bench::make_probe_link(uri);
  link->open();
  EXPECT_EQ(bench::read_coefficient_file(*link, 1000ms), good);
  auto store = bench::RunStore::open_existing(file("runs.db"));
  EXPECT_EQ(store->uploads().back().result, "refused");
  // Uploaded again, it goes through.
  ASSERT_EQ(fogcal_cli("upload --probe " + uri + " " + file("later.json")).exit_code, 0);
  EXPECT_EQ(bench::read_coefficient_file(*link, 1000ms), bench::load_coefficient_file(file("later.json")).image_bytes);
}

// The simulated probe checks what it is asked to commit with the same decoder: a changed byte, a
// truncated image, an image for another serial and a future major are refused with BadValue (the
// transfer itself was intact: the commit's CRC-32 matches), a wrong commit CRC with BadCrc; the
// stored file stays, and the frames keep saying whether the coefficients are valid.
TEST_F(Delivery, TheSimulatedProbeRefusesBadImages) {
  ASSERT_EQ(exported_->exit_code, 0) << exported_->out;
  const auto good = read_bytes(file("probe.bin"));
  test::SimProcess sim(sim_args(17));
  auto link = bench::make_probe_link(tcp_uri(sim));
  link->open();
  auto refused_with = [&](const std::vector<std::uint8_t>& image) {
    bench::stage_coefficient_file(*link, image, 1000ms);
    try {
      bench::commit_coefficient_file(*link, image, 1000ms);
    } catch (const bench::ProbeLinkError& e) {
      return e.result().value_or(wire::probe::Result::Ok);
    }
    return wire::probe::Result::Ok;
  };
  auto changed = good;
  changed[250] ^= 0x01;
  auto truncated = std::vector<std::uint8_t>(good.begin(), good.begin() + 400);
  bench::CoefficientFile other = bench::load_coefficient_file(file("probe.json")).json.value();
  other.probe_serial = "SIM-18";
  const auto other_serial = bench::encode_image(other);
  auto future = good;
  future[5] = 1;  // major 257
  reseal(future);
  for (int round = 0; round < 2; ++round) {  // without a stored file, then with one
    EXPECT_EQ(refused_with(changed), wire::probe::Result::BadValue);
    EXPECT_EQ(refused_with(truncated), wire::probe::Result::BadValue);
    EXPECT_EQ(refused_with(other_serial), wire::probe::Result::BadValue);
    EXPECT_EQ(refused_with(future), wire::probe::Result::BadValue);
    bench::stage_coefficient_file(*link, good, 1000ms);
    try {
      link->coeff_commit(static_cast<std::uint32_t>(good.size()), wire::coeff::file_crc32(good) ^ 1u, 1000ms);
      ADD_FAILURE() << "a wrong CRC committed";
    } catch (const bench::ProbeLinkError& e) {
      EXPECT_EQ(e.result(), wire::probe::Result::BadCrc);
    }
    const auto status = sim.status();
    EXPECT_EQ(status["coeff_valid"], round == 1);
    EXPECT_EQ(status["coeff_file_bytes"], round == 1 ? good.size() : 0u);
    EXPECT_EQ(bench::read_coefficient_file(*link, 1000ms), round == 1 ? good : std::vector<std::uint8_t>{});
    const auto id = link->identify(1000ms);
    EXPECT_EQ(id.coefficient_file->valid, round == 1);
    if (round == 0) {
      EXPECT_EQ(status["coeff_refused"], 4);
      EXPECT_EQ(status["coeff_last_refusal"], "coefficient image format 257.0 is not readable here (major version 1 only)");
      bench::write_coefficient_file(*link, good, 1000ms);  // a good one is taken
    }
  }
}

}  // namespace
