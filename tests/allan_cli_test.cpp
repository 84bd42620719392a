// `fogcal allan` as a user meets it: option errors (one line naming the option, exit 2), output
// files written atomically and never through a link, a FIFO or a directory, units at the edges,
// the plot, the noise type per τ, the χ² warning, one-line records.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <sstream>

#include "fogcal/model/units.hpp"
#include "fogcal_cli.hpp"

namespace {

namespace fs = std::filesystem;
using Result = fogcal::test::CliResult;
Result run(const std::string& args) { return fogcal::test::run_fogcal(args); }

class AllanCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::path(testing::TempDir()) / ("fogcal-allan-cli-" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    // White rate noise (angle random walk) in rad/s, 4096 samples at 10 Hz.
    std::mt19937_64 rng(4);
    std::normal_distribution<double> g;
    std::ofstream f(*dir_ / "rate.txt"), h(*dir_ / "rate_deg_per_h.txt"), line(*dir_ / "line.txt");
    f.precision(17);
    h.precision(17);
    line.precision(17);
    for (int i = 0; i < 4096; ++i) {
      const double y = 1e-5 + 3e-5 * g(rng);
      f << y << "\n";
      h << y / fogcal::units::kDegPerHour << "\n";
      line << (i ? ", " : "") << y;
    }
    line << "\n";
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string file(const std::string& name) { return (*dir_ / name).string(); }
  static nlohmann::json json(const std::string& args) {
    const Result r = run("allan " + args + " --json");
    EXPECT_EQ(r.exit_code, 0) << r.out;
    return nlohmann::json::parse(r.out);
  }
  static std::string read(const std::string& path) {
    std::ifstream f(path);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  static fs::path* dir_;
};
fs::path* AllanCli::dir_ = nullptr;

// Each bad option value: exit 2, one line that names the option, no 309-digit DBL_MAX.
TEST_F(AllanCli, BadOptionValuesAreOneLineErrorsWithExitTwo) {
  const std::string in = std::string(" ").append(file("rate.txt"));  // not " " + string: GCC 12 -Wrestrict false positive
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"--rate 0", "fogcal: --rate: 0 is out of range: a sample rate from 1e-6 to 1e7 Hz"},
      {"--rate -1", "fogcal: --rate: -1 is out of range: a sample rate from 1e-6 to 1e7 Hz"},
      {"--rate 1e308", "fogcal: --rate: 1e308 is out of range: a sample rate from 1e-6 to 1e7 Hz"},
      {"--rate abc", "fogcal: --rate: 'abc' is not a number"},
      {"--rate 10 --taus 1,-2", "fogcal: --taus: -2 s is not a positive τ"},
      {"--rate 10 --taus 1,x", "fogcal: --taus: 'x' is not octave, decade, all or a number of seconds"},
      {"--rate 10 --taus 0.15", "fogcal: --taus: 0.15 s is not a whole number of sample periods (0.100000 s)"},
      {"--rate 10 --confidence 2", "fogcal: --confidence: 2 is out of range: a probability from 0.01 to 0.999"},
      {"--rate 10 --max-taus 0", "fogcal: --max-taus: 0 is out of range: 1 … 1099511627776"},
      {"--rate 10 --threads 0", "fogcal: --threads: 0 is out of range: 1 … 256"},
      {"--rate 10 --threads 1.5", "fogcal: --threads: '1.5' is not a whole number"},
      {"--rate 10 --units furlong/s", "fogcal: --units: 'furlong/s' is not a unit (rad/s, deg/s or deg/h; °/s and °/h also do)"},
      {"--rate 10 --output-units m", "fogcal: --output-units: 'm' is not a unit (rad/s, deg/s or deg/h; °/s and °/h also do)"},
      {"--rate 10 --scale -1", "fogcal: --scale: -1 is out of range: a positive factor"},
      {"--rate 10 --input volts", "fogcal: --input: 'volts' is neither rate nor counts"},
      {"", "fogcal:" + in + ": --rate HZ is needed for a text or CSV record"},
      {"--rate 10 --run 1", "fogcal:" + in + ": --run and --record are for a run store, this is a text or CSV record"},
  };
  for (const auto& [args, message] : cases) {
    const Result r = run("allan" + in + " " + args + " 2>&1");
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_EQ(r.out, message + "\n") << args;
  }
}

