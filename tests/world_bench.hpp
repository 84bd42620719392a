#pragma once
// In-process test doubles for the sequencer: a Turntable and a ProbeLink over one sim::World (the
// world advances only as frames are read, so a run is deterministic and fast), and a RunStore in
// memory. Faults are injected by the test through public fields.

#include <algorithm>
#include <cmath>
#include <deque>
#include <functional>
#include <map>
#include <set>

#include "fogcal/bench/probe_link.hpp"
#include "fogcal/bench/run_store.hpp"
#include "fogcal/bench/sequencer.hpp"
#include "fogcal/bench/turntable.hpp"
#include "fogcal/sim/world.hpp"

namespace fogcal::doubles {

/// Sequencer options for the in-process doubles: the World advances only as frames are read and
/// is not thread-safe, so the probe is read and the operator asked on the sequencer's thread, the
/// stand polled at every frame, and the host clock is the World's time (frames arrive as made).
inline bench::SequencerOptions in_process_options(const sim::World& world) {
  bench::SequencerOptions o;
  o.poll_period = std::chrono::milliseconds(0);
  o.operator_thread = false;
  o.reader_thread = false;
  o.clock = [&world] { return world.time(); };
  return o;
}

class WorldStand : public bench::Turntable {
 public:
  explicit WorldStand(sim::World& world) : w_(world) {}
  std::string describe() const override { return "world stand"; }
  void connect() override {
    if (refuse_connect > 0) {
      --refuse_connect;
      throw bench::TurntableError(bench::TurntableError::Kind::ConnectionLost, "world stand: connection refused");
    }
  }
  void disconnect() override {}
  int axis_count() const override { return w_.config().stand.axis_count; }
  bench::TurntableState read_state() override {
    if (fail_next_read) {
      fail_next_read = false;
      throw bench::TurntableError(bench::TurntableError::Kind::Timeout, "world stand: no reply within 200 ms");
    }
    bench::TurntableState s;
    for (int a = 0; a < axis_count(); ++a) {
      bench::AxisState x;
      x.enabled = enabled_[static_cast<std::size_t>(a)];
      x.homed = homed_[static_cast<std::size_t>(a)];
      x.moving = w_.moving(a);
      x.in_position = !x.moving;
      x.fault = fault_[static_cast<std::size_t>(a)] != 0;
      x.fault_code = fault_[static_cast<std::size_t>(a)];
      x.position = w_.encoder(a);
      x.velocity = w_.velocity(a);
      s.axes.push_back(x);
    }
    s.estop = estop;
    return s;
  }
  void enable(int axis) override { enabled_.at(static_cast<std::size_t>(axis)) = true; }
  void home(int axis) override {
    w_.move_to(axis, 0.0);
    homed_.at(static_cast<std::size_t>(axis)) = true;
    ++homings;
  }
  void move_to(int axis, double target, double rate, double accel) override {
    const auto& d = w_.config().stand.dynamics[static_cast<std::size_t>(axis)];
    w_.move_by(axis, target - w_.encoder(axis), rate > 0 ? rate : d.max_rate, accel > 0 ? accel : d.max_accel);
    ++moves;
    if (on_move) on_move(axis);
  }
  void run_at(int axis, double rate, double accel) override { w_.run_at(axis, rate, accel > 0 ? accel : 0.1); }
  void stop(int axis) override { w_.stop(axis, w_.config().stand.dynamics[static_cast<std::size_t>(axis)].max_accel); }
  void quick_stop_all() noexcept override {
    ++quick_stops;
    for (int a = 0; a < axis_count(); ++a)
      if (w_.moving(a)) w_.stop(a, 4.0 * w_.config().stand.dynamics[static_cast<std::size_t>(a)].max_accel);
  }
  void reset_fault(int axis) override { fault_.at(static_cast<std::size_t>(axis)) = 0; }
  void kick_watchdog() override {}
  void release_estop() override { estop = false; }

  /// Latches a fault on `axis` and loses homing (as a controller restart does when `restart`).
  void inject_fault(int axis, std::uint16_t code, bool restart) {
    fault_.at(static_cast<std::size_t>(axis)) = code;
    if (restart) homed_.fill(false);
    quick_stop_all();
  }

  bool estop = false;
  int refuse_connect = 0;
  bool fail_next_read = false;
  int moves = 0, homings = 0, quick_stops = 0;
  std::function<void(int)> on_move;

 private:
  sim::World& w_;
  std::array<bool, 3> enabled_{}, homed_{};
  std::array<std::uint16_t, 3> fault_{};
};

class WorldProbe : public bench::ProbeLink {
 public:
  explicit WorldProbe(sim::World& world) : w_(world) {}
  std::string describe() const override { return "world probe"; }
  void open() override {
    open_ = true;
    queue_.clear();  // what the link held is gone with it
  }
  void close() override { open_ = false; }
  wire::probe::Identity identify(std::chrono::milliseconds) override {
    wire::probe::Identity id;
    id.serial_number = "SIM-0001";
    id.firmware = "world";
    id.base_rate_hz = static_cast<std::uint16_t>(w_.config().probe.sample_rate);
    id.sample_rate_hz = id.base_rate_hz;
    return id;
  }
  void set_rate(std::uint16_t rate_hz, std::chrono::milliseconds) override {
    if (std::abs(rate_hz - w_.config().probe.sample_rate) > 1e-9)
      throw bench::ProbeLinkError(bench::ProbeLinkError::Kind::Refused, "world probe: rate not supported");
  }
  void start_stream(std::chrono::milliseconds) override {}
  void stop_stream(std::chrono::milliseconds) override {}

