// The run store: SHA-256 vectors, round trips of header, steps and frames, the one-completion
// rule, crash safety (a SIGKILLed writer loses nothing it committed), refusal of foreign files.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <span>
#include <sstream>

#include "fogcal/bench/plan_file.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sha256.hpp"
#include "fogcal/wire/probe_protocol.hpp"
#include "store_fixture.hpp"
#include "temp_dir.hpp"
#include "temperature_runs.hpp"

namespace fs = std::filesystem;
using namespace fogcal;
using bench::RunStore;
using bench::StoreError;

namespace {

struct TempDir : test::TempDir {
  TempDir() : test::TempDir("fogcal-store") {}
};

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

bench::RunHeader sample_header(std::size_t steps) {
  bench::RunHeader h;
  h.software_version = "0.1.0";
  h.probe_serial = "FOG-0042";
  h.probe_firmware = "2.3.1";
  h.plan_name = "six-position-24";
  h.plan_text = "[plan]\nname = \"six-position-24\"\n";
  h.bench_text = "[stand]\nhost = \"127.0.0.1\"\n";
  h.turntable = "modbus-tcp 127.0.0.1:1502";
  h.probe_link = "tcp 127.0.0.1:4000";
  h.site.latitude = 0.5352924;
  h.site.height = 512.25;
  h.site.surveyed_gravity = 9.7912345678901234;
  // A type of its own: per-channel scales, mapped and signed channels, another temperature scale.
  h.probe_type.accel.counts_per_unit = {10197.162129779282, 10197.5, 20394.324259558564};
  h.probe_type.accel.axis = {{{1, -1}, {0, +1}, {2, +1}}};
  h.probe_type.gyro.counts_per_unit = {2062648.0624709637, 1031324.0312354819, 2062648.0624709637};
  h.probe_type.gyro.axis = {{{2, +1}, {1, -1}, {0, -1}}};
  h.probe_type.temperature_degc_per_count = 1.0 / 256.0;
  h.probe_type.temperature_offset_degc = -40.0;
  h.sample_rate = 10.0;
  h.step_count = steps;
  return h;
}

// A finite double over a wide range of magnitudes with every mantissa bit random.
double random_double(std::mt19937_64& rng) {
  const std::uint64_t sign = (rng() & 1) << 63;
  const std::uint64_t exponent = static_cast<std::uint64_t>(1023 - 30 + static_cast<int>(rng() % 61)) << 52;
  return std::bit_cast<double>(sign | exponent | (rng() & 0x000FFFFFFFFFFFFFull));
}

Eigen::Vector3d random_vector(std::mt19937_64& rng) {
  return {random_double(rng), random_double(rng), random_double(rng)};
}

calib::StaticPoint random_point(std::mt19937_64& rng) {
  calib::StaticPoint p;
  p.up = static_cast<model::UpAxis>(rng() % 6);
  p.heading = random_double(rng);
  p.encoder = {random_double(rng), random_double(rng), random_double(rng)};
  p.accel_rate = random_vector(rng);
  p.gyro_rate = random_vector(rng);
  p.accel_spread = random_vector(rng);
  p.gyro_spread = random_vector(rng);
  p.samples = rng() % 100000;
  p.duration = random_double(rng);
  p.start_time = random_double(rng);
  p.temperature = random_double(rng);
  return p;
}

calib::RateTurn random_turn(std::mt19937_64& rng) {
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
  t.samples = rng() % 100000;
  t.start_time = random_double(rng);
  if (rng() % 4) t.temperature = random_double(rng);  // else NaN: not recorded (NULL)
  return t;
}

bool same_bits(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }
bool same_bits(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return same_bits(a[0], b[0]) && same_bits(a[1], b[1]) && same_bits(a[2], b[2]);
}
bool same_bits(const calib::StandAngles& a, const calib::StandAngles& b) {
  return same_bits(a.azimuth, b.azimuth) && same_bits(a.inclination, b.inclination) &&
         same_bits(a.toolface, b.toolface);
}

void expect_same(const calib::StaticPoint& a, const calib::StaticPoint& b) {
  EXPECT_EQ(a.up, b.up);
  EXPECT_TRUE(same_bits(a.heading, b.heading));
  EXPECT_TRUE(same_bits(a.encoder, b.encoder));
  EXPECT_TRUE(same_bits(a.accel_rate, b.accel_rate));
  EXPECT_TRUE(same_bits(a.gyro_rate, b.gyro_rate));
  EXPECT_TRUE(same_bits(a.accel_spread, b.accel_spread));
  EXPECT_TRUE(same_bits(a.gyro_spread, b.gyro_spread));
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_TRUE(same_bits(a.duration, b.duration));
  EXPECT_TRUE(same_bits(a.start_time, b.start_time));
  EXPECT_TRUE(same_bits(a.temperature, b.temperature));
}

void expect_same(const calib::RateTurn& a, const calib::RateTurn& b) {
  EXPECT_EQ(a.up, b.up);
  EXPECT_TRUE(same_bits(a.angle, b.angle));
  EXPECT_TRUE(same_bits(a.duration, b.duration));
  EXPECT_TRUE(same_bits(a.encoder, b.encoder));
  EXPECT_TRUE(same_bits(a.motion_start, b.motion_start));
  EXPECT_TRUE(same_bits(a.peak_rate, b.peak_rate));
  EXPECT_TRUE(same_bits(a.accel, b.accel));
  EXPECT_TRUE(same_bits(a.gyro_counts, b.gyro_counts));
  EXPECT_TRUE(same_bits(a.accel_counts, b.accel_counts));
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_TRUE(same_bits(a.start_time, b.start_time));
  EXPECT_TRUE(same_bits(a.temperature, b.temperature)) << a.temperature << " " << b.temperature;
}

std::vector<wire::probe::DataFrame> random_frames(std::mt19937_64& rng, std::uint32_t first, std::size_t n) {
  std::vector<wire::probe::DataFrame> out(n);
  for (std::size_t k = 0; k < n; ++k) {
    auto& f = out[k];
    f.sequence = first + static_cast<std::uint32_t>(k);
    f.time_us = rng();
    for (auto& v : f.gyro) v = static_cast<std::int32_t>(rng());
    for (auto& v : f.accel) v = static_cast<std::int32_t>(rng() % 2000) + 98000;  // compressible, like real data
    f.gyro_temperature_cdeg = static_cast<std::int16_t>(rng());
    f.accel_temperature_cdeg = 2500;
    f.status = static_cast<std::uint16_t>(rng() % 8);
  }
  return out;
}

std::vector<wire::probe::DataFrame> read_frames(const RunStore& s, std::int64_t run, std::size_t step, int attempt) {
  std::vector<wire::probe::DataFrame> out;
  s.for_each_frame(run, step, attempt, [&](const wire::probe::DataFrame& f) { out.push_back(f); });
  return out;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const StoreError& e) {
    return e.what();
  }
  return "(no StoreError)";
}