// --csv/--svg: written whole through a temporary beside the target; a link, a FIFO or a
// directory is refused (exit 2) and left as it was; nothing else appears in the directory.
TEST_F(AllanCli, OutputFilesAreAtomicAndOnlyRegularFiles) {
  const fs::path out = *dir_ / "out";
  fs::create_directories(out);
  const std::string base = "allan " + file("rate.txt") + " --rate 10";
  ASSERT_EQ(run(base + " --csv " + (out / "a.csv").string() + " --svg " + (out / "a.svg").string()).exit_code, 0);
  EXPECT_EQ(read((out / "a.csv").string()).substr(0, 6), "tau_s,");
  std::ofstream(out / "kept.txt") << "kept\n";
  fs::create_symlink(out / "kept.txt", out / "link.csv");
  ASSERT_EQ(::mkfifo((out / "fifo.svg").c_str(), 0600), 0);
  fs::create_directory(out / "dir.csv");
  for (const auto& [option, target] : std::vector<std::pair<std::string, fs::path>>{
           {"--csv", out / "link.csv"}, {"--svg", out / "fifo.svg"}, {"--csv", out / "dir.csv"}}) {
    const Result r = run(base + " " + option + " " + target.string() + " 2>&1");
    EXPECT_EQ(r.exit_code, 2) << target;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    EXPECT_NE(r.out.find("fogcal: " + target.string() + ": is a"), std::string::npos) << r.out;
  }
  EXPECT_EQ(read((out / "kept.txt").string()), "kept\n");
  EXPECT_TRUE(fs::is_symlink(out / "link.csv"));
  EXPECT_TRUE(fs::is_fifo(out / "fifo.svg"));
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(out)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"a.csv", "a.svg", "dir.csv", "fifo.svg", "kept.txt", "link.csv"}));
}

// --units is the input's unit and the output's, --output-units the output's alone. JSON stays SI.
// The same rates given in °/h give the same SI deviations; the CSV in °/h is the SI ones divided
// by rad/s per °/h (π/648000).
TEST_F(AllanCli, UnitsAtTheEdges) {
  const auto si = json(file("rate.txt") + " --rate 10");
  const auto from_deg = json(file("rate_deg_per_h.txt") + " --rate 10 --units deg/h");
  ASSERT_EQ(si["adev"].size(), from_deg["adev"].size());
  for (std::size_t i = 0; i < si["adev"].size(); ++i)
    EXPECT_NEAR(from_deg["adev"][i].get<double>(), si["adev"][i].get<double>(), 1e-12 * si["adev"][i].get<double>());
  const std::string csv = file("deg.csv");
  const Result r = run("allan " + file("rate.txt") + " --rate 10 --output-units °/h --csv " + csv);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("deviations in deg/h"), std::string::npos);
  EXPECT_NE(r.out.find("°/√h"), std::string::npos);
  std::istringstream rows(read(csv));
  std::string header, row;
  std::getline(rows, header);
  EXPECT_EQ(header.substr(0, 60), "tau_s,m,adev_deg_per_h,adev_lo_deg_per_h,adev_hi_deg_per_h,e");
  for (std::size_t i = 0; std::getline(rows, row); ++i) {
    std::istringstream fields(row);
    std::string tau, m, adev;
    std::getline(fields, tau, ',');
    std::getline(fields, m, ',');
    std::getline(fields, adev, ',');
    const double want = si["adev"][i].get<double>() / (std::numbers::pi / 648000.0);
    EXPECT_NEAR(std::stod(adev), want, 1e-9 * want) << row;
  }
  // The terms in the output's units: N of white rate noise σ_y at τ0 = 0.1 s is σ_y √τ0.
  const double n_si = si["terms"]["N"]["value"].get<double>();
  EXPECT_NEAR(n_si, 3e-5 * std::sqrt(0.1), 3.0 * si["terms"]["N"]["sigma"].get<double>());
}

