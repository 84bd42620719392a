// `fogcal allan STORE.db`: a plan's record step acquired by the sequencer (in-process World,
// tests/world_bench.hpp) into a real SQLite run store, then analysed from the store by the
// command. The identified angle random walk must be the World's within 4σ of its reported σ.
#include <gtest/gtest.h>

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/model/units.hpp"
#include "world_bench.hpp"

#include "fogcal_cli.hpp"

namespace {

using namespace fogcal;
namespace fs = std::filesystem;

using Result = fogcal::test::CliResult;
Result run(const std::string& args) { return fogcal::test::run_fogcal(args + " 2>&1"); }

class AllanFromStore : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("fogcal-allan-store-" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    // Two positions' worth of plan is enough for the sequencer; the record is what matters.
    const std::string plan_text = R"([plan]
name = "noise"
sample_rate_hz = 10.0
dwell_frames = 20

[[position]]
up = "+Z"
headings_deg = [0]
record = { frames = 32768, settle_s = 5, label = "noise-z" }

[[position]]
up = "-Z"
headings_deg = [0]
record = { frames = 100, label = "short" }
)";
    const calib::Plan plan = bench::parse_plan(plan_text, "noise.toml");
    sim::WorldOptions o;
    o.seed = 21;
    world_ = new sim::World(sim::random_world(o));
    doubles::WorldStand stand(*world_);
    doubles::WorldProbe probe(*world_);
    doubles::ScriptedOperator op(*world_);
    const auto store = bench::RunStore::open((*dir_ / "runs.db").string());
    bench::RunHeader h;
    h.plan_name = plan.name;
    h.plan_text = plan_text;
    h.step_count = plan.steps.size();
    h.site = world_->config().site;
    h.sample_rate = plan.sample_rate;
    const std::int64_t id = store->begin_run(h);
    bench::Sequencer s(stand, probe, *store, op, doubles::in_process_options(*world_));
    ASSERT_EQ(s.run(plan, id, world_->config().site), bench::RunState::Complete);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete world_;
  }
  static std::string store() { return (*dir_ / "runs.db").string(); }
  static fs::path* dir_;
  static sim::World* world_;
};
fs::path* AllanFromStore::dir_ = nullptr;
sim::World* AllanFromStore::world_ = nullptr;

TEST_F(AllanFromStore, RecordStepGivesTheWorldsAngleRandomWalk) {
  const Result r = run("allan " + store() + " --record noise-z --channel gz --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["samples"], 32768);
  EXPECT_DOUBLE_EQ(j["sample_rate_hz"].get<double>(), 10.0);
  const double n_true = world_->config().probe.noise.gyro[2].angle_random_walk;
  const double n = j["terms"]["N"]["value"].get<double>(), sigma = j["terms"]["N"]["sigma"].get<double>();
  EXPECT_LE(std::abs(n - n_true), 4.0 * sigma) << n / units::kDegPerRootHour << " °/√h vs " << n_true / units::kDegPerRootHour;
  EXPECT_LT(sigma, 0.05 * n_true);
}

TEST_F(AllanFromStore, ChoosingTheRecordAndChannelIsChecked) {
  const Result several = run("allan " + store() + " --channel gz");
  EXPECT_EQ(several.exit_code, 2);
  EXPECT_EQ(several.out, "fogcal: " + store() + " run 1: several record steps, choose one with --record: 'noise-z', 'short'\n");
  const Result unknown = run("allan " + store() + " --record nope --channel gz");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_EQ(unknown.out, "fogcal: " + store() + " run 1: no completed record step 'nope'; it has 'noise-z', 'short'\n");
  const Result channel = run("allan " + store() + " --record noise-z --channel ax");
  EXPECT_EQ(channel.exit_code, 2);
  EXPECT_EQ(channel.out, "fogcal: " + store() + " run 1: --channel 'ax' is not a gyro (gx, gy or gz)\n");
  const Result rate = run("allan " + store() + " --record noise-z --channel gz --rate 100");
  EXPECT_EQ(rate.exit_code, 2);
  EXPECT_NE(rate.out.find("the run's probe ran at 10"), std::string::npos) << rate.out;
}

}  // namespace