// ------------------------------------------------------------------------------- SHA-256
TEST(Sha256, Fips180Vectors) {
  EXPECT_EQ(bench::sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(bench::sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(bench::sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(bench::sha256_hex("abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmnopqklmnopqr"
                              "lmnopqrsmnopqrstnopqrstu"),
            "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
  EXPECT_EQ(bench::sha256_hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, PiecewiseEqualsWhole) {
  std::string text;
  for (int i = 0; i < 1000; ++i) text += static_cast<char>('a' + i * 7 % 26);
  for (std::size_t piece : {1u, 3u, 55u, 56u, 63u, 64u, 65u, 200u}) {
    bench::Sha256 s;
    for (std::size_t i = 0; i < text.size(); i += piece) s.update(std::string_view(text).substr(i, piece));
    const auto d = s.finish();
    std::string hex;
    char buf[3];
    for (auto b : d) {
      std::snprintf(buf, sizeof buf, "%02x", b);
      hex += buf;
    }
    EXPECT_EQ(hex, bench::sha256_hex(text)) << piece;
  }
}

// ------------------------------------------------------------------------------- store
TEST(RunStore, HeaderRoundTrip) {
  TempDir d;
  const bench::RunHeader h = sample_header(36);
  std::int64_t id = 0, id2 = 0;
  {
    auto s = RunStore::open(d.file("runs.db"));
    EXPECT_FALSE(s->latest_run());
    id = s->begin_run(h);
    bench::RunHeader normal = h;
    normal.site.surveyed_gravity.reset();
    id2 = s->begin_run(normal);
  }
  auto s = RunStore::open_existing(d.file("runs.db"));
  EXPECT_EQ(s->latest_run(), id2);
  const bench::RunHeader r = s->run(id);
  EXPECT_EQ(r.id, id);
  EXPECT_EQ(r.status, bench::RunStatus::Running);
  EXPECT_FALSE(r.started_at.empty());
  EXPECT_EQ(r.started_at.back(), 'Z');
  for (auto [a, b] : std::vector<std::pair<std::string, std::string>>{
           {r.software_version, h.software_version}, {r.probe_serial, h.probe_serial},
           {r.probe_firmware, h.probe_firmware}, {r.plan_name, h.plan_name}, {r.plan_text, h.plan_text},
           {r.bench_text, h.bench_text}, {r.turntable, h.turntable}, {r.probe_link, h.probe_link}})
    EXPECT_EQ(a, b);
  EXPECT_EQ(r.plan_hash, bench::sha256_hex(h.plan_text));
  EXPECT_TRUE(same_bits(r.site.latitude, h.site.latitude));
  EXPECT_TRUE(same_bits(r.site.height, h.site.height));
  ASSERT_TRUE(r.site.surveyed_gravity);
  EXPECT_TRUE(same_bits(*r.site.surveyed_gravity, *h.site.surveyed_gravity));
  EXPECT_TRUE(r.probe_type.same_as(h.probe_type));  // exactly: doubles compared bit for bit
  for (std::size_t c = 0; c < 3; ++c) {
    EXPECT_TRUE(same_bits(r.probe_type.accel.counts_per_unit[c], h.probe_type.accel.counts_per_unit[c]));
    EXPECT_TRUE(same_bits(r.probe_type.gyro.counts_per_unit[c], h.probe_type.gyro.counts_per_unit[c]));
  }
  EXPECT_EQ(r.sample_rate, 10.0);
  EXPECT_EQ(r.step_count, 36u);
  EXPECT_FALSE(s->run(id2).site.surveyed_gravity);
  EXPECT_EQ(s->runs().size(), 2u);
  s->set_status(id, bench::RunStatus::Held);
  EXPECT_EQ(s->run(id).status, bench::RunStatus::Held);
  EXPECT_EQ(error_of([&] { s->run(99); }), d.file("runs.db") + ": no run 99");
}

TEST(RunStore, StatusIsStoredInItsOnDiskForm) {
  using bench::RunStatus;
  const std::pair<RunStatus, const char*> forms[] = {
      {RunStatus::Running, "running"}, {RunStatus::Held, "held"}, {RunStatus::Aborted, "aborted"},
      {RunStatus::Complete, "complete"}};
  for (const auto& [status, text] : forms) {
    EXPECT_STREQ(bench::to_string(status), text);
    EXPECT_EQ(bench::parse_run_status(text), status);
  }
  EXPECT_FALSE(bench::parse_run_status("finished"));
  EXPECT_FALSE(bench::parse_run_status("Held"));
  TempDir d;
  std::int64_t id = 0;
  {
    auto s = RunStore::open(d.file("runs.db"));
    id = s->begin_run(sample_header(3));
    s->set_status(id, RunStatus::Aborted);
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(d.file("runs.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT status FROM runs WHERE id = ?1", -1, &st, nullptr), SQLITE_OK);
  sqlite3_bind_int64(st, 1, id);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "aborted");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(RunStore, WrongPlanHashIsRefused) {
  TempDir d;
  auto s = RunStore::open(d.file("runs.db"));
  bench::RunHeader h = sample_header(3);
  h.plan_hash = bench::sha256_hex("another plan");
  EXPECT_THROW(s->begin_run(h), StoreError);
  EXPECT_TRUE(s->runs().empty());
}

TEST(RunStore, StepsRoundTripBitForBit) {
  TempDir d;
  std::mt19937_64 rng(7);
  std::vector<bench::StepRecord> written;
  std::int64_t id = 0;
  {
    auto s = RunStore::open(d.file("runs.db"));
    id = s->begin_run(sample_header(40));
    for (std::size_t i = 0; i < 40; i += 2) {  // every other step, out of order
      bench::StepRecord r;
      r.index = (i * 7) % 40;
      r.attempt = static_cast<int>(rng() % 3);
      if (rng() % 2)
        r.summary = random_point(rng);
      else
        r.summary = random_turn(rng);
      r.first_sequence = rng();
      r.last_sequence = rng();
      r.crc_errors = rng();
      r.frames_missing = rng() % 1000;
      r.completed_at = "2024-05-01T12:00:00.000Z";
      s->complete_step(id, r);
      written.push_back(r);
    }
  }
  auto s = RunStore::open(d.file("runs.db"));
  const auto read = s->steps(id);
  ASSERT_EQ(read.size(), written.size());
  std::sort(written.begin(), written.end(), [](auto& a, auto& b) { return a.index < b.index; });
  for (std::size_t k = 0; k < read.size(); ++k) {
    const auto &a = read[k], &b = written[k];
    EXPECT_EQ(a.index, b.index);
    EXPECT_EQ(a.attempt, b.attempt);
    EXPECT_EQ(a.first_sequence, b.first_sequence);
    EXPECT_EQ(a.last_sequence, b.last_sequence);
    EXPECT_EQ(a.crc_errors, b.crc_errors);
    EXPECT_EQ(a.frames_missing, b.frames_missing);
    EXPECT_EQ(a.completed_at, b.completed_at);
    ASSERT_EQ(a.summary.index(), b.summary.index());
    if (const auto* p = std::get_if<calib::StaticPoint>(&a.summary))
      expect_same(*p, std::get<calib::StaticPoint>(b.summary));
    else
      expect_same(std::get<calib::RateTurn>(a.summary), std::get<calib::RateTurn>(b.summary));
  }
  EXPECT_EQ(s->first_incomplete_step(id), 1u);  // 0 was written (i = 0), 1 never: (i·7) mod 40 is even
}

TEST(RunStore, CompletingAStepTwiceThrows) {
  TempDir d;
  auto s = RunStore::open(d.file("runs.db"));
  const auto id = s->begin_run(sample_header(2));
  bench::StepRecord r;
  r.index = 1;
  s->complete_step(id, r);
  // Steps numbered from 1 in messages, as fogcal run's log numbers them: index 1 is step 2.
  EXPECT_EQ(error_of([&] { s->complete_step(id, r); }), d.file("runs.db") + ": run 1 step 2 is already completed");
  r.index = 2;
  EXPECT_EQ(error_of([&] { s->complete_step(id, r); }), d.file("runs.db") + ": run 1 has 2 steps, no step 3");
  EXPECT_THROW(s->complete_step(id + 1, r), StoreError);  // no such run
  EXPECT_EQ(s->steps(id).size(), 1u);
  EXPECT_EQ(s->first_incomplete_step(id), 0u);
  r.index = 0;
  s->complete_step(id, r);
  EXPECT_EQ(s->first_incomplete_step(id), 2u);
}

TEST(RunStore, FramesOfSeveralAttemptsStreamInOrder) {
  TempDir d;
  std::mt19937_64 rng(3);
  auto s = RunStore::open(d.file("runs.db"));
  const auto id = s->begin_run(sample_header(5));
  EXPECT_EQ(s->attempts(id, 2), 0);
  const auto a0 = random_frames(rng, 100, 250), a0b = random_frames(rng, 350, 10);
  const auto a1 = random_frames(rng, 500, 5000), a1b = random_frames(rng, 5500, 1), a1c = random_frames(rng, 5501, 77);
  s->append_frames(id, 2, 0, a0);
  s->append_frames(id, 2, 0, a0b);
  EXPECT_EQ(s->attempts(id, 2), 1);
  s->append_frames(id, 2, 1, a1);
  s->append_frames(id, 2, 1, a1b);
  s->append_frames(id, 2, 1, a1c);
  s->append_frames(id, 3, 0, a0);  // another step, not mixed in
  EXPECT_EQ(s->attempts(id, 2), 2);

  std::vector<wire::probe::DataFrame> want0 = a0, want1 = a1;
  want0.insert(want0.end(), a0b.begin(), a0b.end());
  want1.insert(want1.end(), a1b.begin(), a1b.end());
  want1.insert(want1.end(), a1c.begin(), a1c.end());
  EXPECT_EQ(read_frames(*s, id, 2, 0), want0);
  EXPECT_EQ(read_frames(*s, id, 2, 1), want1);
  EXPECT_TRUE(read_frames(*s, id, 2, 2).empty());
  EXPECT_THROW(read_frames(*s, id, 2, -1), StoreError);  // not completed yet

  bench::StepRecord r;
  r.index = 2;
  r.attempt = 1;
  s->complete_step(id, r);
  EXPECT_EQ(read_frames(*s, id, 2, -1), want1);
  EXPECT_THROW(s->append_frames(id, 2, 2, a0b), StoreError);
  EXPECT_THROW(s->append_frames(id, 9, 0, a0b), StoreError);
}

// A multi-hour record (here 10 h at 10 Hz = 360 000 frames) streams through the visitor one
// chunk at a time; the chunks are bounded (docs/run-store.md), so this does not hold it all.
TEST(RunStore, LongRecordStreams) {
  TempDir d;
  std::mt19937_64 rng(5);
  auto s = RunStore::open(d.file("runs.db"));
  const auto id = s->begin_run(sample_header(1));
  const std::size_t total = 360000, per_call = 36000;
  for (std::size_t k = 0; k < total; k += per_call)
    s->append_frames(id, 0, 0, random_frames(rng, static_cast<std::uint32_t>(k), per_call));
  std::size_t n = 0;
  bool in_order = true;
  s->for_each_frame(id, 0, 0, [&](const wire::probe::DataFrame& f) {
    in_order = in_order && f.sequence == n;
    ++n;
  });
  EXPECT_EQ(n, total);
  EXPECT_TRUE(in_order);
}

TEST(RunStore, EventsAndObservationsFollowTheSteps) {
  TempDir d;
  std::mt19937_64 rng(11);
  auto s = RunStore::open(d.file("runs.db"));
  const auto id = s->begin_run(sample_header(4));
  const auto p0 = random_point(rng), p1 = random_point(rng);
  const auto t0 = random_turn(rng);
  bench::StepRecord r;
  r.index = 2, r.summary = p1;
  s->complete_step(id, r);
  r.index = 0, r.summary = p0;
  s->complete_step(id, r);
  r.index = 1, r.summary = t0;
  s->complete_step(id, r);
  s->log_event(id, "operator: fixture reseated");
  EXPECT_THROW(s->log_event(id + 5, "nobody"), StoreError);
  const auto obs = s->observations(id);
  ASSERT_EQ(obs.points.size(), 2u);
  ASSERT_EQ(obs.turns.size(), 1u);
  expect_same(obs.points[0], p0);  // in step order
  expect_same(obs.points[1], p1);
  expect_same(obs.turns[0], t0);
  EXPECT_TRUE(same_bits(obs.site.latitude, sample_header(4).site.latitude));
  EXPECT_EQ(s->first_incomplete_step(id), 3u);
}

// The fixture a sequencer's tests reuse: the store holds exactly run_plan's observations, and
// each step's frames are the ones its summary was made of.
// The shipped plan with a shorter dwell, filled into a fresh store from a default-noise world.
struct FilledStore {
  std::unique_ptr<RunStore> store;
  sim::World world;
  calib::Plan plan;
  std::string text;
  test_fixture::FilledRun filled;
};
FilledStore filled_store(const std::string& path, std::uint64_t seed, std::size_t dwell_frames) {
  const std::string plan_path = FOGCAL_SOURCE_DIR "/plans/six-position-24.toml";
  const std::string text = read_text(plan_path);
  calib::Plan plan = bench::parse_plan(text, plan_path);
  for (auto& st : plan.steps)
    if (auto* p = std::get_if<calib::StaticStep>(&st)) p->dwell_frames = dwell_frames;
  sim::WorldOptions o;
  o.seed = seed;
  FilledStore f{RunStore::open(path), sim::World(sim::random_world(o)), plan, text, {}};
  f.filled = test_fixture::fill_store(*f.store, f.world, f.plan, f.text);
  return f;
}

TEST(RunStore, FilledFromRunPlan) {
  TempDir d;
  FilledStore setup = filled_store(d.file("runs.db"), 21, 40);
  const auto& s = setup.store;
  const auto& filled = setup.filled;
  const calib::Plan& plan = setup.plan;
  const auto obs = s->observations(filled.run);
  ASSERT_EQ(obs.points.size(), filled.observations.points.size());
  ASSERT_EQ(obs.turns.size(), filled.observations.turns.size());
  for (std::size_t k = 0; k < obs.points.size(); ++k) expect_same(obs.points[k], filled.observations.points[k]);
  for (std::size_t k = 0; k < obs.turns.size(); ++k) expect_same(obs.turns[k], filled.observations.turns[k]);
  EXPECT_EQ(s->run(filled.run).status, bench::RunStatus::Complete);
  EXPECT_EQ(s->first_incomplete_step(filled.run), plan.steps.size());

  std::size_t point = 0, turn = 0;
  for (std::size_t i = 0; i < plan.steps.size(); ++i) {
    const auto frames = read_frames(*s, filled.run, i, -1);
    EXPECT_EQ(frames, filled.frames[i]);
    Eigen::Vector3d gyro = Eigen::Vector3d::Zero();
    for (const auto& f : frames)
      for (int k = 0; k < 3; ++k) gyro[k] += f.gyro[k];
    if (std::holds_alternative<calib::StaticStep>(plan.steps[i])) {
      const auto& p = obs.points[point++];
      ASSERT_EQ(frames.size(), p.samples);
      // Whole counts with the remainder carried: the sum is within one count of the true sum.
      EXPECT_LE((gyro - p.gyro_rate * p.duration).cwiseAbs().maxCoeff(), 1.0 + 1e-6) << "step " << i;
    } else {
      const auto& t = obs.turns[turn++];
      ASSERT_EQ(frames.size(), t.samples);
      EXPECT_LE((gyro - t.gyro_counts).cwiseAbs().maxCoeff(), 1.0 + 1e-6) << "step " << i;
    }
  }
}

// A writer SIGKILLed mid-run: everything it reported committed is there after reopening, and
// the store opens cleanly.
TEST(RunStore, SurvivesAKilledWriter) {
  TempDir d;
  const std::string path = d.file("runs.db");
  int pipe_fd[2];
  ASSERT_EQ(pipe(pipe_fd), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(pipe_fd[0]);
    try {
      std::mt19937_64 rng(99);
      auto s = RunStore::open(path);
      const auto id = s->begin_run(sample_header(1000000));
      for (std::uint32_t step = 0;; ++step) {
        s->append_frames(id, step, 0, random_frames(rng, step * 100, 100));
        bench::StepRecord r;
        r.index = step;
        r.summary = random_point(rng);
        s->complete_step(id, r);
        if (write(pipe_fd[1], &step, sizeof step) != sizeof step) _exit(3);
      }
    } catch (...) {
      _exit(2);
    }
  }
  close(pipe_fd[1]);
  std::uint32_t last = 0;
  for (int k = 0; k < 30; ++k) ASSERT_EQ(read(pipe_fd[0], &last, sizeof last), static_cast<ssize_t>(sizeof last));
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer ended by itself, status " << status;
  // Drain what it reported before the kill landed.
  std::uint32_t v;
  while (read(pipe_fd[0], &v, sizeof v) == static_cast<ssize_t>(sizeof v)) last = v;
  close(pipe_fd[0]);

  auto s = RunStore::open_existing(path);
  const auto id = *s->latest_run();
  const auto steps = s->steps(id);
  ASSERT_GE(steps.size(), static_cast<std::size_t>(last) + 1);
  // Whatever is there is whole: each completed step has all 100 of its frames.
  for (const auto& r : steps) {
    std::size_t n = 0;
    s->for_each_frame(id, r.index, 0, [&](const wire::probe::DataFrame& f) {
      EXPECT_EQ(f.sequence, r.index * 100 + n);
      ++n;
    });
    EXPECT_EQ(n, 100u) << "step " << r.index;
  }
  EXPECT_EQ(s->first_incomplete_step(id), steps.size());
}

TEST(RunStore, SchemaIsVersionedWalAndIdentified) {
  TempDir d;
  const std::string path = d.file("runs.db");
  RunStore::open(path);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  const auto pragma = [&](const char* sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK);
    EXPECT_EQ(sqlite3_step(st), SQLITE_ROW);
    std::string v = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    return v;
  };
  EXPECT_EQ(pragma("PRAGMA application_id"), std::to_string(0x46474331));
  EXPECT_EQ(pragma("PRAGMA user_version"), "5");
  EXPECT_EQ(pragma("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(pragma("SELECT group_concat(name, ',') FROM (SELECT name FROM sqlite_schema WHERE type = 'table' "
                   "ORDER BY name)"),
            "attitude_frames,events,frame_chunks,runs,solutions,steps,uploads,verifications");
  // A newer schema is refused, naming the file.
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version = 6", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(error_of([&] { RunStore::open(path); }),
            path + ": run store schema version 6 is newer than this fogcal reads (5)");
}

int user_version(const std::string& path);
std::string one_text(const std::string& path, const std::string& sql);

// ---- Frame chunks of schema versions 1 to 4 (docs/run-store.md §Frame chunks), written here from the
// page's description, not by the store's code: `zlib` (compress2 of the 42-byte payloads,
// concatenated) or `raw`.

std::vector<std::uint8_t> v3_payloads(std::span<const wire::probe::DataFrame> frames) {
  std::vector<std::uint8_t> raw;
  for (const auto& f : frames) {
    const std::vector<std::uint8_t> packet = wire::probe::encode_data(f);
    raw.insert(raw.end(), packet.begin() + static_cast<std::ptrdiff_t>(wire::probe::kHeaderSize),
               packet.end() - static_cast<std::ptrdiff_t>(wire::probe::kTrailerSize));
  }
  return raw;
}

std::vector<std::uint8_t> v3_zlib(const std::vector<std::uint8_t>& raw) {
  uLongf n = compressBound(static_cast<uLong>(raw.size()));
  std::vector<std::uint8_t> out(n);
  EXPECT_EQ(compress2(out.data(), &n, raw.data(), static_cast<uLong>(raw.size()), 6), Z_OK);
  out.resize(n);
  return out;
}

sqlite3* open_db(const std::string& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  return db;
}

void exec_sql(sqlite3* db, const std::string& sql) {
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "") << " in " << sql;
  sqlite3_free(err);
}

// Makes a store what schema version 4 wrote: every attempt's frames (as the store reads them) in
// chunks of at most 4096, `zlib`, or `raw` for the attempts of `raw_steps`; the table with
// version 4's CHECK (that of versions 1 to 4); user_version 4.
void make_version4(const std::string& path, const std::set<std::int64_t>& raw_steps = {}) {
  struct Attempt {
    std::int64_t run, step;
    int attempt;
    std::vector<wire::probe::DataFrame> frames;
  };
  std::vector<Attempt> all;
  {
    sqlite3* db = open_db(path);
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, "SELECT DISTINCT run, step, attempt FROM frame_chunks ORDER BY run, step, attempt", -1,
                                 &st, nullptr),
              SQLITE_OK);
    while (sqlite3_step(st) == SQLITE_ROW)
      all.push_back({sqlite3_column_int64(st, 0), sqlite3_column_int64(st, 1), sqlite3_column_int(st, 2), {}});
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  {
    auto s = RunStore::open_existing(path);
    for (Attempt& a : all) a.frames = read_frames(*s, a.run, static_cast<std::size_t>(a.step), a.attempt);
  }
  // The table as versions 1 to 4 made it: version 5 widened the CHECK of `encoding`, nothing else.
  std::string table = one_text(path, "SELECT sql FROM sqlite_schema WHERE name = 'frame_chunks'");
  const std::string v5 = "CHECK (encoding IN ('raw', 'zlib', 'columns'))";
  const std::size_t at = table.find(v5);
  ASSERT_NE(at, std::string::npos) << table;
  table.replace(at, v5.size(), "CHECK (encoding IN ('raw', 'zlib'))");
  sqlite3* db = open_db(path);
  exec_sql(db, "BEGIN; DROP INDEX frame_chunks_by_attempt; DROP TABLE frame_chunks; " + table +
                   "; CREATE INDEX frame_chunks_by_attempt ON frame_chunks (run, step, attempt, id);");
  sqlite3_stmt* ins = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db,
                               "INSERT INTO frame_chunks (run, step, attempt, frame_count, first_sequence, last_sequence, "
                               "encoding, raw_bytes, data, written_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, "
                               "'2026-12-01T00:00:00Z')",
                               -1, &ins, nullptr),
            SQLITE_OK);
  for (const Attempt& a : all)
    for (std::size_t b = 0; b < a.frames.size(); b += 4096) {
      const auto chunk = std::span(a.frames).subspan(b, std::min<std::size_t>(4096, a.frames.size() - b));
      const std::vector<std::uint8_t> raw = v3_payloads(chunk);
      const bool zipped = !raw_steps.contains(a.step);
      const std::vector<std::uint8_t> data = zipped ? v3_zlib(raw) : raw;
      sqlite3_reset(ins);
      sqlite3_bind_int64(ins, 1, a.run);
      sqlite3_bind_int64(ins, 2, a.step);
      sqlite3_bind_int(ins, 3, a.attempt);
      sqlite3_bind_int64(ins, 4, static_cast<std::int64_t>(chunk.size()));
      sqlite3_bind_int64(ins, 5, chunk.front().sequence);
      sqlite3_bind_int64(ins, 6, chunk.back().sequence);
      sqlite3_bind_text(ins, 7, zipped ? "zlib" : "raw", -1, SQLITE_STATIC);
      sqlite3_bind_int64(ins, 8, static_cast<std::int64_t>(raw.size()));
      sqlite3_bind_blob(ins, 9, data.data(), static_cast<int>(data.size()), SQLITE_TRANSIENT);
      EXPECT_EQ(sqlite3_step(ins), SQLITE_DONE);
    }
  sqlite3_finalize(ins);
  exec_sql(db, "PRAGMA user_version = 4; COMMIT;");
  sqlite3_close(db);
}

std::string one_text(const std::string& path, const std::string& sql) {
  sqlite3* db = open_db(path);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK);
  std::string v;
  if (sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0))
    v = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

