#pragma once
// The bench file (TOML), docs/bench-file.md: which stand and probe, where, and how to talk to
// them. One file per physical bench; `benches/sim.toml` describes fogcal-sim.

#include <array>
#include <chrono>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/calib/error_prediction.hpp"
#include "fogcal/calib/stand_time.hpp"
#include "fogcal/model/probe_type.hpp"
#include "fogcal/model/earth.hpp"
#include "fogcal/model/sensor_model.hpp"
#include "fogcal/model/noise_model.hpp"
#include "fogcal/wire/register_map.hpp"
#include "fogcal/wire/register_field.hpp"
#include "fogcal/wire/stand_registers.hpp"
#include "fogcal/wire/word32.hpp"

namespace fogcal::bench {

/// Bench-side travel limits of one axis, rad. They narrow the stand's own soft limits: a target
/// outside them is refused before anything is sent.
struct AxisTravel {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
};

/// [turntable]: the stand's controller and how to reach it (protocol "modbus").
struct TurntableConfig {
  std::string name;        // the bench's name, for messages ("stand 'lab-2'")
  std::string protocol = "modbus";
  std::string uri;         // tcp://127.0.0.1:1502 or rtu:///dev/ttyUSB0?baud=115200&parity=N&data=8&stop=1
  int unit_id = wire::stand::kDefaultUnitId;
  wire::WordOrder word_order = wire::WordOrder::ABCD;
  int axes = 3;            // 1 (table, hand flips) or 3
  std::chrono::milliseconds timeout{500};   // response timeout of every request
  int retries = 3;         // further attempts of one request after a timeout or a lost link
  std::chrono::milliseconds backoff{100};   // first pause before a reconnect, doubled each attempt
  int reconnect_attempts = 5;               // modbus_connect attempts per reconnect
  std::uint16_t watchdog_ms = 0;            // written to register 5 at connect; 0 = leave off
  std::chrono::milliseconds poll{100};      // the sequencer reads the stand and feeds its watchdog this often
  int global_base = 0;                      // address of the global block
  std::array<int, 3> axis_base{wire::stand::reg::axis_base(0), wire::stand::reg::axis_base(1),
                               wire::stand::reg::axis_base(2)};
  double units_per_deg = 1.0;  // register units of angle per degree (the map is in degrees)
  std::array<AxisTravel, 3> travel{};
  /// For the stand-time model (docs/plan-design.md), if given: each axis's move profile, the
  /// stand's settle inside its window before "in position", an operator's time per hand flip.
  std::array<std::optional<calib::AxisProfile>, 3> motion{};
  std::optional<double> in_position_settle;  // s
  std::optional<double> flip_time;           // s
  /// The stand's register map when it is not fogcal's map v1 (`map = "FILE"` or [turntable.map],
  /// docs/turntable-maps.md); empty: map v1, the default (docs/turntable-modbus.md).
  std::optional<wire::map::RegisterMap> map;
};

/// [probe]: the probe link and acquisition limits.
struct ProbeConfig {
  std::string uri;  // tcp://HOST:PORT or serial:///dev/ttyX?baud=115200&parity=none
  double sample_rate_hz = 10.0;
  std::chrono::milliseconds command_timeout{1000};  // for an Ack / Identity
  std::chrono::milliseconds frame_timeout{2000};    // no frame for this long: a stall
  std::uint64_t max_crc_errors_per_point = 0;
  /// Counts beyond these (with the probe type's nominal scales) are physically impossible: the
  /// frame is not believed (docs/sequencer.md §Frames that are not believed).
  double gyro_limit_deg_per_s = 1000.0;
  double accel_limit_g = 50.0;
  /// A frame whose gyros show more than this on any axis is not at rest: a static point or the
  /// margins of a turn that hold one are acquired again.
  double rest_rate_deg_per_s = 0.5;
  /// A solved scale error or misalignment beyond these is no probe's: `fogcal solve` calls the
  /// result implausible and points at the bench's wiring (docs/model.md §Plausibility).
  double scale_error_limit_ppm = 50000.0;
  double misalignment_limit_deg = 1.0;
  /// [probe.type]: the probe type (docs/bench-file.md §[probe.type]): its channels' nominal
  /// scales, their mapping to the probe frame and the temperature scale; the sequencer maps every
  /// frame with it and its checks, the run's header and so the solvers and the Allan input use it.
  std::string type_name;  // [probe.type] name, for people; empty: not named
  model::ProbeType type;  // the simulated type unless [probe.type] says otherwise
  /// [probe.noise], if given: the probe's random errors (SI), for solvers' noise models.
  std::optional<calib::ProbeNoiseModel> noise;
};

/// [chamber]: a thermal chamber's controller over Modbus, its register layout described field by
/// field (controllers differ), and the bench's limits. Temperatures °C, ramps °C/min.
struct ChamberConfig {
  std::string name;        // the bench's name, for messages ("chamber 'lab-2'")
  std::string protocol = "modbus";
  std::string uri;         // tcp://HOST:PORT or rtu:///dev/DEVICE?baud=…
  int unit_id = 1;
  std::chrono::milliseconds timeout{500};
  int retries = 3;
  std::chrono::milliseconds backoff{100};
  int reconnect_attempts = 5;
  std::chrono::milliseconds poll{1000};     // how often the chamber is read while a run waits on it
  wire::RegisterField set_point;            // °C; writable (readable: then read back after a write)
  wire::RegisterField air_temperature;      // °C; readable
  wire::RegisterField run;                  // run_value runs, stop_value stops; writable
  std::uint32_t run_value = 1, stop_value = 0;
  wire::RegisterField alarm;                // readable: an alarm when (raw & alarm_mask) != 0
  std::uint32_t alarm_mask = 0xFFFFFFFF;
  std::optional<wire::RegisterField> ramp;  // °C/min; if given, max_ramp is written to it at connect
  double min_set_point_degc = 0.0, max_set_point_degc = 0.0;  // a set point outside is refused
  double max_ramp_degc_per_min = 0.0;
};

/// [simulator]: read only by fogcal-sim (`fogcal-sim --bench FILE`); the application ignores it.
struct SimulatorConfig {
  std::optional<std::uint64_t> seed;
  std::optional<std::string> noise;       // none | default | table1
  std::optional<double> time_scale;
  std::optional<int> stand_axes;          // overrides [turntable].axes for the simulated stand
  std::optional<wire::WordOrder> word_order;  // overrides [turntable].word_order for the stand
  std::optional<int> base_rate_hz;
  std::vector<std::string> faults;        // control commands applied at start
  std::optional<double> chamber_air_lag_s;    // the chamber air's first-order lag (s of world time)
  std::optional<double> probe_block_lag_s;    // the probe block's lag behind the air
};

struct BenchFile {
  std::string source;  // the path it was read from
  std::string name;    // [bench] name
  model::Site site;    // [site]: latitude (rad), height (m), surveyed gravity (m/s²) if given
  TurntableConfig turntable;
  ProbeConfig probe;
  std::optional<ChamberConfig> chamber;  // [chamber], if the bench has one
  SimulatorConfig simulator;
};

/// Reads and checks a bench file. Throws InputError ("FILE:LINE: field: what").
BenchFile load_bench(const std::string& path);
BenchFile parse_bench(const std::string& text, const std::string& source_name);

/// The bench file's text as a run keeps it (RunHeader::bench_text): verbatim, or, when its
/// `[turntable] map` names a map file, with that map written inline as [turntable.map] (the
/// text then re-serialised, without comments), so the stored text reads alone. Throws
/// InputError as load_bench.
std::string self_contained_bench_text(const std::string& path);

}  // namespace fogcal::bench
