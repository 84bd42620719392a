#include "fogcal/bench/bench_file.hpp"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "fogcal/bench/link_uri.hpp"
#include "fogcal/bench/text_file.hpp"
#include "fogcal/model/units.hpp"
#include "fogcal/bench/turntable_map.hpp"
#include "toml_reader.hpp"
#include "turntable_map_toml.hpp"

namespace fogcal::bench {

namespace {

using namespace fogcal::units;

class Reader : public detail::TomlReader {
 public:
  using TomlReader::TomlReader;


  const toml::table* table(const toml::table& parent, const std::string& key, const std::string& where,
                           bool required) const {
    const std::string field = where.empty() ? key : where + "." + key;
    const toml::node* n = parent.get(key);
    if (!n) {
      if (required) fail(&parent, field, "missing table [" + field + "]");
      return nullptr;
    }
    if (!n->is_table()) fail(n, field, "must be a table");
    return n->as_table();
  }

  std::optional<double> number(const toml::table& t, const std::string& key, const std::string& where, double min,
                               double max) const {
    const toml::node* n = t.get(key);
    if (!n) return std::nullopt;
    const std::string field = where + "." + key;
    if (!(n->is_floating_point() || n->is_integer())) fail(n, field, "must be a number");
    const double v = *n->value<double>();
    if (!std::isfinite(v) || v < min || v > max)
      fail(n, field, "must be between " + fmt(min) + " and " + fmt(max) + ", got " + fmt(v));
    return v;
  }
  double number(const toml::table& t, const std::string& key, const std::string& where, double fallback, double min,
                double max) const {
    return number(t, key, where, min, max).value_or(fallback);
  }
  double required_number(const toml::table& t, const std::string& key, const std::string& where, double min,
                         double max) const {
    if (!t.get(key)) fail(&t, where + "." + key, "missing");
    return *number(t, key, where, min, max);
  }

  std::optional<std::int64_t> integer(const toml::table& t, const std::string& key, const std::string& where,
                                      std::int64_t min, std::int64_t max) const {
    const toml::node* n = t.get(key);
    if (!n) return std::nullopt;
    const std::string field = where + "." + key;
    if (!n->is_integer()) fail(n, field, "must be an integer");
    const std::int64_t v = *n->value<std::int64_t>();
    if (v < min || v > max)
      fail(n, field, "must be an integer from " + std::to_string(min) + " to " + std::to_string(max) + ", got " +
                         std::to_string(v));
    return v;
  }

  std::optional<std::string> string(const toml::table& t, const std::string& key, const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) return std::nullopt;
    if (!n->is_string()) fail(n, where + "." + key, "must be a string");
    return *n->value<std::string>();
  }
  std::string required_string(const toml::table& t, const std::string& key, const std::string& where) const {
    auto s = string(t, key, where);
    if (!s) fail(&t, where + "." + key, "missing");
    if (s->empty()) fail(t.get(key), where + "." + key, "must not be empty");
    return *s;
  }

  /// `where`.uri, checked when the file is read (a bad port is refused here, not at connect).
  std::string link_uri(const toml::table& t, const std::string& where, LinkRole role) const {
    const std::string uri = required_string(t, "uri", where);
    try {
      parse_link_uri(uri, role);
    } catch (const InputError& e) {
      fail(t.get("uri"), where + ".uri", e.what());
    }
    return uri;
  }

  std::optional<wire::WordOrder> word_order(const toml::table& t, const std::string& key,
                                            const std::string& where) const {
    const auto s = string(t, key, where);
    if (!s) return std::nullopt;
    const auto order = wire::parse_word_order(*s);
    if (!order) fail(t.get(key), where + "." + key, "must be ABCD, CDAB, BADC or DCBA, got '" + *s + "'");
    return order;
  }