// One gyro axis of an attempt pulled with read_gyro, a few frames at a time.
std::pair<std::vector<std::uint32_t>, std::vector<std::int32_t>> read_axis(const RunStore& s, std::int64_t run, std::size_t step,
                                                                          int attempt, std::size_t axis, std::size_t pull) {
  auto reader = s.read_frames(run, step, attempt);
  std::vector<std::uint32_t> seq(pull), all_seq;
  std::vector<std::int32_t> counts(pull), all_counts;
  while (const std::size_t n = reader->read_gyro(axis, seq, counts)) {
    all_seq.insert(all_seq.end(), seq.begin(), seq.begin() + static_cast<std::ptrdiff_t>(n));
    all_counts.insert(all_counts.end(), counts.begin(), counts.begin() + static_cast<std::ptrdiff_t>(n));
  }
  return {all_seq, all_counts};
}

// The same axis, the first `before` frames with read_gyro, the rest with read_gyro_counts (whose
// chunks' sequence columns are not inflated): the counts of every frame, in order.
std::vector<std::int32_t> read_counts_after(const RunStore& s, std::int64_t run, std::size_t step, int attempt,
                                            std::size_t axis, std::size_t before, std::size_t pull) {
  auto reader = s.read_frames(run, step, attempt);
  std::vector<std::uint32_t> seq(before);
  std::vector<std::int32_t> counts(std::max(before, pull));
  std::vector<std::int32_t> all(counts.begin(), counts.begin() + static_cast<std::ptrdiff_t>(reader->read_gyro(axis, seq, std::span(counts).first(before))));
  while (const std::size_t n = reader->read_gyro_counts(axis, std::span(counts).first(pull)))
    all.insert(all.end(), counts.begin(), counts.begin() + static_cast<std::ptrdiff_t>(n));
  std::vector<std::int32_t> more(1);
  EXPECT_THROW(reader->read_gyro(axis, seq, more), std::logic_error);
  return all;
}

