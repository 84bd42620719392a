// Bad input through the command line (docs/errors.md): every one gets one line naming the file or
// source and what is wrong, exit 2, and nothing written. Also what fogcal says when the bench
// cannot be reached (exit 3, logged) and how `fogcal runs` shows a run that was killed.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/points_csv.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/sim/in_process_bench.hpp"
#include "fogcal_cli.hpp"
#include "temp_dir.hpp"

namespace fogcal {
namespace {

namespace fs = std::filesystem;
using test::run_fogcal;

const std::string kSource = FOGCAL_SOURCE_DIR;

class CliInput : public ::testing::Test {
 protected:
  static std::string slurp(const std::string& p) { return test::read_file(p); }
  std::string path(const std::string& name) const { return tmp_.file(name); }
  std::string file(const std::string& name, const std::string& text) const { return tmp_.write(name, text); }
  std::vector<std::string> listing() const { return tmp_.names(); }
  std::string bench_with(const std::string& from, const std::string& to, const std::string& base = "sim.toml") const {
    std::string text = slurp(kSource + "/benches/" + base);
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    return file("bench.toml", text);
  }
  /// `fogcal ARGS` is refused: exit 2, one line on stderr equal to (or, with `prefix`, starting
  /// with) `expected`, and nothing new in the directory.
  void expect_refused(const std::string& args, const std::string& expected, bool prefix = false) {
    const auto before = listing();
    const test::CliResult r = run_fogcal(args + " 2>&1 >/dev/null");
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.out;
    ASSERT_FALSE(r.out.empty()) << args;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    const std::string line = r.out.substr(0, r.out.size() - 1);
    if (prefix)
      EXPECT_EQ(line.rfind(expected, 0), 0u) << "got: " << line;
    else
      EXPECT_EQ(line, expected);
    EXPECT_EQ(listing(), before) << args;
  }
  std::string run_args(const std::string& bench = kSource + "/benches/sim.toml") const {
    return "run --bench " + bench + " --plan " + kSource + "/plans/six-position-24.toml --store " + store_ +
           " --operator auto";
  }

