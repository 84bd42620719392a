// The run put together without starting processes: what `fogcal run` checks before it writes or
// connects anything (and that it then wrote nothing), the store's lock and what `fogcal runs`
// makes of it, resuming (the run's own plan and links, its probe), a stand or probe that cannot
// be reached, and the closing line. A temporary store; the stand and the probe are the
// in-process doubles of tests/world_bench.hpp.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <fcntl.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "fogcal/bench/run_session.hpp"
#include "fogcal/sim/world.hpp"
#include "temp_dir.hpp"
#include "world_bench.hpp"

namespace fogcal {
namespace {

namespace fs = std::filesystem;
using bench::InputError;
using bench::PreparedRun;
using bench::RunRequest;
using bench::RunSession;
using bench::StoreError;

const std::string kSource = FOGCAL_SOURCE_DIR;

class RunSessionTest : public ::testing::Test {
 protected:
  RunRequest request() const {
    RunRequest r;
    r.bench_path = kSource + "/benches/sim.toml";
    r.plan_path = kSource + "/plans/six-position-24.toml";
    r.store_path = store_;
    r.operator_kind = "auto";
    return r;
  }
  std::string file(const std::string& name, const std::string& text) const { return tmp_.write(name, text); }
  static std::string slurp(const std::string& path) { return test::read_file(path); }
  /// The bench file `benches/sim.toml` with `from` replaced by `to`.
  std::string bench_with(const std::string& from, const std::string& to) const {
    std::string text = slurp(kSource + "/benches/sim.toml");
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    return file("bench.toml", text);
  }

  /// The one-line message `request` is refused with; and nothing was written beside the store.
  std::string refusal(const RunRequest& r, int console_fd = -1) {
    const auto before = listing();
    std::string message;
    try {
      bench::prepare_run(r, console_fd);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      message = e.what();
    } catch (const StoreError& e) {
      message = e.what();
    }
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
    EXPECT_EQ(listing(), before) << message;
    return message;
  }
  std::vector<std::string> listing() const { return tmp_.names(); }

  /// A new run in the store through a session, as `fogcal run` begins one.
  std::int64_t begin_run(const RunRequest& r) {
    sim::World world(sim::random_world({}));
    doubles::WorldStand stand(world);
    doubles::WorldProbe probe(world);
    RunSession session(bench::prepare_run(r, -1), {});
    session.connect(stand, probe);
    return session.run_id();
  }

  std::vector<std::string> events(std::int64_t run) const {
    sqlite3* db = nullptr;
    std::vector<std::string> out;
    if (sqlite3_open(store_.c_str(), &db) != SQLITE_OK) return out;
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(db, "SELECT text FROM events WHERE run = ?1 ORDER BY id", -1, &st, nullptr);
    sqlite3_bind_int64(st, 1, run);
    while (sqlite3_step(st) == SQLITE_ROW) out.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)));
    sqlite3_finalize(st);
    sqlite3_close(db);
    return out;
  }

  test::TempDir tmp_{"fogcal-session"};
  const fs::path& dir_ = tmp_.dir();
  std::string store_ = tmp_.file("runs.db");
};

// ---------------------------------------------------------------- checked before anything