// Frames at the edges of every field: extremes, sign changes, the sequence and the clock wrapping.
std::vector<wire::probe::DataFrame> edge_frames(std::mt19937_64& rng, std::size_t n) {
  std::vector<wire::probe::DataFrame> out = random_frames(rng, 0xffffff00u, n);
  constexpr std::int32_t lo = std::numeric_limits<std::int32_t>::min(), hi = std::numeric_limits<std::int32_t>::max();
  for (std::size_t k = 0; k < n; ++k) {
    auto& f = out[k];
    switch (k % 5) {
      case 0: f.gyro = {lo, hi, 0}; f.accel = {hi, lo, -1}; f.time_us = 0; f.status = 0xffff; break;
      case 1: f.gyro = {hi, lo, -1}; f.accel = {lo, hi, 1}; f.time_us = ~std::uint64_t{0}; break;
      case 2: f.gyro_temperature_cdeg = std::numeric_limits<std::int16_t>::min(); f.accel_temperature_cdeg = std::numeric_limits<std::int16_t>::max(); break;
      case 3: f.gyro_temperature_cdeg = std::numeric_limits<std::int16_t>::max(); f.accel_temperature_cdeg = std::numeric_limits<std::int16_t>::min(); break;
      default: break;  // random
    }
  }
  return out;
}