  /// The next frame delivered. Frames are made as the World advances and delivered at the World
  /// time `deliver_at` gives (default: as made); the World goes on while a frame waits, so the
  /// stand is read as it is while stale frames are still to come (a stopped reader, a bursty link).
  std::optional<wire::probe::DataFrame> next_frame(std::chrono::milliseconds) override {
    if (!open_) throw bench::ProbeLinkError(bench::ProbeLinkError::Kind::ConnectionLost, "world probe: not open");
    while (queue_.empty() || w_.time() < queue_.front().second - 1e-9) make();
    const wire::probe::DataFrame d = queue_.front().first;
    queue_.pop_front();
    if (repeat.erase(d.sequence)) queue_.emplace_front(d, w_.time());  // sent twice
    return d;
  }
  wire::probe::DecoderStats stats() const override { return stats_; }

  std::set<std::uint64_t> drop, corrupt;  // frame numbers (1-based, as made) lost or corrupted
  std::set<std::uint32_t> repeat;          // sequence numbers delivered twice
  std::uint64_t lose_link_at = 0;
  std::uint64_t frames_made = 0;
  std::function<void(std::uint64_t)> on_frame;
  /// Changes frame n (1-based, as made) before it is sent: a probe or relay sending nonsense.
  std::function<void(std::uint64_t, wire::probe::DataFrame&)> mangle;
  /// World time at which frame n, made at `made`, is delivered (≥ made; in order).
  std::function<double(std::uint64_t, double)> deliver_at;

 private:
  void make() {
    for (;;) {
      const sim::Frame f = w_.next_frame();
      ++frames_made;
      if (on_frame) on_frame(frames_made);
      if (lose_link_at == frames_made) {
        open_ = false;
        queue_.clear();
        throw bench::ProbeLinkError(bench::ProbeLinkError::Kind::ConnectionLost, "world probe: hang-up");
      }
      wire::probe::DataFrame d;
      d.sequence = static_cast<std::uint32_t>(f.sequence);
      d.time_us = static_cast<std::uint64_t>(std::llround(f.time * 1e6));
      for (int i = 0; i < 3; ++i) {
        d.gyro[static_cast<std::size_t>(i)] = carry(f.gyro_counts[i], gyro_rem_[static_cast<std::size_t>(i)]);
        d.accel[static_cast<std::size_t>(i)] = carry(f.accel_counts[i], accel_rem_[static_cast<std::size_t>(i)]);
      }
      d.gyro_temperature_cdeg = static_cast<std::int16_t>(std::lround(f.temperature * 100.0));
      d.accel_temperature_cdeg = d.gyro_temperature_cdeg;
      if (drop.count(frames_made)) {
        ++stats_.sequence_gaps;
        ++stats_.frames_missing;
        continue;
      }
      if (corrupt.count(frames_made)) {
        ++stats_.crc_errors;
        continue;
      }
      if (mangle) mangle(frames_made, d);
      ++stats_.data_frames;
      double at = deliver_at ? deliver_at(frames_made, f.time) : f.time;
      if (!queue_.empty()) at = std::max(at, queue_.back().second);
      queue_.emplace_back(d, at);
      return;
    }
  }