  /// A number for all three axes, or an array of three: x, y, z.
  std::optional<std::array<double, 3>> triple(const toml::table& t, const std::string& key, const std::string& where,
                                              double max) const {
    const toml::node* n = t.get(key);
    if (!n) return std::nullopt;
    const std::string field = where + "." + key;
    std::array<double, 3> out{};
    auto check = [&](const toml::node& v) {
      if (!(v.is_floating_point() || v.is_integer())) fail(&v, field, "must be a number or an array of 3 numbers");
      const double x = *v.value<double>();
      if (!std::isfinite(x) || x < 0.0 || x > max)
        fail(&v, field, "must be between 0 and " + fmt(max) + ", got " + fmt(x));
      return x;
    };
    if (const toml::array* a = n->as_array()) {
      if (a->size() != 3) fail(n, field, "must be a number or an array of 3 numbers (x, y, z)");
      for (std::size_t i = 0; i < 3; ++i) out[i] = check(*a->get(i));
    } else {
      out.fill(check(*n));
    }
    return out;
  }

};

void read_site(const Reader& r, const toml::table& t, model::Site& site) {
  r.only_keys(t, "site", {"latitude_deg", "height_m", "gravity_m_per_s2"});
  site.latitude = r.required_number(t, "latitude_deg", "site", -90.0, 90.0) * kDeg;
  site.height = r.required_number(t, "height_m", "site", -1000.0, 10000.0);
  if (auto g = r.number(t, "gravity_m_per_s2", "site", 9.7, 9.9)) site.surveyed_gravity = *g;
}

void read_travel(const Reader& r, const toml::table& t, const std::string& where, AxisTravel& travel,
                 std::optional<calib::AxisProfile>& motion) {
  r.only_keys(t, where, {"min_deg", "max_deg", "rate_deg_per_s", "accel_deg_per_s2"});
  if (auto v = r.number(t, "min_deg", where, -1e6, 1e6)) travel.min = *v * kDeg;
  if (auto v = r.number(t, "max_deg", where, -1e6, 1e6)) travel.max = *v * kDeg;
  if (!(travel.min < travel.max)) r.fail(&t, where, "min_deg must be below max_deg");
  // The stand's own move profile (the stand-time model's; docs/plan-design.md): both or neither.
  const auto rate = r.number(t, "rate_deg_per_s", where, 0.01, 10000.0);
  const auto accel = r.number(t, "accel_deg_per_s2", where, 0.01, 100000.0);
  if (rate.has_value() != accel.has_value())
    r.fail(&t, where, "give both rate_deg_per_s and accel_deg_per_s2 (the axis's move profile), or neither");
  if (rate) motion = calib::AxisProfile{*rate * kDeg, *accel * kDeg};
}

/// [turntable] map = "FILE" (relative to the bench file) or "fogcal-v1", or [turntable.map].
void read_map(const Reader& r, const toml::table& t, TurntableConfig& c) {
  const toml::node* n = t.get("map");
  if (!n) return;
  if (const toml::table* inline_map = n->as_table()) {
    c.map = detail::read_turntable_map(r, *inline_map, "turntable.map");
    c.map->source = r.source() + " [turntable.map]";
  } else if (const auto name = n->value<std::string>()) {
    if (*name == kBuiltinMapV1) return;
    namespace fs = std::filesystem;
    const fs::path path = fs::path(r.source()).parent_path() / *name;
    if (name->empty() || !fs::is_regular_file(path))
      r.fail(n, "turntable.map", "no register map file '" + path.string() + "' (a file relative to the bench file, or \"" +
                                     kBuiltinMapV1 + "\")");
    c.map = load_turntable_map(path.string());
  } else {
    r.fail(n, "turntable.map", "must be a file name, \"" + std::string(kBuiltinMapV1) + "\", or a table [turntable.map]");
  }
  if (static_cast<int>(c.map->axis_offsets.size()) < c.axes)
    r.fail(n, "turntable.map", c.map->source + ": axis_offsets gives " + std::to_string(c.map->axis_offsets.size()) +
                                   " axis, the turntable has " + std::to_string(c.axes));
}

void read_turntable(const Reader& r, const toml::table& t, TurntableConfig& c) {
  static const char* axis_names[3] = {"azimuth", "inclination", "toolface"};
  r.only_keys(t, "turntable",
              {"protocol", "uri", "unit_id", "word_order", "axes", "timeout_ms", "retries", "backoff_ms",
               "reconnect_attempts", "watchdog_ms", "poll_ms", "global_base", "axis_base", "units_per_deg", "azimuth",
               "inclination", "toolface", "settle_s", "flip_s", "map"});
  const std::string protocol = r.string(t, "protocol", "turntable").value_or("modbus");
  if (protocol != "modbus") r.fail(t.get("protocol"), "turntable.protocol", "must be \"modbus\", got '" + protocol + "'");
  c.protocol = protocol;
  c.uri = r.link_uri(t, "turntable", LinkRole::Stand);
  c.unit_id = static_cast<int>(r.integer(t, "unit_id", "turntable", 0, 247).value_or(c.unit_id));
  c.word_order = r.word_order(t, "word_order", "turntable").value_or(c.word_order);
  const toml::node* axes = t.get("axes");
  c.axes = static_cast<int>(r.integer(t, "axes", "turntable", 1, 3).value_or(3));
  if (c.axes == 2) r.fail(axes, "turntable.axes", "must be 1 or 3");
  c.timeout = std::chrono::milliseconds(r.integer(t, "timeout_ms", "turntable", 10, 60000).value_or(c.timeout.count()));
  c.retries = static_cast<int>(r.integer(t, "retries", "turntable", 0, 20).value_or(c.retries));
  c.backoff = std::chrono::milliseconds(r.integer(t, "backoff_ms", "turntable", 1, 60000).value_or(c.backoff.count()));
  c.reconnect_attempts =
      static_cast<int>(r.integer(t, "reconnect_attempts", "turntable", 1, 100).value_or(c.reconnect_attempts));
  c.watchdog_ms = static_cast<std::uint16_t>(r.integer(t, "watchdog_ms", "turntable", 0, 65535).value_or(0));
  c.poll = std::chrono::milliseconds(r.integer(t, "poll_ms", "turntable", 1, 1000).value_or(c.poll.count()));
  c.global_base = static_cast<int>(r.integer(t, "global_base", "turntable", 0, 65535 - 11).value_or(c.global_base));
  if (const toml::node* n = t.get("axis_base")) {
    const toml::array* a = n->as_array();
    if (!a || a->size() != static_cast<std::size_t>(c.axes))
      r.fail(n, "turntable.axis_base", "must be an array of " + std::to_string(c.axes) + " register addresses");
    for (std::size_t i = 0; i < a->size(); ++i) {
      const auto v = a->get(i)->value<std::int64_t>();
      if (!a->get(i)->is_integer() || *v < 0 || *v > 65535 - wire::stand::reg::kAxisBlockSize)
        r.fail(a->get(i), "turntable.axis_base", "each must be a register address from 0 to 65505");
      c.axis_base[i] = static_cast<int>(*v);
    }
  }
  c.units_per_deg = r.number(t, "units_per_deg", "turntable", 1.0, 1e-6, 1e6);
  c.in_position_settle = r.number(t, "settle_s", "turntable", 0.0, 600.0);
  c.flip_time = r.number(t, "flip_s", "turntable", 0.0, 36000.0);
  if (c.units_per_deg <= 0.0) r.fail(t.get("units_per_deg"), "turntable.units_per_deg", "must be positive");
  for (int a = 0; a < 3; ++a) {
    const toml::table* lim = r.table(t, axis_names[a], "turntable", false);
    if (!lim) continue;
    if (a >= c.axes)
      r.fail(lim, std::string("turntable.") + axis_names[a],
             "the turntable has " + std::to_string(c.axes) + " axis; only [turntable.azimuth] applies");
    read_travel(r, *lim, std::string("turntable.") + axis_names[a], c.travel[a], c.motion[a]);
  }
  read_map(r, t, c);
}

void read_noise(const Reader& r, const toml::table& t, double sample_rate, calib::ProbeNoiseModel& n) {
  r.only_keys(t, "probe.noise",
              {"quantized", "gyro_quantization_urad", "gyro_angle_random_walk_deg_per_root_h",
               "gyro_bias_instability_deg_per_h", "gyro_rate_random_walk_deg_per_h_pow1_5", "gyro_rate_ramp_deg_per_h2",
               "accel_white_ug_per_root_hz", "accel_bias_instability_ug"});
  n.sample_period = 1.0 / sample_rate;
  if (const toml::node* q = t.get("quantized")) {
    if (!q->is_boolean()) r.fail(q, "probe.noise.quantized", "must be true or false");
    n.quantized = *q->value<bool>();
  }
  auto set = [&](const char* key, double max, double unit, auto member) {
    if (auto v = r.triple(t, key, "probe.noise", max))
      for (int i = 0; i < 3; ++i) member(i) = (*v)[i] * unit;
  };
  set("gyro_quantization_urad", 1e6, kMicroRad, [&](int i) -> double& { return n.gyro[i].quantization; });
  set("gyro_angle_random_walk_deg_per_root_h", 100.0, kDegPerRootHour,
      [&](int i) -> double& { return n.gyro[i].angle_random_walk; });
  set("gyro_bias_instability_deg_per_h", 1000.0, kDegPerHour,
      [&](int i) -> double& { return n.gyro[i].bias_instability; });
  set("gyro_rate_random_walk_deg_per_h_pow1_5", 1000.0, kDegPerHourPow1_5,
      [&](int i) -> double& { return n.gyro[i].rate_random_walk; });
  set("gyro_rate_ramp_deg_per_h2", 1000.0, kDegPerHour2, [&](int i) -> double& { return n.gyro[i].rate_ramp; });
  set("accel_white_ug_per_root_hz", 1e6, kMicroG, [&](int i) -> double& { return n.accel[i].white; });
  set("accel_bias_instability_ug", 1e6, kMicroG, [&](int i) -> double& { return n.accel[i].bias_instability; });
}

/// A channel set's scales (a number for the three channels or an array of 3, per channel) and
/// its mapping (`KEY_channels`: three of "+x" … "-z", a signed permutation).
void read_channels(const Reader& r, const toml::table& t, const std::string& scale_key, const std::string& map_key,
                   double min, double max, model::ChannelSet& set) {
  if (const toml::node* n = t.get(scale_key)) {
    const std::string field = "probe.type." + scale_key;
    auto check = [&](const toml::node& v) {
      if (!(v.is_floating_point() || v.is_integer())) r.fail(&v, field, "must be a number or an array of 3 numbers (channels 0, 1, 2)");
      const double x = *v.value<double>();
      if (!std::isfinite(x) || x < min || x > max)
        r.fail(&v, field, "must be between " + detail::TomlReader::fmt(min) + " and " + detail::TomlReader::fmt(max) + ", got " +
                              detail::TomlReader::fmt(x));
      return x;
    };
    if (const toml::array* a = n->as_array()) {
      if (a->size() != 3) r.fail(n, field, "must be a number or an array of 3 numbers (channels 0, 1, 2)");
      for (std::size_t c = 0; c < 3; ++c) set.counts_per_unit[c] = check(*a->get(c));
    } else {
      set.counts_per_unit.fill(check(*n));
    }
  }
  if (const toml::node* n = t.get(map_key)) {
    const std::string field = "probe.type." + map_key;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) r.fail(n, field, "must be an array of 3 probe axes, e.g. [\"+x\", \"+y\", \"+z\"] (channels 0, 1, 2)");
    for (std::size_t c = 0; c < 3; ++c) {
      const toml::node* v = a->get(c);
      const auto text = v->value<std::string>();
      const auto axis = text ? model::parse_channel_axis(*text) : std::nullopt;
      if (!axis) r.fail(v, field, "channel " + std::to_string(c) + ": must be +x, -x, +y, -y, +z or -z");
      set.axis[c] = *axis;
    }
    for (std::size_t c = 1; c < 3; ++c)
      for (std::size_t d = 0; d < c; ++d)
        if (set.axis[c].axis == set.axis[d].axis)
          r.fail(a->get(c), field,
                 "channels " + std::to_string(d) + " and " + std::to_string(c) + " both measure probe axis " + "xyz"[set.axis[c].axis] +
                     " (each axis exactly once)");
  }
}