// Every frame comes back bit for bit from `columns` chunks, whole and one gyro axis at a time,
// whatever the fields hold and however the calls split them into chunks; the rows are `columns`.
TEST(RunStore, ColumnChunksRoundTripBitForBit) {
  TempDir d;
  const std::string path = d.file("runs.db");
  std::mt19937_64 rng(11);
  auto s = RunStore::open(path);
  const auto id = s->begin_run(sample_header(2));
  std::vector<wire::probe::DataFrame> want;
  for (std::size_t n : {1u, 4095u, 4096u, 4097u, 9000u, 2u}) {
    const std::vector<wire::probe::DataFrame> f = edge_frames(rng, n);
    s->append_frames(id, 0, 0, f);
    want.insert(want.end(), f.begin(), f.end());
  }
  s->append_frames(id, 1, 0, random_frames(rng, 7, 100));  // another step, not mixed in
  EXPECT_EQ(read_frames(*s, id, 0, 0), want);
  for (std::size_t axis = 0; axis < 3; ++axis)
    for (std::size_t pull : {1u, 1000u, 5000u}) {
      const auto [seq, counts] = read_axis(*s, id, 0, 0, axis, pull);
      ASSERT_EQ(seq.size(), want.size());
      for (std::size_t k = 0; k < want.size(); ++k) {
        ASSERT_EQ(seq[k], want[k].sequence) << k;
        ASSERT_EQ(counts[k], want[k].gyro[axis]) << k;
      }
      for (std::size_t before : {1u, 4096u, 4100u, 20000u}) {  // within the first batch of rows and after it
        const std::vector<std::int32_t> alone = read_counts_after(*s, id, 0, 0, axis, before, pull);
        ASSERT_EQ(alone.size(), want.size()) << before;
        for (std::size_t k = 0; k < want.size(); ++k) ASSERT_EQ(alone[k], want[k].gyro[axis]) << before << " " << k;
      }
    }
  EXPECT_EQ(one_text(path, "SELECT group_concat(DISTINCT encoding) FROM frame_chunks"), "columns");
  EXPECT_EQ(one_text(path, "SELECT sum(frame_count) FROM frame_chunks WHERE step = 0"), std::to_string(want.size()));
  EXPECT_EQ(one_text(path, "SELECT sum(raw_bytes) FROM frame_chunks WHERE step = 0"), std::to_string(42 * want.size()));
}

// A record step's frames (a constant rate, white noise of 5 counts, the clock and sequence in
// step) take far less room as columns than as version 4's zlib of the payloads: the deltas of
// the counts are a few bits, those of the sequence and clock constant.
TEST(RunStore, ColumnChunksOfARecordAreSmall) {
  TempDir d;
  const std::string path = d.file("runs.db");
  std::mt19937_64 rng(12);
  std::normal_distribution<double> g(0.0, 5.0);
  std::vector<wire::probe::DataFrame> frames(40000);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    auto& f = frames[k];
    f.sequence = static_cast<std::uint32_t>(k);
    f.time_us = (k + 1) * 10'000;
    f.gyro = {static_cast<std::int32_t>(std::lround(g(rng))), static_cast<std::int32_t>(std::lround(g(rng))),
              100 + static_cast<std::int32_t>(std::lround(g(rng)))};
    f.accel = {static_cast<std::int32_t>(std::lround(g(rng))), static_cast<std::int32_t>(std::lround(g(rng))),
               1'000'000 + static_cast<std::int32_t>(std::lround(g(rng)))};
    f.gyro_temperature_cdeg = 2500;
    f.accel_temperature_cdeg = 2510;
  }
  {
    auto s = RunStore::open(path);
    s->append_frames(s->begin_run(sample_header(1)), 0, 0, frames);
  }
  std::size_t zlib = 0;
  for (std::size_t b = 0; b < frames.size(); b += 4096)
    zlib += v3_zlib(v3_payloads(std::span(frames).subspan(b, std::min<std::size_t>(4096, frames.size() - b)))).size();
  const std::size_t columns = std::stoul(one_text(path, "SELECT sum(length(data)) FROM frame_chunks"));
  // Six channels of white noise σ = 5: its delta has σ = 7.1, ≈ 4.9 bits of entropy a value,
  // 3.7 bytes a frame at best; zlib of the 42-byte payloads keeps the random low bytes of every
  // field and its framing (≈ 2× that at least).
  EXPECT_LT(columns, zlib / 2) << columns << " vs " << zlib;
  EXPECT_GT(columns, frames.size() * 3);  // no better than the entropy allows: the test measures what it says
}

// A `columns` chunk that does not decode (cut short, or a section longer than the blob) is
// refused as a corrupt store, never read as other frames.
TEST(RunStore, DamagedColumnChunkIsRefused) {
  TempDir d;
  const std::string path = d.file("runs.db");
  std::mt19937_64 rng(14);
  std::int64_t id = 0;
  {
    auto s = RunStore::open(path);
    id = s->begin_run(sample_header(1));
    s->append_frames(id, 0, 0, random_frames(rng, 0, 100));
  }
  for (const char* damage : {"UPDATE frame_chunks SET data = substr(data, 1, length(data) - 1)",
                             "UPDATE frame_chunks SET data = CAST(x'ffffffff' || substr(data, 5) AS BLOB)",
                             "UPDATE frame_chunks SET frame_count = 99, raw_bytes = 99 * 42"}) {
    TempDir copy_dir;
    const std::string copy = copy_dir.file("copy.db");
    fs::copy_file(path, copy);
    sqlite3* db = open_db(copy);
    exec_sql(db, damage);
    sqlite3_close(db);
    auto s = RunStore::open_existing(copy);
    EXPECT_NE(error_of([&] { read_frames(*s, id, 0, 0); }).find(copy + ": corrupt run store: a frame chunk whose columns do not decode"),
              std::string::npos)
        << damage;
    EXPECT_NE(error_of([&] { read_axis(*s, id, 0, 0, 1, 10); }).find("corrupt run store"), std::string::npos) << damage;
  }
}

// On two threads a gyro axis is read a batch of 32 rows at a time, each batch decoded by the
// reader's worker and the reading thread while the next batch is fetched: every frame's count and
// sequence in order, as on one thread, across batch boundaries (75 rows: two whole batches and a
// short one); a damaged row decoded on either thread, in the first batch or a prefetched one, is
// refused as a corrupt store.
TEST(RunStore, GyroBatchesReadOnTwoThreadsAsOnOne) {
  TempDir d;
  const std::string path = d.file("runs.db");
  std::mt19937_64 rng(15);
  std::int64_t id = 0;
  std::vector<wire::probe::DataFrame> want;
  {
    auto s = RunStore::open(path);
    id = s->begin_run(sample_header(1));
    for (int row = 0; row < 75; ++row) {
      const std::vector<wire::probe::DataFrame> f = random_frames(rng, static_cast<std::uint32_t>(want.size()), row == 40 ? 17 : 4096);
      s->append_frames(id, 0, 0, f);
      want.insert(want.end(), f.begin(), f.end());
    }
  }
  ASSERT_EQ(one_text(path, "SELECT count(*) FROM frame_chunks"), "75");
  auto s = RunStore::open_existing(path);
  for (int threads : {1, 2})
    for (std::size_t pull : {1000u, 200000u}) {
      auto reader = s->read_frames(id, 0, 0);
      reader->set_threads(threads);
      std::vector<std::uint32_t> seq(pull);
      std::vector<std::int32_t> counts(pull);
      std::vector<std::uint32_t> got_seq;
      std::vector<std::int32_t> got;
      const std::size_t first = reader->read_gyro(2, seq, counts);  // the first batch with its sequences
      got_seq.assign(seq.begin(), seq.begin() + static_cast<std::ptrdiff_t>(first));
      got.assign(counts.begin(), counts.begin() + static_cast<std::ptrdiff_t>(first));
      while (const std::size_t n = reader->read_gyro_counts(2, counts))
        got.insert(got.end(), counts.begin(), counts.begin() + static_cast<std::ptrdiff_t>(n));
      ASSERT_EQ(got.size(), want.size()) << threads << " " << pull;
      for (std::size_t k = 0; k < want.size(); ++k) ASSERT_EQ(got[k], want[k].gyro[2]) << threads << " " << k;
      for (std::size_t k = 0; k < got_seq.size(); ++k) ASSERT_EQ(got_seq[k], want[k].sequence) << k;
      EXPECT_THROW(reader->read(std::span<wire::probe::DataFrame>()), std::logic_error);
    }
  for (int damaged : {3, 31, 32, 50, 74}) {  // first batch (either half), second batch's first row, the prefetched batches
    TempDir copy_dir;
    const std::string copy = copy_dir.file("copy.db");
    fs::copy_file(path, copy);
    sqlite3* db = open_db(copy);
    exec_sql(db, "UPDATE frame_chunks SET data = substr(data, 1, length(data) - 1) WHERE id = (SELECT id FROM frame_chunks "
                 "ORDER BY id LIMIT 1 OFFSET " + std::to_string(damaged) + ")");
    sqlite3_close(db);
    auto c = RunStore::open_existing(copy);
    auto reader = c->read_frames(id, 0, 0);
    reader->set_threads(2);
    std::vector<std::int32_t> counts(100000);
    EXPECT_NE(error_of([&] { while (reader->read_gyro_counts(2, counts) > 0) {} }).find(copy + ": corrupt run store"), std::string::npos)
        << damaged;
  }
}