  static std::int32_t carry(double value, double& remainder) {
    const double total = value + remainder;
    const double whole = std::floor(total + 0.5);
    remainder = total - whole;
    return static_cast<std::int32_t>(whole);
  }
  sim::World& w_;
  bool open_ = false;
  std::deque<std::pair<wire::probe::DataFrame, double>> queue_;  // made, not yet delivered
  std::array<double, 3> gyro_rem_{}, accel_rem_{};
  wire::probe::DecoderStats stats_;
};

/// A RunStore in memory with the same contract as the SQLite one (for sequencer tests).
class MemoryStore : public bench::RunStore {
 public:
  const std::string& path() const override { return path_; }
  std::int64_t begin_run(bench::RunHeader h) override {
    h.id = static_cast<std::int64_t>(runs_.size()) + 1;
    runs_.push_back(h);
    return h.id;
  }
  std::vector<bench::RunHeader> runs() const override { return runs_; }
  bench::RunHeader run(std::int64_t id) const override { return runs_.at(static_cast<std::size_t>(id - 1)); }
  std::optional<std::int64_t> latest_run() const override {
    if (runs_.empty()) return std::nullopt;
    return runs_.back().id;
  }
  void set_status(std::int64_t id, bench::RunStatus status) override { runs_.at(static_cast<std::size_t>(id - 1)).status = status; }
  void append_frames(std::int64_t id, std::size_t step, int attempt, std::span<const wire::probe::DataFrame> frames) override {
    auto& v = frames_[{id, step, attempt}];
    v.insert(v.end(), frames.begin(), frames.end());
    attempts_[{id, step}] = std::max(attempts_[{id, step}], attempt + 1);
  }
  void for_each_frame(std::int64_t id, std::size_t step, int attempt,
                      const std::function<void(const wire::probe::DataFrame&)>& visit) const override {
    if (attempt < 0) attempt = steps_.at({id, step}).attempt;
    auto it = frames_.find({id, step, attempt});
    if (it == frames_.end()) return;
    for (const auto& f : it->second) visit(f);
  }
  std::unique_ptr<bench::FrameReader> read_frames(std::int64_t id, std::size_t step, int attempt) const override {
    struct Reader final : bench::FrameReader {
      std::vector<wire::probe::DataFrame> frames;
      std::size_t at = 0;
      std::size_t read(std::span<wire::probe::DataFrame> out) override {
        std::size_t n = 0;
        while (n < out.size() && at < frames.size()) out[n++] = frames[at++];
        return n;
      }
    };
    auto r = std::make_unique<Reader>();
    for_each_frame(id, step, attempt, [&](const wire::probe::DataFrame& f) { r->frames.push_back(f); });
    return r;
  }
  int attempts(std::int64_t id, std::size_t step) const override {
    auto it = attempts_.find({id, step});
    return it == attempts_.end() ? 0 : it->second;
  }
  void complete_step(std::int64_t id, const bench::StepRecord& r) override {
    if (!steps_.emplace(std::pair{id, r.index}, r).second) throw bench::StoreError("memory store: step completed twice");
    ++completions;
  }
  std::vector<bench::StepRecord> steps(std::int64_t id) const override {
    std::vector<bench::StepRecord> out;
    for (const auto& [key, r] : steps_)
      if (key.first == id) out.push_back(r);
    return out;
  }
  std::size_t first_incomplete_step(std::int64_t id) const override {
    const bench::RunHeader& h = run(id);
    for (std::size_t i = 0; i < h.step_count; ++i)
      if (!steps_.count({id, i})) return i;
    return h.step_count;
  }
  void log_event(std::int64_t, const std::string& text) override { events.push_back(text); }
  calib::Observations observations(std::int64_t id) const override {
    calib::Observations obs;
    obs.site = run(id).site;
    obs.nominal = run(id).probe_type.nominal();
    for (const auto& r : steps(id)) {
      if (r.noise_record) continue;
      if (const auto* p = std::get_if<calib::StaticPoint>(&r.summary)) obs.points.push_back(*p);
      else obs.turns.push_back(std::get<calib::RateTurn>(r.summary));
    }
    return obs;
  }

  std::int64_t save_solution(const bench::SavedSolution& s) override {
    solutions_.push_back(s);
    solutions_.back().id = static_cast<std::int64_t>(solutions_.size());
    return solutions_.back().id;
  }
  std::optional<bench::SavedSolution> latest_solution(std::int64_t id) const override {
    for (auto it = solutions_.rbegin(); it != solutions_.rend(); ++it)
      if (it->run == id) return *it;
    return std::nullopt;
  }
  std::int64_t record_upload(const bench::UploadRecord& u) override {
    uploads_.push_back(u);
    uploads_.back().id = static_cast<std::int64_t>(uploads_.size());
    return uploads_.back().id;
  }
  std::vector<bench::UploadRecord> uploads() const override { return uploads_; }

  std::vector<std::string> events;
  int completions = 0;
  std::map<std::tuple<std::int64_t, std::size_t, int>, std::vector<wire::probe::DataFrame>> frames_;

 private:
  std::string path_ = ":memory:";
  std::vector<bench::RunHeader> runs_;
  std::map<std::pair<std::int64_t, std::size_t>, bench::StepRecord> steps_;
  std::map<std::pair<std::int64_t, std::size_t>, int> attempts_;
  std::vector<bench::SavedSolution> solutions_;
  std::vector<bench::UploadRecord> uploads_;
};

/// An operator who does what is asked: flips the World's fixture (wrong first when told), and
/// agrees to `recoveries` recoveries.
class ScriptedOperator : public bench::Operator {
 public:
  explicit ScriptedOperator(sim::World& world) : w_(world) {}
  bool request_flip(model::UpAxis up, const std::string& text) override {
    ++flips;
    instructions.push_back(text);
    if (wrong_flips > 0) {
      --wrong_flips;
      w_.mount(static_cast<model::UpAxis>((static_cast<int>(up) + 1) % 6));
    } else {
      w_.mount(up);
    }
    return true;
  }
  bool request_recovery(const std::string& problem) override {
    problems.push_back(problem);
    if (before_recovery) before_recovery();
    if (recoveries <= 0) return false;
    --recoveries;
    return true;
  }
  int wrong_flips = 0, flips = 0, recoveries = 3;
  std::vector<std::string> problems, instructions;
  std::function<void()> before_recovery;

 private:
  sim::World& w_;
};

}  // namespace fogcal::doubles