  test::TempDir tmp_{"fogcal-cli-input"};
  const fs::path& dir_ = tmp_.dir();
  std::string store_ = path("runs.db");
};

TEST_F(CliInput, UnknownOptionsAndSubcommandsAreNamedWithTheNearestValidOne) {
  expect_refused("run --bnech x --plan y --store z", "fogcal run: unknown option '--bnech'; did you mean '--bench'? (fogcal run --help)");
  expect_refused("sovle --points x", "fogcal: unknown subcommand 'sovle'; did you mean 'solve'? (subcommands: simulate, "
                                     "allan, runs, points, solve, run, export, inspect, upload, verify, report, plan) (fogcal --help)");
  expect_refused("", "fogcal: a subcommand is required: one of simulate, allan, runs, points, solve, run, export, "
                     "inspect, upload, verify, report, plan (fogcal --help)");
  expect_refused("plan", "fogcal plan: a subcommand is required: one of time, predict, optimize (fogcal plan --help)");
  expect_refused("plan tmie --bench x", "fogcal plan: unknown subcommand 'tmie'; did you mean 'time'? (subcommands: time, "
                                        "predict, optimize) (fogcal plan --help)");
  expect_refused("runs", "fogcal runs: --store is required (fogcal runs --help)");                   // CLI11's 106
  expect_refused("runs --store x y", "fogcal runs: unexpected argument 'y' (fogcal runs --help)");    // CLI11's 109
  expect_refused("run --bench b --store s --operator robot", "fogcal run: --operator: robot not in {console,auto} (fogcal run --help)");
  const test::CliResult help = run_fogcal("run --help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--sim-control"), std::string::npos);
}

TEST_F(CliInput, RunChecksEverythingBeforeWritingAnything) {
  const std::string bad_port = bench_with("uri = \"tcp://127.0.0.1:1502\"", "uri = \"tcp://127.0.0.1:99999\"");
  expect_refused(run_args(bad_port), "fogcal: " + bad_port + ":16: turntable.uri: 'tcp://127.0.0.1:99999': port: must be a "
                                     "number from 1 to 65535, got '99999'");
  expect_refused(run_args() + " --turntable tcp://127.0.0.1:12ab",
                 "fogcal: --turntable: 'tcp://127.0.0.1:12ab': port: must be a number from 1 to 65535, got '12ab'");
  expect_refused(run_args() + " --probe rtu:///dev/ttyS0",
                 "fogcal: --probe: 'rtu:///dev/ttyS0': scheme: rtu:// is the stand's Modbus line; the probe is tcp:// or "
                 "serial://");
  const std::string single = kSource + "/benches/sim-single-axis.toml";
  expect_refused(run_args(single), "fogcal: --operator auto on a single-axis table (" + single +
                                       ") flips the fixture through fogcal-sim's control port: give --sim-control HOST:PORT");
  expect_refused("run --bench " + single + " --plan " + kSource + "/plans/six-position-24.toml --store " + store_ +
                     " < /dev/null",
                 "fogcal: --operator console on a single-axis table (" + single + ") asks for each flip on standard "
                 "input, which is closed or at its end; run from a terminal (or --operator auto with fogcal-sim)");
  expect_refused(run_args() + " --run 2", "fogcal: --run 2 needs --resume (a new run gets the next id)");
  expect_refused("run --bench " + kSource + "/benches/sim.toml --store " + store_ + " --resume",
                 "fogcal: " + store_ + ": no such run store: nothing to resume");
}

// A plan's size is checked when it is read, by run as by simulate.
TEST_F(CliInput, APlanTooLargeIsRefusedByRunAndSimulate) {
  std::string text = "[plan]\nname = \"huge\"\ndwell_frames = 5\n[[position]]\nup = \"+X\"\nheadings_deg = [";
  for (int h = 0; h < 20000; ++h) text += (h ? ", " : "") + std::to_string(h % 360);
  const std::string plan = file("huge.toml", text + "]\n");
  const std::string expected = "fogcal: " + plan + ":6: position[0].headings_deg: 20000 headings; a position has at "
                               "most 72 (one every 5°)";
  expect_refused("simulate --plan " + plan, expected);
  expect_refused("run --bench " + kSource + "/benches/sim.toml --plan " + plan + " --store " + store_ + " --operator auto",
                 expected);
}

// A stand nobody answers for: exit 3, the link named with what to do, a line in STORE.log; no
// run (and no store) begun.
TEST_F(CliInput, AStandThatCannotBeReachedIsNamedAndLogged) {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);  // a port nothing listens on
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t len = sizeof a;
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(s);
  const std::string port = std::to_string(ntohs(a.sin_port));
  const std::string bench = bench_with("reconnect_attempts = 8", "reconnect_attempts = 1");
  const test::CliResult r = run_fogcal(run_args(bench) + " --turntable tcp://127.0.0.1:" + port + " 2>&1");
  EXPECT_EQ(r.exit_code, 3) << r.out;
  const std::string expected = "cannot reach the stand at tcp://127.0.0.1:" + port + " (the command line's link): ";
  EXPECT_NE(r.out.find(expected), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("fogcal-sim chooses its ports when it starts and prints them: give them with --turntable and "
                       "--probe"),
            std::string::npos)
      << r.out;
  EXPECT_NE(slurp(store_ + ".log").find(expected), std::string::npos);
  EXPECT_FALSE(fs::exists(store_));
}

TEST_F(CliInput, ARunKilledWhileRunningIsShownAsInterrupted) {
  {
    auto store = bench::RunStore::open(store_);
    bench::RunHeader h;
    h.plan_text = "x";
    h.step_count = 3;
    store->begin_run(h);  // status running, and no fogcal run holds the lock: killed
    h.status = bench::RunStatus::Held;
    store->begin_run(h);
  }
  const test::CliResult table = run_fogcal("runs --store " + store_);
  EXPECT_EQ(table.exit_code, 0);
  EXPECT_NE(table.out.find("interrupted"), std::string::npos) << table.out;
  const test::CliResult json = run_fogcal("runs --store " + store_ + " --json");
  ASSERT_EQ(json.exit_code, 0);
  const auto j = nlohmann::json::parse(json.out);
  EXPECT_EQ(j["runs"][0]["status"], "interrupted");
  EXPECT_EQ(j["runs"][1]["status"], "held");
}

// ---------------------------------------------------------------- points CSV in and out

class CliPoints : public CliInput {
 protected:
  void SetUp() override {
    CliInput::SetUp();
    sim::WorldOptions o;
    o.seed = 3;
    o.noise = sim::NoisePreset::None;
    sim::World w(sim::random_world(o));
    obs_ = sim::run_plan(w, bench::load_plan(kSource + "/plans/six-position-24.toml"));
    bench::save_points_csv(path("points.csv"), obs_);
    csv_ = slurp(path("points.csv"));
  }
  /// points.csv with the first occurrence of `from` after `after` replaced by `to`.
  std::string csv_with(const std::string& after, const std::string& from, const std::string& to) {
    std::string t = csv_;
    const std::size_t at = t.find(from, t.find(after));
    EXPECT_NE(at, std::string::npos);
    t.replace(at, from.size(), to);
    return file("bad.csv", t);
  }
  calib::Observations obs_;
  std::string csv_;
};