// Makes a store what an older fogcal wrote: version 4 (`zlib` frame chunks, no `columns`), version 3
// (also no runs.probe_type), version 2 (fogcal 0.1 with solutions and uploads: `steps` without
// stations, no attitude frames, no verifications) or version 1 (neither solutions nor uploads).
// The `steps` table as those versions created it; the attempts of `raw_steps` in `raw` chunks.
void make_older(const std::string& path, int version, const std::set<std::int64_t>& raw_steps = {}) {
  make_version4(path, raw_steps);
  if (version == 4) return;
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  if (version == 3) {
    char* err = nullptr;
    EXPECT_EQ(sqlite3_exec(db, "BEGIN; ALTER TABLE runs DROP COLUMN probe_type; PRAGMA user_version = 3; COMMIT;", nullptr,
                           nullptr, &err),
              SQLITE_OK)
        << (err ? err : "");
    sqlite3_free(err);
    sqlite3_close(db);
    return;
  }
  const std::string v2_columns =
      "run, step, attempt, kind, up, heading_rad, azimuth_rad, inclination_rad, toolface_rad, samples, duration_s, "
      "start_time_s, accel_x_counts_per_s, accel_y_counts_per_s, accel_z_counts_per_s, gyro_x_counts_per_s, "
      "gyro_y_counts_per_s, gyro_z_counts_per_s, accel_spread_x_counts_per_s, accel_spread_y_counts_per_s, "
      "accel_spread_z_counts_per_s, gyro_spread_x_counts_per_s, gyro_spread_y_counts_per_s, "
      "gyro_spread_z_counts_per_s, temperature_degc, angle_rad, motion_start_s, peak_rate_rad_per_s, "
      "accel_rad_per_s2, gyro_x_counts, gyro_y_counts, gyro_z_counts, accel_x_counts, accel_y_counts, "
      "accel_z_counts, first_sequence, last_sequence, crc_errors, frames_missing, completed_at";
  std::string steps(bench::detail::steps_table_v1());  // the `steps` table as versions 1 and 2 wrote it
  const std::string create = "CREATE TABLE steps (";
  ASSERT_NE(steps.find(create), std::string::npos);
  steps.replace(steps.find(create), create.size(), "CREATE TABLE steps_old (");
  std::string sql = R"sql(
BEGIN;
ALTER TABLE runs DROP COLUMN probe_type;
DROP TABLE verifications;
DROP TABLE attitude_frames;
)sql" + steps;
  sql += "INSERT INTO steps_old (" + v2_columns + ") SELECT " + v2_columns + " FROM steps;\n";
  sql += "DROP TABLE steps; ALTER TABLE steps_old RENAME TO steps;\n";
  if (version == 1) sql += "DROP TABLE uploads; DROP INDEX solutions_by_run; DROP TABLE solutions;\n";
  sql += "PRAGMA user_version = " + std::to_string(version) + "; COMMIT;";
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}

int user_version(const std::string& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr), SQLITE_OK);
  EXPECT_EQ(sqlite3_step(st), SQLITE_ROW);
  const int v = sqlite3_column_int(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

// A version-2 store is migrated in place when opened: `steps` is rebuilt to take stations with
// every row as it was (bit for bit), attitude frames and verifications can be kept, user_version
// becomes 5 (through 3 and 4).
TEST(RunStore, Version2StoreIsMigrated) {
  TempDir d;
  const std::string path = d.file("v2.db");
  std::vector<bench::StepRecord> before;
  std::int64_t id = 0;
  {
    FilledStore setup = filled_store(path, 5, 30);
    id = setup.filled.run;
    before = setup.store->steps(id);
  }
  make_older(path, 2);
  ASSERT_EQ(user_version(path), 2);
  {
    auto s = RunStore::open_existing(path);
    const std::vector<bench::StepRecord> after = s->steps(id);
    ASSERT_EQ(after.size(), before.size());
    for (std::size_t i = 0; i < after.size(); ++i) {
      EXPECT_EQ(after[i].index, before[i].index);
      EXPECT_EQ(after[i].noise_record, before[i].noise_record);
      EXPECT_FALSE(after[i].station);
      EXPECT_EQ(after[i].completed_at, before[i].completed_at);
      if (const auto* p = std::get_if<calib::StaticPoint>(&before[i].summary)) {
        const auto& q = std::get<calib::StaticPoint>(after[i].summary);
        EXPECT_EQ(q.accel_rate, p->accel_rate);
        EXPECT_EQ(q.gyro_spread, p->gyro_spread);
        EXPECT_EQ(q.encoder.azimuth, p->encoder.azimuth);
      } else {
        EXPECT_EQ(std::get<calib::RateTurn>(after[i].summary).gyro_counts,
                  std::get<calib::RateTurn>(before[i].summary).gyro_counts);
      }
    }
    EXPECT_EQ(s->observations(id).points.size(), 24u);
    EXPECT_TRUE(s->verifications().empty());
    EXPECT_TRUE(s->attitude_frames(id, 0, 0).empty());
  }
  EXPECT_EQ(user_version(path), 5);
}

// A version-3 store gains runs.probe_type: its runs read as the simulated type's mapping and
// temperature scale with their two nominal columns for all three channels (what a version-3
// fogcal meant by them), and a new run keeps its whole type.
TEST(RunStore, Version3StoreIsMigrated) {
  TempDir d;
  const std::string path = d.file("v3.db");
  std::int64_t id = 0;
  {
    auto s = RunStore::open(path);
    bench::RunHeader h = sample_header(3);
    h.probe_type.accel.counts_per_unit.fill(20000.0);
    h.probe_type.gyro.counts_per_unit.fill(1.0e6);
    id = s->begin_run(h);
  }
  make_older(path, 3);
  ASSERT_EQ(user_version(path), 3);
  auto s = RunStore::open_existing(path);
  EXPECT_EQ(user_version(path), 5);
  const bench::RunHeader old = s->run(id);
  EXPECT_EQ(old.probe_type.nominal().accel, Eigen::Vector3d::Constant(20000.0));
  EXPECT_EQ(old.probe_type.nominal().gyro, Eigen::Vector3d::Constant(1.0e6));
  EXPECT_TRUE(old.probe_type.gyro.is_identity() && old.probe_type.accel.is_identity());
  EXPECT_EQ(old.probe_type.temperature_degc_per_count, 0.01);
  bench::RunHeader h = sample_header(3);  // mapped, signed, per-channel scales
  const std::int64_t next = s->begin_run(h);
  EXPECT_TRUE(s->run(next).probe_type.same_as(h.probe_type));
  EXPECT_FALSE(s->run(next).probe_type.gyro.is_identity());
}

// Verification stations, the probe's attitude frames and verifications are kept: a station is a
// step with its frames and summary that is never an observation for the solvers.
TEST(RunStore, StationsAttitudeFramesAndVerificationsAreKept) {
  TempDir d;
  auto s = RunStore::open(d.file("runs.db"));
  bench::RunHeader h = sample_header(2);
  const std::int64_t id = s->begin_run(h);
  bench::StepRecord r;
  r.index = 0;
  calib::StaticPoint p;
  p.up = model::UpAxis::PlusX;
  p.heading = 1.5;
  p.accel_rate = Eigen::Vector3d(1e5, 2.0, 3.0);
  p.samples = 10;
  r.summary = p;
  r.station = calib::StandAngles{1.5, 0.5, 0.7853981633974483};
  s->complete_step(id, r);
  wire::probe::AttitudeFrame a;
  a.sequence = 41;
  a.time_us = 4200000;
  a.frames = 40;
  a.inclination_udeg = 30'000'000;
  a.azimuth_udeg = 123'456'789;
  wire::probe::AttitudeFrame none;
  none.sequence = 51;
  none.status = wire::probe::attitude_status::kMoving;
  s->append_attitude_frames(id, 0, 0, std::vector{a, none});
  s->append_attitude_frames(id, 1, 2, std::vector{a});
  const auto back = s->steps(id);
  ASSERT_EQ(back.size(), 1u);
  ASSERT_TRUE(back[0].station);
  EXPECT_EQ(back[0].station->azimuth, 1.5);
  EXPECT_EQ(back[0].station->inclination, 0.5);
  EXPECT_EQ(back[0].station->toolface, 0.7853981633974483);
  EXPECT_TRUE(s->observations(id).points.empty());  // never an observation
  EXPECT_EQ(s->attitude_frames(id, 0, -1), (std::vector{a, none}));  // −1: the completed attempt
  EXPECT_EQ(s->attitude_frames(id, 1, 2), std::vector{a});
  EXPECT_TRUE(s->attitude_frames(id, 1, 0).empty());
  EXPECT_THROW(s->attitude_frames(id, 1, -1), StoreError);  // step 1 is not completed
  r.noise_record = true;
  r.index = 1;
  EXPECT_THROW(s->complete_step(id, r), StoreError);  // a record or a station, not both

  bench::VerificationRecord v;
  v.run = id;
  v.calibration_run = 99;  // not in this store: kept as unknown
  v.software_version = "0.1.0";
  v.git_commit = "unknown";
  v.coefficient_file = "/tmp/FOG-1.json";
  v.coefficients_sha256 = std::string(64, 'a');
  v.coefficients_json = "{}";
  v.stations = 1;
  v.specification = true;
  v.result = "{\"stations\": []}";
  const std::int64_t vid = s->save_verification(v);
  const auto all = s->verifications();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].id, vid);
  EXPECT_FALSE(all[0].calibration_run);
  EXPECT_TRUE(all[0].specification);
  EXPECT_FALSE(all[0].target);
  EXPECT_EQ(all[0].result, v.result);
  EXPECT_FALSE(all[0].verified_at.empty());
  v.run = 77;
  EXPECT_THROW(s->save_verification(v), StoreError);
}