TEST_F(RunSessionTest, BadInputIsRefusedBeforeAnythingIsWritten) {
  RunRequest r = request();
  r.plan_path.clear();
  EXPECT_EQ(refusal(r), "fogcal run: --plan FILE is required (or --resume)");
  r = request();
  r.plan_path = file("plan.toml", "[plan]\nname = \"x\"\n");
  EXPECT_EQ(refusal(r).rfind(r.plan_path + ":", 0), 0u);
  r = request();
  r.bench_path = bench_with("uri = \"tcp://127.0.0.1:1502\"", "uri = \"tcp://127.0.0.1:99999\"");
  EXPECT_EQ(refusal(r), r.bench_path + ":16: turntable.uri: 'tcp://127.0.0.1:99999': port: must be a number from 1 "
                                       "to 65535, got '99999'");
  r = request();
  r.turntable_uri = "tcp://127.0.0.1:12ab";
  EXPECT_EQ(refusal(r), "--turntable: 'tcp://127.0.0.1:12ab': port: must be a number from 1 to 65535, got '12ab'");
  r = request();
  r.probe_uri = "serial:///dev/ttyS0?parity=mark";
  EXPECT_EQ(refusal(r).rfind("--probe: 'serial:///dev/ttyS0?parity=mark': parity: ", 0), 0u);
  r = request();
  r.sim_control = "127.0.0.1:0";
  EXPECT_EQ(refusal(r).rfind("--sim-control: '127.0.0.1:0': port: ", 0), 0u);
  r = request();
  r.run = 3;
  EXPECT_EQ(refusal(r), "--run 3 needs --resume (a new run gets the next id)");
  r = request();
  r.bench_path = bench_with("sample_rate_hz = 10", "sample_rate_hz = 25");
  EXPECT_NE(refusal(r).find("sets the probe to 25 Hz"), std::string::npos);
  r = request();
  r.store_path = (dir_ / "no-such-dir" / "runs.db").string();
  EXPECT_NE(refusal(r).find("is not a writable directory"), std::string::npos);
  r = request();
  r.store_path = file("notes.db", "these are my notes\n");
  EXPECT_EQ(refusal(r), r.store_path + ": not a fogcal run store (not an SQLite database)");
  r = request();
  r.resume = true;
  EXPECT_EQ(refusal(r), store_ + ": no such run store: nothing to resume");
}

TEST_F(RunSessionTest, AnOperatorThatCannotFlipIsRefusedBeforeConnecting) {
  RunRequest r = request();
  r.bench_path = kSource + "/benches/sim-single-axis.toml";
  EXPECT_NE(refusal(r).find("--operator auto on a single-axis table"), std::string::npos);
  r.sim_control = "127.0.0.1:4003";
  EXPECT_NO_THROW(bench::prepare_run(r, -1));
  r.operator_kind = "console";
  r.sim_control.clear();
  EXPECT_NE(refusal(r, -1).find("standard input, which is closed or at its end"), std::string::npos);
  const int null = ::open("/dev/null", O_RDONLY);
  EXPECT_NE(refusal(r, null).find("standard input, which is closed or at its end"), std::string::npos);
  ::close(null);
  const int empty = ::open(file("empty", "").c_str(), O_RDONLY);
  EXPECT_NE(refusal(r, empty).find("closed or at its end"), std::string::npos);
  ::close(empty);
  const int answers = ::open(file("answers", "\n\n").c_str(), O_RDONLY);
  EXPECT_NO_THROW(bench::prepare_run(r, answers));
  ::close(answers);
  // On a 3-axis stand the console is only asked to recover: a closed stdin stops the run then.
  r.bench_path = kSource + "/benches/sim.toml";
  EXPECT_NO_THROW(bench::prepare_run(r, -1));
}

// ---------------------------------------------------------------- the lock

TEST_F(RunSessionTest, OneSessionPerStoreAndTheLockSaysWhichRun) {
  EXPECT_FALSE(bench::RunLock::holder(store_));
  sim::World world(sim::random_world({}));
  doubles::WorldStand stand(world);
  doubles::WorldProbe probe(world);
  RunSession session(bench::prepare_run(request(), -1), {});
  EXPECT_EQ(bench::RunLock::holder(store_), 0);  // held; the run is not known yet
  EXPECT_FALSE(fs::exists(store_));              // created once the stand and the probe answered
  try {
    RunSession second(bench::prepare_run(request(), -1), {});
    ADD_FAILURE() << "a second session on one store";
  } catch (const StoreError& e) {
    EXPECT_EQ(std::string(e.what()), store_ + ": in use by another fogcal run (lock " + store_ + ".lock)");
  }
  session.connect(stand, probe);
  const std::int64_t id = session.run_id();
  EXPECT_EQ(bench::RunLock::holder(store_), id);
  const bench::RunHeader h = session.store().run(id);
  EXPECT_EQ(h.probe_serial, "SIM-0001");
  EXPECT_EQ(h.status, bench::RunStatus::Running);
  EXPECT_FALSE(bench::is_interrupted(h, bench::RunLock::holder(store_)));
  EXPECT_EQ(bench::shown_status(h, bench::RunLock::holder(store_)), "running");
}

