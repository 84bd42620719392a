#pragma once
// fogcal-sim: one World, the stand controller on Modbus (TCP and RTU on a pty), the probe on a
// pty and TCP, and a line-based control interface for fault injection.

#include "fogcal/model/probe_type.hpp"
#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "fogcal/sim/world.hpp"
#include "fogcal/wire/coefficient_image.hpp"
#include "fogcal/wire/probe_protocol.hpp"
#include "chamber_controller.hpp"
#include "modbus_server.hpp"
#include "probe_attitude.hpp"
#include "mapped_stand.hpp"
#include "stand_controller.hpp"

namespace fogcal::sim {

struct SimOptions {
  WorldConfig world;
  StandOptions stand;
  double time_scale = 1.0;
  std::string host = "127.0.0.1";
  int modbus_port = 0;
  int probe_port = 0;
  int control_port = 0;
  ChamberOptions chamber;  // served on its own Modbus port (and RTU pty)
  int chamber_port = 0;
  int output_rate_hz = 10;  // probe output rate; the World runs at its own (base) rate
  /// `--map FILE`: the stand serves this described map (MappedStand) instead of map v1.
  std::optional<wire::map::RegisterMap> map;
  /// The simulated probe's type (`--bench FILE`'s [probe.type]): its channels carry the World's
  /// probe-frame counts mapped, signed and its temperatures scaled as this type declares; its
  /// Identify (protocol 1.2) reports the type.
  model::ProbeType probe_type;
};

class Simulator {
 public:
  explicit Simulator(const SimOptions& options);
  ~Simulator();
  /// The one JSON line of endpoints.
  std::string endpoints_json() const;
  /// Runs until stop() (from a signal handler thread or the control interface).
  void run();
  void stop() { stop_ = true; }
  /// One control-interface command; returns the one-line reply ("ok ..." or "error ...").
  std::string control(const std::string& line);

  /// A command of the control port: its name, its arguments' syntax, what it does (docs/
  /// turntable-modbus.md lists the same), and its handler, which reads the arguments from the
  /// rest of the line and returns the reply ("ok …"; throws std::invalid_argument for bad ones).
  struct ControlCommand {
    const char* name;
    const char* arguments;
    const char* effect;
    std::string (*run)(Simulator& sim, std::istringstream& arguments);
  };
  /// Every command, in the order `help` lists them.
  static const std::vector<ControlCommand>& control_commands();
  const World& world() const { return world_; }

 private:
  using Clock = std::chrono::steady_clock;
  struct Output {
    int fd = -1;
    std::vector<std::uint8_t> out;
    wire::probe::StreamDecoder in;
    bool is_pty = false;
  };
  void world_loop();
  void probe_loop();
  void control_loop();
  void emit_frame(const Frame& base);  // decimates base frames; lock_ held
  void queue_packet(const std::vector<std::uint8_t>& packet, bool is_frame);  // probe_mutex_ held
  void probe_command(Output& from, const wire::probe::Packet& p);               // probe_mutex_ held
  void coeff_command(Output& from, const wire::probe::Packet& p);               // probe_mutex_ held
  void pty_unplug_and_replug();                                                 // probe_mutex_ held
  void link_probe_tty();  // points probe_link_ at probe_path_ (atomically)
  void wake_probe();

  SimOptions options_;
  std::atomic<bool> stop_{false};
  std::atomic<double> time_scale_;  // world time per wall time; the control port's `time-scale` changes it

  // World and stand: one mutex around both (and around the Modbus register image).
  std::mutex lock_;
  World world_;
  StandController stand_;
  std::unique_ptr<MappedStand> mapped_;  // with --map: the front the Modbus server serves
  std::atomic<int> base_per_output_{1};

  ModbusServer modbus_;
  // The thermal chamber: under lock_ too (the world loop ticks it and sets the probe's block
  // temperature from it), on a Modbus server of its own.
  ChamberController chamber_;
  ModbusServer chamber_modbus_;

  // Probe.
  std::mutex probe_mutex_;
  int probe_listen_ = -1, probe_master_ = -1, probe_slave_ = -1, wake_[2] = {-1, -1};
  std::string probe_path_;
  std::string link_dir_, probe_link_;  // a stable name for the probe's line, like /dev/serial/by-id
  int pty_hangup_ms_ = -1;             // a pending unplug: replug after this many ms
  bool pty_unplugged_ = false;
  Clock::time_point pty_replug_at_{};
  std::uint64_t pty_replugs_ = 0;
  // The coefficient file: chunks are written into the staging buffer, a commit with the right
  // length and CRC-32 of a valid coefficient image for this probe's serial makes them the stored
  // file (decoded with the application's decoder, wire::coeff). Kept in memory: lost when the sim
  // stops. Until one is stored, every frame carries the "coefficients invalid" status bit.
  std::vector<std::uint8_t> coeff_staging_, coeff_file_;
  std::optional<wire::coeff::Image> coeff_image_;  // the stored file, decoded
  std::uint64_t coeff_refused_ = 0;                // commits refused for an invalid image
  std::string coeff_last_refusal_;                 // why the last one was refused
  int coeff_corrupt_writes_ = 0;                   // fault: damage the next N CoeffWrite chunks
  std::uint8_t identify_minor_ = wire::probe::kProtocolMinor;  // `probe-identify-minor`: an older probe's Identity
  ProbeAttitude attitude_;                         // the probe's own attitude from the stored file
  std::uint64_t attitude_sent_ = 0;
  int output_rate_hz() const;
  std::string serial() const { return "SIM-" + std::to_string(options_.world.seed); }
  std::vector<std::unique_ptr<Output>> probe_outputs_;  // the pty first, then TCP clients
  bool streaming_ = true;
  int accumulated_ = 0;
  std::array<double, 6> sums_{}, remainders_{};
  double temperature_sum_ = 0.0;
  std::uint32_t output_sequence_ = 0;
  double corrupt_rate_ = 0.0;
  Clock::time_point stall_until_{};
  bool probe_disconnect_ = false;
  std::mt19937_64 fault_rng_{12345};
  std::uint64_t frames_sent_ = 0, frames_corrupted_ = 0, frames_stalled_ = 0, frames_overrun_ = 0;

  // Control.
  int control_listen_ = -1;
  bool wrong_flip_next_ = false;
  std::string mounted_ = "-Z";

  std::vector<std::jthread> threads_;
};

}  // namespace fogcal::sim