// A version-1 store (no solutions, no uploads) is migrated in place when opened: its runs, steps
// and frames stay as they were, the new tables appear, user_version becomes 5.
TEST(RunStore, Version1StoreIsMigrated) {
  TempDir d;
  const std::string path = d.file("v1.db");
  std::int64_t id = 0;
  {
    auto s = RunStore::open(path);
    id = s->begin_run(sample_header(3));
    s->log_event(id, "before the migration");
  }
  make_older(path, 1);  // what fogcal 0.1.0 wrote
  ASSERT_EQ(user_version(path), 1);
  {
    auto s = RunStore::open_existing(path);
    EXPECT_EQ(s->run(id).probe_serial, "FOG-0042");
    EXPECT_FALSE(s->latest_solution(id));
    EXPECT_TRUE(s->uploads().empty());
    EXPECT_TRUE(s->verifications().empty());
  }
  EXPECT_EQ(user_version(path), 5);  // through versions 2, 3 and 4, in one transaction
}

// A store of each older version (1 to 4, its frames as `zlib` and `raw` chunks) opens and is
// migrated to version 5 in one step: its frames read back bit for bit, whole and one gyro axis at
// a time, the CHECK of frame_chunks.encoding takes `columns`, and new frames of the same attempt
// go in as `columns` after the old ones.
TEST(RunStore, EveryOlderVersionMigratesWithItsFrames) {
  for (int version = 1; version <= 4; ++version) {
    SCOPED_TRACE("version " + std::to_string(version));
    TempDir d;
    const std::string path = d.file("old.db");
    std::mt19937_64 rng(20 + static_cast<std::uint64_t>(version));
    std::int64_t id = 0;
    std::vector<wire::probe::DataFrame> zipped, raw;
    {
      auto s = RunStore::open(path);
      id = s->begin_run(sample_header(3));
      zipped = edge_frames(rng, 5000);
      raw = random_frames(rng, 9, 300);
      s->append_frames(id, 0, 0, zipped);
      s->append_frames(id, 1, 1, raw);
    }
    make_older(path, version, {1});
    ASSERT_EQ(user_version(path), version);
    ASSERT_EQ(one_text(path, "SELECT group_concat(encoding) FROM (SELECT encoding FROM frame_chunks GROUP BY encoding ORDER BY min(id))"), "zlib,raw");
    {
      auto s = RunStore::open_existing(path);
      EXPECT_EQ(user_version(path), 5);
      EXPECT_EQ(read_frames(*s, id, 0, 0), zipped);
      EXPECT_EQ(read_frames(*s, id, 1, 1), raw);
      const auto [seq, counts] = read_axis(*s, id, 0, 0, 0, 999);
      ASSERT_EQ(seq.size(), zipped.size());
      for (std::size_t k = 0; k < zipped.size(); ++k) {
        ASSERT_EQ(seq[k], zipped[k].sequence);
        ASSERT_EQ(counts[k], zipped[k].gyro[0]);
      }
      const std::vector<wire::probe::DataFrame> more = random_frames(rng, 6000, 100);
      s->append_frames(id, 0, 0, more);
      std::vector<wire::probe::DataFrame> all = zipped;
      all.insert(all.end(), more.begin(), more.end());
      EXPECT_EQ(read_frames(*s, id, 0, 0), all);
      EXPECT_EQ(s->run(id).probe_serial, "FOG-0042");
    }
    EXPECT_EQ(one_text(path, "SELECT group_concat(encoding) FROM (SELECT encoding FROM frame_chunks WHERE step = 0 "
                             "GROUP BY encoding ORDER BY min(id))"),
              "zlib,columns");
    EXPECT_NE(one_text(path, "SELECT sql FROM sqlite_schema WHERE name = 'frame_chunks'").find("'raw', 'zlib', 'columns'"),
              std::string::npos);  // the CHECK widened in place (no row copied)
    EXPECT_EQ(one_text(path, "PRAGMA integrity_check"), "ok");
  }
}

// A full fit kept in the store reads back bit for bit: estimates, σ, the covariance of every
// parameter, the stand, χ², every diagnostic with its residuals.
TEST(RunStore, SolutionsRoundTripBitForBit) {
  TempDir d;
  FilledStore setup = filled_store(d.file("runs.db"), 23, 20);
  const auto& s = setup.store;
  const auto& filled = setup.filled;
  calib::FullFitOptions fo;
  fo.noise = sim::noise_model_of(setup.world.config());
  bench::SavedSolution saved;
  saved.run = filled.run;
  saved.software_version = "0.1.0";
  saved.git_commit = "0123456789abcdef0123456789abcdef01234567";
  saved.noise_source = "test";
  saved.fit = calib::fit_full(s->observations(filled.run), fo);
  EXPECT_FALSE(s->latest_solution(filled.run));
  const std::int64_t first = s->save_solution(saved);
  saved.noise_source = "second";
  const std::int64_t second = s->save_solution(saved);
  EXPECT_GT(second, first);
  const auto back = s->latest_solution(filled.run);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->id, second);  // the latest counts
  EXPECT_EQ(back->noise_source, "second");
  EXPECT_EQ(back->git_commit, saved.git_commit);
  EXPECT_EQ(back->weighting(), "noise model");
  const calib::FullFitResult& a = saved.fit;
  const calib::FullFitResult& b = back->fit;
  auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  ASSERT_EQ(b.values.size(), a.values.size());
  for (std::size_t i = 0; i < a.values.size(); ++i) {
    EXPECT_EQ(b.values[i].name, a.values[i].name);
    EXPECT_EQ(bits(b.values[i].value), bits(a.values[i].value));
    EXPECT_EQ(bits(b.values[i].sigma), bits(a.values[i].sigma));
  }
  EXPECT_EQ(b.parameter_names, a.parameter_names);
  EXPECT_EQ(b.parameter_units, a.parameter_units);
  ASSERT_EQ(b.parameter_covariance.rows(), a.parameter_covariance.rows());
  for (Eigen::Index i = 0; i < a.parameter_covariance.size(); ++i)
    EXPECT_EQ(bits(b.parameter_covariance.data()[i]), bits(a.parameter_covariance.data()[i]));
  for (Eigen::Index i = 0; i < a.parameter_values.size(); ++i)
    EXPECT_EQ(bits(b.parameter_values[i]), bits(a.parameter_values[i]));
  EXPECT_EQ(b.covariance, a.covariance);
  EXPECT_EQ(b.correlation, a.correlation);
  EXPECT_EQ(b.coefficients.accel.axes, a.coefficients.accel.axes);
  EXPECT_EQ(b.coefficients.gyro.scale, a.coefficients.gyro.scale);
  EXPECT_EQ(bits(b.stand.north_offset), bits(a.stand.north_offset));
  EXPECT_EQ(bits(b.stand.tilt_direction_sigma), bits(a.stand.tilt_direction_sigma));
  EXPECT_EQ(bits(b.chi2), bits(a.chi2));
  EXPECT_EQ(b.dof, a.dof);
  ASSERT_EQ(b.diagnostics.size(), a.diagnostics.size());
  for (std::size_t i = 0; i < a.diagnostics.size(); ++i) {
    EXPECT_EQ(bits(b.diagnostics[i].normalised), bits(a.diagnostics[i].normalised));
    EXPECT_EQ(b.diagnostics[i].accel_residual, a.diagnostics[i].accel_residual);
    EXPECT_EQ(b.diagnostics[i].gyro_residual, a.diagnostics[i].gyro_residual);
    EXPECT_EQ(b.diagnostics[i].kind, a.diagnostics[i].kind);
    EXPECT_EQ(b.diagnostics[i].up, a.diagnostics[i].up);
  }
  // The closed form is not kept (no uncertainties), an unknown run is refused.
  saved.method = "closed-form";
  EXPECT_EQ(error_of([&] { s->save_solution(saved); }),
            d.file("runs.db") + ": only full-fit solutions are kept, not 'closed-form'");
  saved.method = "full";
  saved.run = 99;
  EXPECT_EQ(error_of([&] { s->save_solution(saved); }), d.file("runs.db") + ": no run 99");
}