TEST_F(CliPoints, ValuesThatAreNotMeasurementsAreRefusedBeforeTheSolver) {
  EXPECT_EQ(run_fogcal("solve --method closed-form --points " + path("points.csv")).exit_code, 0);
  const std::string lat = csv_with("# latitude_deg,", "# latitude_deg,", "# latitude_deg,999#");
  std::string t = slurp(lat);
  t.replace(t.find("999#"), t.find('\n', t.find("999#")) - t.find("999#"), "999");
  std::ofstream(lat) << t;
  expect_refused("solve --points " + lat, "fogcal: " + lat + ":2: latitude_deg: 999 is outside -90 to 90");
  // The first static row's (line 8) accel_x (the 7th field) as 1e308: refused by its range, not a
  // Ceres failure.
  std::istringstream in(csv_);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  std::string row = lines[7];
  std::size_t at = 0;
  for (int k = 0; k < 6; ++k) at = row.find(',', at) + 1;
  row.replace(at, row.find(',', at) - at, "1e308");
  std::string huge;
  for (std::size_t k = 0; k < lines.size(); ++k) huge += (k == 7 ? row : lines[k]) + "\n";
  const std::string file_1e308 = file("huge.csv", huge);
  expect_refused("solve --points " + file_1e308, "fogcal: " + file_1e308 + ":8: accel_x_counts_per_s: 1e308 is outside ", true);
  // A row twice.
  std::string twice = csv_ + lines[7] + "\n";
  const std::string file_twice = file("twice.csv", twice);
  expect_refused("solve --points " + file_twice, "fogcal: " + file_twice + ":" + std::to_string(lines.size() + 1) +
                                                     ": row: the same static row as line 8 (an identical row is not an "
                                                     "independent observation)");
}

TEST_F(CliPoints, TheClosedFormRefusesHeadingsThatDoNotCancel) {
  calib::Observations three = obs_;
  three.points.erase(three.points.begin() + 3);  // +X up's fourth heading
  bench::save_points_csv(path("three.csv"), three);
  const std::string f = path("three.csv");
  expect_refused("solve --points " + f + " --method closed-form",
                 "fogcal: " + f + ": cannot solve: closed form: +X up has the headings 0, 90, 180°, which do not cancel "
                                  "the horizontal earth rate (eq 31 needs headings evenly spread round the circle, e.g. "
                                  "0, 90, 180, 270°)");
}

TEST_F(CliPoints, PointsOutputNeverReplacesWhatIsNotARegularFile) {
  {
    auto store = bench::RunStore::open(store_);
    bench::RunHeader h;
    h.plan_text = "x";
    h.step_count = 0;
    h.site = obs_.site;
    store->begin_run(h);
  }
  const std::string target = file("target.csv", "precious\n");
  fs::create_symlink(target, path("link.csv"));
  expect_refused("points --store " + store_ + " --csv " + path("link.csv"),
                 "fogcal: " + path("link.csv") + ": is a symbolic link, not a regular file; refusing to replace it");
  ASSERT_EQ(::mkfifo(path("fifo.csv").c_str(), 0644), 0);
  expect_refused("points --store " + store_ + " --csv " + path("fifo.csv"),
                 "fogcal: " + path("fifo.csv") + ": is a FIFO, not a regular file; refusing to replace it");
  expect_refused("points --store " + store_ + " --csv " + dir_.string(),
                 "fogcal: " + dir_.string() + ": is a directory, not a regular file; refusing to replace it");
  expect_refused("points --store " + store_ + " --csv /dev/full",
                 "fogcal: /dev/full: is a character device, not a regular file; refusing to replace it");
  EXPECT_EQ(slurp(target), "precious\n");
  EXPECT_EQ(run_fogcal("points --store " + store_ + " --csv " + target).exit_code, 0);
  EXPECT_EQ(slurp(target).rfind("# fogcal-points,2\n", 0), 0u);
  for (const auto& name : listing()) EXPECT_EQ(name.find(".tmp."), std::string::npos) << name;
}

}  // namespace
}  // namespace fogcal