// The plot: a legend with ADEV, MDEV, the fit and all five terms (with values or their limits),
// decade ticks as 10 with a superscript, the noise type row, χ²/ν, the axis in the output unit.
TEST_F(AllanCli, PlotHasLegendMdevTicksAndEveryTerm) {
  const std::string svg = file("plot.svg");
  ASSERT_EQ(run("allan " + file("rate.txt") + " --rate 10 --output-units deg/h --svg " + svg).exit_code, 0);
  const std::string s = read(svg);
  for (const char* text : {"<svg", "ADEV (overlapping), 68 %", "MDEV, 68 %", "fit: sum of the terms", ">Q = ", ">N = ",
                           ">B = ", ">K = ", ">R = ", "10<tspan dy=\"-6\" font-size=\"10\">−", "σ(τ) (deg/h)", "χ²/ν = ",
                           "α: noise type by lag-1 ACF", "</svg>"})
    EXPECT_NE(s.find(text), std::string::npos) << text;
  EXPECT_EQ(std::count(s.begin(), s.end(), '<') - std::count(s.begin(), s.end(), '>'), 0);
}

// The noise type per τ, and a record published as one line (comma-separated) read as one series.
TEST_F(AllanCli, NoiseTypePerTauAndOneLineRecords) {
  const auto column = json(file("rate.txt") + " --rate 10");
  const auto line = json(file("line.txt") + " --rate 10");
  EXPECT_EQ(line["samples"], 4096);
  EXPECT_EQ(line["channel"], "line 1");
  EXPECT_EQ(line["adev"], column["adev"]);
  ASSERT_EQ(column["noise_alpha"].size(), column["taus"].size());
  // White rate noise is white FM (α = 0) wherever there are points enough to say.
  for (std::size_t i = 0; i < column["taus"].size(); ++i) {
    if (column["noise_alpha"][i].is_null()) {
      EXPECT_LT(4096.0 / column["taus"][i].get<double>() / 10.0, 30.0) << i;
      continue;
    }
    EXPECT_EQ(column["noise_alpha"][i], 0) << "τ " << column["taus"][i];
    EXPECT_EQ(column["noise_type"][i], "white FM");
  }
}

// A record the five terms cannot describe (a sinusoidal rate, period 60 s) gets a one-line
// warning on stderr and fit.rejected; the white-noise record does not.
TEST_F(AllanCli, ChiSquareWarning) {
  const std::string path = file("sine.txt");
  {
    std::mt19937_64 rng(8);
    std::normal_distribution<double> g;
    std::ofstream f(path);
    f.precision(17);
    for (int i = 0; i < 1 << 15; ++i) f << 3e-5 * g(rng) + 3e-4 * std::sin(2 * std::numbers::pi * i / 600.0) << "\n";
  }
  const Result bad = run("allan " + path + " --rate 10 --json 2>&1 >/dev/null");
  EXPECT_EQ(bad.out.rfind("fogcal: warning: " + path + ": the five-term model does not describe the record: chi2/dof = ", 0), 0u)
      << bad.out;
  EXPECT_EQ(std::count(bad.out.begin(), bad.out.end(), '\n'), 1);
  EXPECT_TRUE(json(path + " --rate 10")["fit"]["rejected"].get<bool>());
  const Result good = run("allan " + file("rate.txt") + " --rate 10 --json 2>&1 >/dev/null");
  EXPECT_EQ(good.out, "");
  EXPECT_FALSE(json(file("rate.txt") + " --rate 10")["fit"]["rejected"].get<bool>());
}

}  // namespace