// A fit over temperature is kept whole: the joint fit's polynomials and their terms with σ, the
// degrees chosen and the per-temperature fits, every number bit for bit (fogcal export makes the
// file's temperature model of it, fogcal report its plot).
TEST(RunStore, AFitOverTemperatureRoundTripsBitForBit) {
  TempDir d;
  auto s = RunStore::open(d.file("runs.db"));
  const std::int64_t run = s->begin_run(sample_header(2));
  const test::ThermalRun thermal = test::thermal_run(5, sim::NoisePreset::Default, test::short_plan(100));
  calib::TemperatureFitOptions to;
  to.fit.noise = test::default_noise_model();
  const calib::TemperatureFitResult r = calib::fit_over_temperature(thermal.obs, to);
  ASSERT_EQ(r.set_points.size(), 4u);
  ASSERT_TRUE(r.joint.temperature_model);
  bench::SavedSolution saved;
  saved.run = run;
  saved.fit = r.joint;
  saved.over_temperature = bench::SavedTemperatureFit{r.min_temperature, r.max_temperature, r.degrees, r.set_points, r.fits};
  const std::int64_t id = s->save_solution(saved);
  const auto back = RunStore::open_existing(d.file("runs.db"))->solution(id);
  ASSERT_TRUE(back);
  auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  const calib::FullFitResult& b = back->fit;
  ASSERT_TRUE(b.temperature_model);
  EXPECT_EQ(bits(b.temperature_model->reference_temperature), bits(r.joint.temperature_model->reference_temperature));
  ASSERT_EQ(b.temperature_model->terms.size(), r.joint.temperature_model->terms.size());
  for (std::size_t k = 0; k < b.temperature_model->terms.size(); ++k) {
    const model::TemperatureTerm &x = b.temperature_model->terms[k], &y = r.joint.temperature_model->terms[k];
    EXPECT_EQ(x.coefficient, y.coefficient);
    ASSERT_EQ(x.slopes.size(), y.slopes.size());
    for (std::size_t i = 0; i < x.slopes.size(); ++i) EXPECT_EQ(bits(x.slopes[i]), bits(y.slopes[i]));
  }
  ASSERT_EQ(b.temperature_values.size(), r.joint.temperature_values.size());
  ASSERT_FALSE(b.temperature_values.empty());
  for (std::size_t k = 0; k < b.temperature_values.size(); ++k) {
    EXPECT_EQ(b.temperature_values[k].name, r.joint.temperature_values[k].name);
    EXPECT_EQ(b.temperature_values[k].unit, r.joint.temperature_values[k].unit);
    EXPECT_EQ(bits(b.temperature_values[k].value), bits(r.joint.temperature_values[k].value));
    EXPECT_EQ(bits(b.temperature_values[k].sigma), bits(r.joint.temperature_values[k].sigma));
  }
  EXPECT_EQ(b.parameter_names, r.joint.parameter_names);  // the terms' names after the stand's
  ASSERT_TRUE(back->over_temperature);
  const bench::SavedTemperatureFit& t = *back->over_temperature;
  EXPECT_EQ(bits(t.min_temperature), bits(r.min_temperature));
  EXPECT_EQ(bits(t.max_temperature), bits(r.max_temperature));
  EXPECT_EQ(t.fits, r.fits);
  ASSERT_EQ(t.degrees.size(), r.degrees.size());
  for (std::size_t k = 0; k < t.degrees.size(); ++k) {
    EXPECT_EQ(t.degrees[k].coefficient, r.degrees[k].coefficient);
    EXPECT_EQ(t.degrees[k].degree, r.degrees[k].degree);
    EXPECT_EQ(t.degrees[k].statistics, r.degrees[k].statistics);
  }
  ASSERT_EQ(t.set_points.size(), r.set_points.size());
  for (std::size_t k = 0; k < t.set_points.size(); ++k) {
    const calib::SetPointFit &x = t.set_points[k], &y = r.set_points[k];
    EXPECT_EQ(bits(x.temperature), bits(y.temperature));
    EXPECT_EQ(bits(x.min_temperature), bits(y.min_temperature));
    EXPECT_EQ(x.points, y.points);
    EXPECT_EQ(x.turns, y.turns);
    ASSERT_EQ(x.fit.has_value(), y.fit.has_value()) << y.error;
    ASSERT_TRUE(x.fit);
    EXPECT_FALSE(x.fit->temperature_model);
    for (std::size_t i = 0; i < y.fit->values.size(); ++i) {
      EXPECT_EQ(bits(x.fit->values[i].value), bits(y.fit->values[i].value));
      EXPECT_EQ(bits(x.fit->values[i].sigma), bits(y.fit->values[i].sigma));
    }
  }
  // An ordinary solution has neither.
  saved.fit = r.set_points[0].fit.value();
  saved.over_temperature.reset();
  const auto plain = s->solution(s->save_solution(saved));
  EXPECT_FALSE(plain->fit.temperature_model);
  EXPECT_FALSE(plain->over_temperature);
}

TEST(RunStore, UploadsAreRecorded) {
  TempDir d;
  auto s = RunStore::open(d.file("runs.db"));
  const std::int64_t run = s->begin_run(sample_header(2));
  bench::UploadRecord u;
  u.run = run;
  u.file = "probe.json";
  u.source_sha256 = std::string(64, 'a');
  u.image_sha256 = std::string(64, 'b');
  u.image_crc32 = 0xFFFFFFFFu;
  u.image_bytes = 424;
  u.probe_uri = "tcp://127.0.0.1:4001";
  u.probe_serial = "FOG-0042";
  u.result = "ok";
  u.detail = "stored, read back identical";
  s->record_upload(u);
  u.run = 77;  // a run of another store: recorded without it
  u.result = "refused";
  s->record_upload(u);
  u.result = "maybe";
  EXPECT_EQ(error_of([&] { s->record_upload(u); }), d.file("runs.db") + ": unknown upload result 'maybe'");
  const auto all = s->uploads();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].run, run);
  EXPECT_EQ(all[0].image_crc32, 0xFFFFFFFFu);
  EXPECT_EQ(all[0].image_bytes, 424u);
  EXPECT_EQ(all[0].result, "ok");
  EXPECT_FALSE(all[0].at.empty());
  EXPECT_FALSE(all[1].run);
  EXPECT_EQ(all[1].result, "refused");
}

TEST(RunStore, ForeignFilesAreRefused) {
  TempDir d;
  {
    std::ofstream(d.file("notes.db")) << "kind,up\nstatic,+X\n";
  }
  EXPECT_EQ(error_of([&] { RunStore::open(d.file("notes.db")); }),
            d.file("notes.db") + ": not a fogcal run store (not an SQLite database)");
  EXPECT_EQ(read_text(d.file("notes.db")), "kind,up\nstatic,+X\n");  // untouched

  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(d.file("other.db").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t (x); INSERT INTO t VALUES (1)", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(error_of([&] { RunStore::open(d.file("other.db")); }),
            d.file("other.db") + ": not a fogcal run store (SQLite application_id 0x00000000)");

  EXPECT_EQ(error_of([&] { RunStore::open_existing(d.file("missing.db")); }),
            d.file("missing.db") + ": no such run store");
  EXPECT_FALSE(fs::exists(d.file("missing.db")));
  { std::ofstream(d.file("empty.db")); }
  EXPECT_EQ(error_of([&] { RunStore::open_existing(d.file("empty.db")); }),
            d.file("empty.db") + ": not a fogcal run store (empty file)");
}

}  // namespace