TEST_F(RunSessionTest, ARunningRunWhoseLockIsFreeIsInterrupted) {
  const std::int64_t id = begin_run(request());  // the session ended without a status: as if killed
  EXPECT_FALSE(bench::RunLock::holder(store_));
  const auto store = bench::RunStore::open_existing(store_);
  const bench::RunHeader h = store->run(id);
  EXPECT_EQ(h.status, bench::RunStatus::Running);
  EXPECT_TRUE(bench::is_interrupted(h, std::nullopt));
  EXPECT_EQ(bench::shown_status(h, std::nullopt), "interrupted");
  bench::RunLock other(store_);  // another fogcal run, on another run of the store
  other.set_run(id + 1);
  EXPECT_EQ(bench::shown_status(h, bench::RunLock::holder(store_)), "interrupted");
  other.set_run(id);
  EXPECT_EQ(bench::shown_status(h, bench::RunLock::holder(store_)), "running");
}

// ---------------------------------------------------------------- resume

TEST_F(RunSessionTest, ResumeUsesTheRunsOwnPlanAndLinks) {
  RunRequest first = request();
  const std::int64_t id = begin_run(first);
  {  // as ModbusTurntable and the probe link describe themselves when the run was started
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(store_.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db,
                           "UPDATE runs SET turntable = 'modbus tcp://127.0.0.1:40123 unit 1', "
                           "probe_link = 'tcp://127.0.0.1:40124'",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  RunRequest r = request();
  r.resume = true;
  r.plan_path.clear();
  const PreparedRun p = bench::prepare_run(r, -1);
  ASSERT_TRUE(p.resumed);
  EXPECT_EQ(p.resumed->id, id);
  EXPECT_EQ(p.plan.steps.size(), p.resumed->step_count);
  EXPECT_EQ(p.bench.turntable.uri, "tcp://127.0.0.1:40123");
  EXPECT_EQ(p.bench.probe.uri, "tcp://127.0.0.1:40124");
  r.turntable_uri = "tcp://127.0.0.1:5000";  // the command line wins
  EXPECT_EQ(bench::prepare_run(r, -1).bench.turntable.uri, "tcp://127.0.0.1:5000");
  EXPECT_EQ(bench::prepare_run(r, -1).bench.probe.uri, "tcp://127.0.0.1:40124");
  // A different plan file is refused; the same one is accepted.
  r.plan_path = file("other.toml", slurp(kSource + "/plans/six-position-24.toml") + "\n# changed\n");
  EXPECT_NE(refusal(r).find("differs from the plan run 1 was started with"), std::string::npos);
  r.plan_path = kSource + "/plans/six-position-24.toml";
  EXPECT_NO_THROW(bench::prepare_run(r, -1));
  // Another site or another stand is refused.
  r.bench_path = bench_with("latitude_deg = 30.67", "latitude_deg = 31.0");
  EXPECT_NE(refusal(r).find("was at another site than"), std::string::npos);
  r.bench_path = kSource + "/benches/sim-single-axis.toml";
  r.sim_control = "127.0.0.1:4003";
  EXPECT_NE(refusal(r).find("was on a 3-axis stand"), std::string::npos);
}

TEST_F(RunSessionTest, ACompleteRunIsNotResumedAndAnotherProbeIsRefused) {
  const std::int64_t id = begin_run(request());
  RunRequest r = request();
  r.resume = true;
  {
    sim::World world(sim::random_world({}));
    doubles::WorldStand stand(world);
    doubles::WorldProbe probe(world);
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(store_.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "UPDATE runs SET probe_serial = 'FOG-0042'", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
    std::vector<std::string> log;
    RunSession session(bench::prepare_run(r, -1), [&](const std::string& line, bool) { log.push_back(line); });
    try {
      session.connect(stand, probe);
      ADD_FAILURE() << "another probe accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()), store_ + ": run 1 was of probe FOG-0042, the probe on world probe is SIM-0001");
      ASSERT_FALSE(log.empty());
      EXPECT_EQ(log.back(), e.what());  // in STORE.log too
    }
  }
  bench::RunStore::open_existing(store_)->set_status(id, bench::RunStatus::Complete);
  EXPECT_EQ(refusal(r), store_ + ": no unfinished run to resume");
  r.run = id;
  EXPECT_EQ(refusal(r), store_ + ": run 1 is already complete");
  r.run = 7;
  EXPECT_EQ(refusal(r), store_ + ": no run 7");
}

// ---------------------------------------------------------------- cannot connect

TEST_F(RunSessionTest, AStandThatCannotBeReachedIsNamedLoggedAndLeavesNoNewRun) {
  sim::World world(sim::random_world({}));
  doubles::WorldStand stand(world);
  doubles::WorldProbe probe(world);
  stand.refuse_connect = 1;
  std::vector<std::string> log;
  RunSession session(bench::prepare_run(request(), -1), [&](const std::string& line, bool) { log.push_back(line); });
  try {
    session.connect(stand, probe);
    ADD_FAILURE() << "connected";
  } catch (const bench::BenchUnreachable& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("cannot reach the stand at tcp://127.0.0.1:1502 (" + kSource + "/benches/sim.toml link): ", 0), 0u) << m;
    EXPECT_NE(m.find("fogcal-sim chooses its ports when it starts"), std::string::npos) << m;
    ASSERT_FALSE(log.empty());
    EXPECT_EQ(log.back(), m);
  }
  EXPECT_FALSE(fs::exists(store_));  // no run was begun
}

TEST_F(RunSessionTest, AResumedRunThatCannotReachItsProbeRecordsTheEvent) {
  const std::int64_t id = begin_run(request());
  RunRequest r = request();
  r.resume = true;
  r.probe_uri = "tcp://127.0.0.1:4999";
  sim::World world(sim::random_world({}));
  doubles::WorldStand stand(world);
  struct DeadProbe : doubles::WorldProbe {
    using WorldProbe::WorldProbe;
    void open() override {
      throw bench::ProbeLinkError(bench::ProbeLinkError::Kind::ConnectionLost, "tcp://127.0.0.1:4999: cannot connect: Connection refused");
    }
  } probe(world);
  RunSession session(bench::prepare_run(r, -1), {});
  EXPECT_THROW(session.connect(stand, probe), bench::BenchUnreachable);
  const auto e = events(id);
  ASSERT_FALSE(e.empty());
  EXPECT_EQ(e.back().rfind("cannot reach the probe at tcp://127.0.0.1:4999 (the command line's link): tcp://127.0.0.1:4999: "
                           "cannot connect: Connection refused",
                           0),
            0u)
      << e.back();
  EXPECT_EQ(bench::RunStore::open_existing(store_)->run(id).status, bench::RunStatus::Running);  // untouched: interrupted
}

// ---------------------------------------------------------------- the end

TEST_F(RunSessionTest, TheClosingLineSaysWhatToDoNext) {
  const std::string records_only = file("records.toml", R"([plan]
name = "noise"
dwell_frames = 10
[[position]]
up = "+Z"
record = { frames = 100, label = "noise-z" }
)");
  {
    RunRequest r = request();
    sim::World world(sim::random_world({}));
    doubles::WorldStand stand(world);
    doubles::WorldProbe probe(world);
    RunSession session(bench::prepare_run(r, -1), {});
    session.connect(stand, probe);
    EXPECT_EQ(session.closing_line(bench::RunState::Complete),
              "run 1 complete; solve with: fogcal solve --store " + store_ + " --run 1");
    EXPECT_EQ(session.closing_line(bench::RunState::Held),
              "run 1 held; resume with: fogcal run --bench " + r.bench_path + " --store " + store_ + " --resume --run 1");
    EXPECT_EQ(session.stopped("the store's disk is full"), session.closing_line(bench::RunState::Held));
    EXPECT_EQ(session.store().run(1).status, bench::RunStatus::Held);
    EXPECT_EQ(events(1).back(), "run 1 stopped: the store's disk is full");
  }
  RunRequest r = request();
  r.plan_path = records_only;
  sim::World world(sim::random_world({}));
  doubles::WorldStand stand(world);
  doubles::WorldProbe probe(world);
  RunSession session(bench::prepare_run(r, -1), {});
  session.connect(stand, probe);
  const std::string line = session.closing_line(bench::RunState::Complete);
  EXPECT_EQ(line, "run 2 complete; analyse the noise record with: fogcal allan " + store_ + " --run 2 --record noise-z");
  EXPECT_EQ(line.find("fogcal solve"), std::string::npos);
}

}  // namespace
}  // namespace fogcal