void read_probe_type(const Reader& r, const toml::table& t, model::ProbeType& type) {
  r.only_keys(t, "probe.type",
              {"name", "gyro_counts_per_rad", "accel_counts_per_m_per_s2_s", "gyro_channels", "accel_channels",
               "temperature_degc_per_count", "temperature_offset_degc"});
  read_channels(r, t, "gyro_counts_per_rad", "gyro_channels", 1.0, 1e12, type.gyro);
  read_channels(r, t, "accel_counts_per_m_per_s2_s", "accel_channels", 1e-3, 1e12, type.accel);
  type.temperature_degc_per_count = r.number(t, "temperature_degc_per_count", "probe.type", type.temperature_degc_per_count, -100.0, 100.0);
  if (std::abs(type.temperature_degc_per_count) < 1e-6)
    r.fail(t.get("temperature_degc_per_count"), "probe.type.temperature_degc_per_count",
           "must be at least 1e-06 in size, got " + detail::TomlReader::fmt(type.temperature_degc_per_count));
  type.temperature_offset_degc = r.number(t, "temperature_offset_degc", "probe.type", type.temperature_offset_degc, -1000.0, 1000.0);
}

void read_probe(const Reader& r, const toml::table& t, ProbeConfig& p) {
  r.only_keys(t, "probe",
              {"uri", "sample_rate_hz", "command_timeout_ms", "frame_timeout_ms", "max_crc_errors_per_point", "gyro_limit_deg_per_s",
               "accel_limit_g", "rest_rate_deg_per_s", "scale_error_limit_ppm", "misalignment_limit_deg", "type", "noise"});
  p.uri = r.link_uri(t, "probe", LinkRole::Probe);
  p.sample_rate_hz = r.number(t, "sample_rate_hz", "probe", 10.0, 1.0, 65535.0);
  if (p.sample_rate_hz != std::floor(p.sample_rate_hz))  // the probe's SetRate takes whole Hz
    r.fail(t.get("sample_rate_hz"), "probe.sample_rate_hz", "must be a whole number of Hz, got " + detail::TomlReader::fmt(p.sample_rate_hz));
  p.command_timeout =
      std::chrono::milliseconds(r.integer(t, "command_timeout_ms", "probe", 10, 60000).value_or(p.command_timeout.count()));
  p.frame_timeout =
      std::chrono::milliseconds(r.integer(t, "frame_timeout_ms", "probe", 10, 600000).value_or(p.frame_timeout.count()));
  p.max_crc_errors_per_point =
      static_cast<std::uint64_t>(r.integer(t, "max_crc_errors_per_point", "probe", 0, 1'000'000'000).value_or(0));
  p.gyro_limit_deg_per_s = r.number(t, "gyro_limit_deg_per_s", "probe", p.gyro_limit_deg_per_s, 1.0, 100000.0);
  p.accel_limit_g = r.number(t, "accel_limit_g", "probe", p.accel_limit_g, 1.5, 1000.0);
  p.rest_rate_deg_per_s = r.number(t, "rest_rate_deg_per_s", "probe", p.rest_rate_deg_per_s, 0.01, 10.0);
  p.scale_error_limit_ppm = r.number(t, "scale_error_limit_ppm", "probe", p.scale_error_limit_ppm, 1.0, 1e6);
  p.misalignment_limit_deg = r.number(t, "misalignment_limit_deg", "probe", p.misalignment_limit_deg, 0.001, 45.0);
  if (p.rest_rate_deg_per_s >= p.gyro_limit_deg_per_s)
    r.fail(t.get("rest_rate_deg_per_s"), "probe.rest_rate_deg_per_s", "must be below gyro_limit_deg_per_s");
  if (const toml::table* type = r.table(t, "type", "probe", false)) {
    read_probe_type(r, *type, p.type);
    p.type_name = r.string(*type, "name", "probe.type").value_or("");
  }
  if (const toml::table* noise = r.table(t, "noise", "probe", false)) {
    p.noise.emplace();
    read_noise(r, *noise, p.sample_rate_hz, *p.noise);
  }
}

/// One described register of [chamber]: `[chamber.KEY]` (or KEY = { … }). `what` says which
/// engineering value it is; `needs` the access the driver needs of it; `integer` that it is a
/// word of bits or a command (no scale, no offset, no f32); `extra` the field's own further keys.
wire::RegisterField read_field(const Reader& r, const toml::table& chamber, const std::string& key, wire::RegisterAccess needs,
                               bool integer, wire::WordOrder order, std::set<std::string> extra = {}) {
  const std::string where = "chamber." + key;
  const toml::table& t = *r.table(chamber, key, "chamber", true);
  std::set<std::string> keys = {"address", "register", "type", "word_order", "access"};
  if (!integer) keys.insert({"scale", "offset"});
  keys.merge(extra);
  r.only_keys(t, where, keys);
  wire::RegisterField f;
  f.word_order = r.word_order(t, "word_order", where).value_or(order);
  if (auto v = r.string(t, "type", where)) {
    const auto type = wire::parse_register_type(*v);
    if (!type) r.fail(t.get("type"), where + ".type", "must be u16, i16, u32, i32 or f32, got '" + *v + "'");
    if (integer && *type == wire::RegisterType::F32)
      r.fail(t.get("type"), where + ".type", "must be an integer type (u16, i16, u32, i32): it is a word of bits or a command");
    f.type = *type;
  }
  if (auto v = r.string(t, "register", where)) {
    const auto table = wire::parse_register_table(*v);
    if (!table) r.fail(t.get("register"), where + ".register", "must be holding or input, got '" + *v + "'");
    f.table = *table;
  }
  if (!t.get("address")) r.fail(&t, where + ".address", "missing");
  f.address = static_cast<int>(*r.integer(t, "address", where, 0, 65536 - f.width()));
  // Unless given: what fogcal needs, and read back too where it writes a set point or a command.
  f.access = key == "set_point" || key == "run" ? wire::RegisterAccess::ReadWrite : needs;
  if (auto v = r.string(t, "access", where)) {
    const auto access = wire::parse_register_access(*v);
    if (!access) r.fail(t.get("access"), where + ".access", "must be r, w or rw, got '" + *v + "'");
    f.access = *access;
  }
  const bool need_read = needs != wire::RegisterAccess::Write, need_write = needs != wire::RegisterAccess::Read;
  if (need_read && !f.readable()) r.fail(&t, where, "fogcal reads it: access must be r or rw");
  if (need_write && f.access == wire::RegisterAccess::Read) r.fail(&t, where, "fogcal writes it: access must be w or rw");
  if (need_write && f.table == wire::RegisterTable::Input)
    r.fail(&t, where, "fogcal writes it: input registers are read only (register = \"holding\")");
  f.scale = r.number(t, "scale", where, 1.0, -1e9, 1e9);
  if (std::abs(f.scale) < 1e-9) r.fail(t.get("scale"), where + ".scale", "must not be zero (at least 1e-9 in size)");
  f.offset = r.number(t, "offset", where, 0.0, -1e9, 1e9);
  return f;
}

void read_chamber(const Reader& r, const toml::table& t, ChamberConfig& c) {
  using Access = wire::RegisterAccess;
  r.only_keys(t, "chamber",
              {"protocol", "uri", "unit_id", "word_order", "timeout_ms", "retries", "backoff_ms", "reconnect_attempts", "poll_ms",
               "min_set_point_degc", "max_set_point_degc", "max_ramp_degc_per_min", "set_point", "air_temperature", "run",
               "alarm", "ramp"});
  const std::string protocol = r.string(t, "protocol", "chamber").value_or("modbus");
  if (protocol != "modbus") r.fail(t.get("protocol"), "chamber.protocol", "must be \"modbus\", got '" + protocol + "'");
  c.uri = r.link_uri(t, "chamber", LinkRole::Chamber);
  c.unit_id = static_cast<int>(r.integer(t, "unit_id", "chamber", 0, 247).value_or(c.unit_id));
  const wire::WordOrder order = r.word_order(t, "word_order", "chamber").value_or(wire::WordOrder::ABCD);
  c.timeout = std::chrono::milliseconds(r.integer(t, "timeout_ms", "chamber", 10, 60000).value_or(c.timeout.count()));
  c.retries = static_cast<int>(r.integer(t, "retries", "chamber", 0, 20).value_or(c.retries));
  c.backoff = std::chrono::milliseconds(r.integer(t, "backoff_ms", "chamber", 1, 60000).value_or(c.backoff.count()));
  c.reconnect_attempts = static_cast<int>(r.integer(t, "reconnect_attempts", "chamber", 1, 100).value_or(c.reconnect_attempts));
  c.poll = std::chrono::milliseconds(r.integer(t, "poll_ms", "chamber", 10, 60000).value_or(c.poll.count()));
  c.min_set_point_degc = r.required_number(t, "min_set_point_degc", "chamber", -100.0, 300.0);
  c.max_set_point_degc = r.required_number(t, "max_set_point_degc", "chamber", -100.0, 300.0);
  if (!(c.min_set_point_degc < c.max_set_point_degc))
    r.fail(t.get("max_set_point_degc"), "chamber.max_set_point_degc", "must be above min_set_point_degc");
  c.max_ramp_degc_per_min = r.required_number(t, "max_ramp_degc_per_min", "chamber", 0.01, 100.0);

  c.set_point = read_field(r, t, "set_point", Access::ReadWrite, false, order);
  if (c.set_point.access == Access::Read) r.fail(t.get("set_point"), "chamber.set_point", "fogcal writes it: access must be w or rw");
  for (double limit : {c.min_set_point_degc, c.max_set_point_degc})
    if (!c.set_point.encode(limit))
      r.fail(t.get("set_point"), "chamber.set_point",
             "the set point limit " + Reader::fmt(limit) + " °C does not fit its " + wire::to_string(c.set_point.type) +
                 " register with scale " + Reader::fmt(c.set_point.scale) + " and offset " + Reader::fmt(c.set_point.offset));
  c.air_temperature = read_field(r, t, "air_temperature", Access::Read, false, order);
  c.run = read_field(r, t, "run", Access::Write, true, order, {"run_value", "stop_value"});
  const toml::table& run = *t.get("run")->as_table();
  c.run_value = static_cast<std::uint32_t>(r.integer(run, "run_value", "chamber.run", 0, 0xFFFFFFFF).value_or(1));
  c.stop_value = static_cast<std::uint32_t>(r.integer(run, "stop_value", "chamber.run", 0, 0xFFFFFFFF).value_or(0));
  if (c.run_value == c.stop_value) r.fail(&run, "chamber.run", "run_value and stop_value must differ");
  for (std::uint32_t v : {c.run_value, c.stop_value})
    if (!c.run.encode(static_cast<double>(v)))
      r.fail(&run, "chamber.run", "value " + std::to_string(v) + " does not fit its " + wire::to_string(c.run.type) + " register");
  c.alarm = read_field(r, t, "alarm", Access::Read, true, order, {"mask"});
  const toml::table& alarm = *t.get("alarm")->as_table();
  c.alarm_mask = static_cast<std::uint32_t>(r.integer(alarm, "mask", "chamber.alarm", 1, 0xFFFFFFFF).value_or(0xFFFFFFFF));
  if (t.get("ramp")) {
    c.ramp = read_field(r, t, "ramp", Access::Write, false, order);
    if (!c.ramp->encode(c.max_ramp_degc_per_min))
      r.fail(t.get("ramp"), "chamber.ramp", "max_ramp_degc_per_min does not fit its " + std::string(wire::to_string(c.ramp->type)) + " register");
  }
  // One register is one value: two fields of the same table may not share one.
  std::vector<std::pair<const char*, const wire::RegisterField*>> fields = {
      {"set_point", &c.set_point}, {"air_temperature", &c.air_temperature}, {"run", &c.run}, {"alarm", &c.alarm}};
  if (c.ramp) fields.emplace_back("ramp", &*c.ramp);
  for (std::size_t i = 0; i < fields.size(); ++i)
    for (std::size_t j = 0; j < i; ++j) {
      const wire::RegisterField &a = *fields[i].second, &b = *fields[j].second;
      if (a.table == b.table && a.address < b.address + b.width() && b.address < a.address + a.width())
        r.fail(t.get(fields[i].first), std::string("chamber.") + fields[i].first,
               "its registers (" + a.describe() + ") overlap chamber." + fields[j].first + "'s (" + b.describe() + ")");
    }
}

void read_simulator(const Reader& r, const toml::table& t, SimulatorConfig& s) {
  r.only_keys(t, "simulator", {"seed", "noise", "time_scale", "stand_axes", "word_order", "base_rate_hz", "faults",
                               "chamber_air_lag_s", "probe_block_lag_s"});
  if (auto v = r.integer(t, "seed", "simulator", 0, std::numeric_limits<std::int64_t>::max()))
    s.seed = static_cast<std::uint64_t>(*v);
  if (auto v = r.string(t, "noise", "simulator")) {
    if (*v != "none" && *v != "default" && *v != "table1")
      r.fail(t.get("noise"), "simulator.noise", "must be none, default or table1, got '" + *v + "'");
    s.noise = *v;
  }
  s.time_scale = r.number(t, "time_scale", "simulator", 0.01, 10000.0);
  if (auto v = r.integer(t, "stand_axes", "simulator", 1, 3)) {
    if (*v == 2) r.fail(t.get("stand_axes"), "simulator.stand_axes", "must be 1 or 3");
    s.stand_axes = static_cast<int>(*v);
  }
  s.word_order = r.word_order(t, "word_order", "simulator");
  if (auto v = r.integer(t, "base_rate_hz", "simulator", 1, 1000)) s.base_rate_hz = static_cast<int>(*v);
  s.chamber_air_lag_s = r.number(t, "chamber_air_lag_s", "simulator", 0.0, 1e6);
  s.probe_block_lag_s = r.number(t, "probe_block_lag_s", "simulator", 0.0, 1e6);
  if (const toml::node* n = t.get("faults")) {
    const toml::array* a = n->as_array();
    if (!a) r.fail(n, "simulator.faults", "must be an array of strings");
    for (const toml::node& f : *a) {
      if (!f.is_string()) r.fail(&f, "simulator.faults", "each must be a string (a control command)");
      s.faults.push_back(*f.value<std::string>());
    }
  }
}

}  // namespace

BenchFile parse_bench(const std::string& text, const std::string& source) {
  const toml::table root = Reader::parse(text, source);
  Reader r(source);
  r.only_keys(root, "", {"bench", "site", "turntable", "probe", "chamber", "simulator"});
  BenchFile b;
  b.source = source;
  const toml::table& bench = *r.table(root, "bench", "", true);
  r.only_keys(bench, "bench", {"name"});
  b.name = r.required_string(bench, "name", "bench");
  read_site(r, *r.table(root, "site", "", true), b.site);
  b.turntable.name = b.name;
  read_turntable(r, *r.table(root, "turntable", "", true), b.turntable);
  read_probe(r, *r.table(root, "probe", "", true), b.probe);
  if (const toml::table* chamber = r.table(root, "chamber", "", false)) {
    b.chamber.emplace();
    b.chamber->name = b.name;
    read_chamber(r, *chamber, *b.chamber);
  }
  if (const toml::table* sim = r.table(root, "simulator", "", false)) read_simulator(r, *sim, b.simulator);
  return b;
}

BenchFile load_bench(const std::string& path) {
  return parse_bench(read_text_file(path, "bench file"), path);
}

std::string self_contained_bench_text(const std::string& path) {
  const BenchFile bench = load_bench(path);  // every check, the map file's included
  const std::string text = read_text_file(path, "bench file");
  toml::table root = Reader::parse(text, path);
  toml::table* turntable = root["turntable"].as_table();
  const toml::node* map = turntable ? turntable->get("map") : nullptr;
  if (!map || !map->is_string() || !bench.turntable.map) return text;
  const std::string& map_path = bench.turntable.map->source;
  toml::table inline_map = Reader::parse(read_text_file(map_path, "register map file"), map_path);
  turntable->insert_or_assign("map", std::move(inline_map));
  std::ostringstream out;
  out << "# " << path << " as run, with its register map " << bench.turntable.map->source
      << " written inline as [turntable.map]\n"
      << root << "\n";
  return out.str();
}

}  // namespace fogcal::bench
