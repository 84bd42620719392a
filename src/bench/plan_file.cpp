#include "fogcal/bench/plan_file.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <toml++/toml.h>

#include "fogcal/bench/text_file.hpp"
#include "fogcal/model/coefficient_layout.hpp"
#include "fogcal/model/temperature_model.hpp"
#include "fogcal/model/units.hpp"
#include "toml_reader.hpp"

namespace fogcal::bench {

namespace {

using fogcal::units::kDeg;

// A plan's size is bounded when it is read (docs/plan-format.md §Limits): the full fit's time and
// memory grow faster than the square of the points (one `fogcal simulate` of 432 static points and
// 12 turns: 6.8 s and 183 MB; of 960: 85 s and 820 MB, scripts/bench-plan-size; 20 000 headings
// ran out of memory).
constexpr std::size_t kMaxPositions = 64;
constexpr std::size_t kMaxHeadings = 72;         // per position: one every 5°
constexpr std::size_t kMaxSteps = 500;
constexpr double kMaxFrames = 1e9;               // acquired by all steps together
constexpr std::size_t kMaxTemperatures = 16;

class Reader : public detail::TomlReader {
 public:
  using TomlReader::TomlReader;


  const toml::table& table(const toml::table& parent, const std::string& key, const std::string& where) const {
    const toml::node* n = parent.get(key);
    if (!n) fail(&parent, where.empty() ? key : where + "." + key, "missing table");
    if (!n->is_table()) fail(n, key, "must be a table");
    return *n->as_table();
  }

  double number(const toml::table& t, const std::string& key, const std::string& where, std::optional<double> fallback,
                double min, double max) const {
    const toml::node* n = t.get(key);
    const std::string field = where + "." + key;
    if (!n) {
      if (!fallback) fail(&t, field, "missing");
      return *fallback;
    }
    std::optional<double> v = n->value<double>();
    if (!v || !(n->is_floating_point() || n->is_integer())) fail(n, field, "must be a number");
    if (!std::isfinite(*v) || *v < min || *v > max)
      fail(n, field, "must be between " + fmt(min) + " and " + fmt(max) + ", got " + fmt(*v));
    return *v;
  }

  std::size_t count(const toml::table& t, const std::string& key, const std::string& where,
                    std::optional<std::size_t> fallback, std::size_t min) const {
    const toml::node* n = t.get(key);
    const std::string field = where + "." + key;
    if (!n) {
      if (!fallback) fail(&t, field, "missing");
      return *fallback;
    }
    if (!n->is_integer()) fail(n, field, "must be an integer");
    const std::int64_t v = *n->value<std::int64_t>();
    if (v < static_cast<std::int64_t>(min) || v > 100'000'000)
      fail(n, field, "must be an integer from " + std::to_string(min) + " to 100000000, got " + std::to_string(v));
    return static_cast<std::size_t>(v);
  }

};

/// The frames a step acquires (a turn: its profile and margins, roughly).
double step_frames(const calib::PlanStep& step, double rate) {
  if (const auto* s = std::get_if<calib::StaticStep>(&step)) return static_cast<double>(s->dwell_frames);
  if (const auto* r = std::get_if<calib::RecordStep>(&step)) return static_cast<double>(r->frames);
  if (const auto* st = std::get_if<calib::StationStep>(&step)) return static_cast<double>(st->dwell_frames);
  const auto& t = std::get<calib::TurnStep>(step);
  return (std::abs(t.angle) / t.rate + t.rate / t.accel) * rate + 2.0 * static_cast<double>(t.margin_frames);
}

/// Verification stations (docs/plan-format.md §Verification stations): the [stations] grid, then
/// each [[station]], after every position's steps.
void read_stations(const Reader& r, const toml::table& root, calib::Plan& plan, double settle, std::size_t dwell) {
  auto angles = [&](const toml::table& t, const std::string& where, const std::string& key, double min, double max) {
    const toml::node* n = t.get(key);
    const std::string field = where + "." + key;
    if (!n) r.fail(&t, field, "missing");
    const toml::array* a = n->as_array();
    if (!a || a->empty()) r.fail(n, field, "must be a non-empty array of degrees");
    std::vector<double> out;
    for (const toml::node& e : *a) {
      const std::optional<double> v = e.value<double>();
      if (!v || !std::isfinite(*v) || *v < min || *v > max)
        r.fail(&e, field, "each angle must be a number of degrees in [" + r.fmt(min) + ", " + r.fmt(max) + "]");
      out.push_back(*v * kDeg);
    }
    return out;
  };
  auto station = [&](double inclination, double azimuth, double toolface, double s, std::size_t d) {
    calib::StationStep st{inclination, azimuth, toolface, s, d, calib::nearest_up(inclination, toolface)};
    plan.steps.push_back(st);
    if (plan.steps.size() > kMaxSteps)
      r.fail(&root, "stations", "the plan has more than " + std::to_string(kMaxSteps) + " steps with its stations");
  };
  if (const toml::node* grid_node = root.get("stations")) {
    const toml::table* grid = grid_node->as_table();
    if (!grid) r.fail(grid_node, "stations", "must be a table ([stations])");
    r.only_keys(*grid, "stations", {"inclinations_deg", "azimuths_deg", "toolfaces_deg", "dwell_frames", "settle_s"});
    const std::vector<double> inclinations = angles(*grid, "stations", "inclinations_deg", 0.0, 180.0);
    std::vector<double> azimuths = angles(*grid, "stations", "azimuths_deg", -720.0, 720.0);
    std::vector<double> toolfaces = angles(*grid, "stations", "toolfaces_deg", -720.0, 720.0);
    const double s = r.number(*grid, "settle_s", "stations", settle, 0.0, 3600.0);
    const std::size_t d = r.count(*grid, "dwell_frames", "stations", dwell, 1);
    // Serpentine: the azimuths reverse from one inclination to the next and the toolfaces from one
    // station pair to the next, so that every move is short.
    for (std::size_t i = 0; i < inclinations.size(); ++i) {
      for (std::size_t a = 0; a < azimuths.size(); ++a) {
        for (double t : toolfaces) station(inclinations[i], azimuths[a], t, s, d);
        std::reverse(toolfaces.begin(), toolfaces.end());
      }
      std::reverse(azimuths.begin(), azimuths.end());
    }
  }
  if (const toml::node* list_node = root.get("station")) {
    const toml::array* list = list_node->as_array();
    if (!list || list->empty() || !list->is_array_of_tables())
      r.fail(list_node, "station", "must be a non-empty array of tables ([[station]])");
    for (std::size_t k = 0; k < list->size(); ++k) {
      const toml::table& t = *list->get(k)->as_table();
      const std::string where = "station[" + std::to_string(k) + "]";
      r.only_keys(t, where, {"inclination_deg", "azimuth_deg", "toolface_deg", "dwell_frames", "settle_s"});
      station(r.number(t, "inclination_deg", where, std::nullopt, 0.0, 180.0) * kDeg,
              r.number(t, "azimuth_deg", where, std::nullopt, -720.0, 720.0) * kDeg,
              r.number(t, "toolface_deg", where, std::nullopt, -720.0, 720.0) * kDeg, r.number(t, "settle_s", where, settle, 0.0, 3600.0),
              r.count(t, "dwell_frames", where, dwell, 1));
    }
  }
}

/// Temperature set points (docs/plan-format.md §Temperatures): the steps read so far are the
/// position plan, run once at each [[temperature]] in order, each after its soak.
void read_temperatures(const Reader& r, const toml::table& root, calib::Plan& plan) {
  const toml::node* list_node = root.get("temperature");
  const toml::node* soak_node = root.get("soak");
  if (!list_node) {
    if (soak_node) r.fail(soak_node, "soak", "is given but the plan has no [[temperature]] set points");
    return;
  }
  const toml::array* list = list_node->as_array();
  if (!list || list->empty() || !list->is_array_of_tables())
    r.fail(list_node, "temperature", "must be a non-empty array of tables ([[temperature]])");
  if (list->size() > kMaxTemperatures)
    r.fail(list_node, "temperature", std::to_string(list->size()) + " set points; a plan has at most " + std::to_string(kMaxTemperatures));
  if (!soak_node) r.fail(list_node, "soak", "missing: a plan with [[temperature]] set points needs a [soak] table");
  const toml::table* soak = soak_node->as_table();
  if (!soak) r.fail(soak_node, "soak", "must be a table ([soak])");
  const std::set<std::string> soak_keys = {"rate_degc_per_min", "within_degc", "stable_min", "timeout_min"};
  r.only_keys(*soak, "soak", soak_keys);
  const double rate = r.number(*soak, "rate_degc_per_min", "soak", std::nullopt, 0.0001, 10.0);
  const double stable = r.number(*soak, "stable_min", "soak", std::nullopt, 0.1, 1440.0);
  const double timeout = r.number(*soak, "timeout_min", "soak", std::max(240.0, 4.0 * stable), 0.1, 10080.0);
  const double within = r.number(*soak, "within_degc", "soak", std::numeric_limits<double>::infinity(), 0.001, 100.0);
  for (const calib::PlanStep& step : plan.steps)
    if (std::holds_alternative<calib::RecordStep>(step))
      r.fail(list_node, "temperature", "a plan with temperature set points has no noise records (their labels are one per plan): "
                                       "record the noise in a plan of its own");
  const std::vector<calib::PlanStep> positions = plan.steps;
  plan.steps.clear();
  for (std::size_t k = 0; k < list->size(); ++k) {
    const toml::table& t = *list->get(k)->as_table();
    const std::string where = "temperature[" + std::to_string(k) + "]";
    std::set<std::string> keys = soak_keys;
    keys.insert("set_point_degc");
    r.only_keys(t, where, keys);
    calib::TemperatureStage stage;
    stage.set_point_degc = r.number(t, "set_point_degc", where, std::nullopt, -100.0, 300.0);
    stage.stable_rate = r.number(t, "rate_degc_per_min", where, rate, 0.0001, 10.0) / 60.0;
    stage.within = r.number(t, "within_degc", where, within, 0.001, 100.0);
    stage.stable_for = r.number(t, "stable_min", where, stable, 0.1, 1440.0) * 60.0;
    stage.timeout = r.number(t, "timeout_min", where, timeout, 0.1, 10080.0) * 60.0;
    if (stage.timeout <= stage.stable_for)
      r.fail(t.get("timeout_min") ? t.get("timeout_min") : &t, where + ".timeout_min",
             "must be longer than stable_min (" + Reader::fmt(stage.stable_for / 60.0) + " min)");
    stage.first_step = plan.steps.size();
    plan.temperatures.push_back(stage);
    plan.steps.insert(plan.steps.end(), positions.begin(), positions.end());
    if (plan.steps.size() > kMaxSteps)
      r.fail(&t, where, "the plan has " + std::to_string(plan.steps.size()) + " steps by this set point (its steps at each); at most " +
                            std::to_string(kMaxSteps));
  }
}

/// The coefficients the joint fit over the set points models (docs/plan-format.md
/// §Temperatures): `[temperature_model] dependent`, each entry a coefficient ("gyro.z.bias") or
/// a block of them ("accel.scale_error": its three axes), of the four kinds the probe's file can
/// make temperature-dependent (the default's). Read after the set points.
void read_temperature_model(const Reader& r, const toml::table& root, calib::Plan& plan) {
  const toml::node* node = root.get("temperature_model");
  if (!node) return;
  if (plan.temperatures.empty())
    r.fail(node, "temperature_model", "is given but the plan has no [[temperature]] set points");
  const toml::table* t = node->as_table();
  if (!t) r.fail(node, "temperature_model", "must be a table ([temperature_model])");
  r.only_keys(*t, "temperature_model", {"dependent"});
  const toml::node* list_node = t->get("dependent");
  if (!list_node) r.fail(t, "temperature_model.dependent", "missing");
  const toml::array* list = list_node->as_array();
  if (!list || list->empty())
    r.fail(list_node, "temperature_model.dependent",
           "must be a non-empty array of coefficient names (for no temperature model, solve with --temperature off)");
  std::vector<bool> named(static_cast<std::size_t>(model::kCoefficientCount), false);
  for (std::size_t k = 0; k < list->size(); ++k) {
    const toml::node* entry = list->get(k);
    const std::string where = "temperature_model.dependent[" + std::to_string(k) + "]";
    const std::optional<std::string> name = entry->value<std::string>();
    if (!name || !entry->is_string()) r.fail(entry, where, "must be a string");
    std::vector<int> indices;
    if (const int one = model::coefficient_index(*name); one >= 0) indices.push_back(one);
    for (const model::ParameterBlock& b : model::coefficient_blocks::kAll)
      if (*name == std::string(b.prefix) + "." + std::string(b.quantity))
        for (int e = 0; e < b.size(); ++e) indices.push_back(b.offset + e);
    if (indices.empty())
      r.fail(entry, where, "'" + *name + "' is not a coefficient (e.g. \"gyro.z.bias\") or a block of them (e.g. \"accel.scale_error\")");
    const std::vector<int> allowed = model::default_temperature_dependent();
    for (int i : indices) {
      if (std::find(allowed.begin(), allowed.end(), i) == allowed.end())
        r.fail(entry, where, "'" + *name + "' cannot depend on temperature in the probe's file: only accelerometer and gyro "
                             "bias and scale error can (docs/coefficient-file.md §Temperature section)");
      if (named[static_cast<std::size_t>(i)])
        r.fail(entry, where, "'" + *name + "' names " + model::coefficient_name(i) + " again");
      named[static_cast<std::size_t>(i)] = true;
    }
  }
  for (int i = 0; i < model::kCoefficientCount; ++i)
    if (named[static_cast<std::size_t>(i)]) plan.temperature_dependent.push_back(i);
}

}  // namespace

calib::Plan parse_plan(const std::string& text, const std::string& source) {
  const toml::table root = Reader::parse(text, source);
  Reader r(source);
  r.only_keys(root, "", {"plan", "turns", "position", "stations", "station", "soak", "temperature", "temperature_model"});
  calib::Plan plan;
  plan.source = source;

  const toml::table& head = r.table(root, "plan", "");
  r.only_keys(head, "plan", {"name", "description", "sample_rate_hz", "settle_s", "dwell_frames"});
  const toml::node* name = head.get("name");
  if (!name || !name->is_string()) r.fail(name ? name : &head, "plan.name", "missing or not a string");
  plan.name = *name->value<std::string>();
  plan.sample_rate = r.number(head, "sample_rate_hz", "plan", 10.0, 0.1, 100000.0);
  const double settle = r.number(head, "settle_s", "plan", 0.0, 0.0, 3600.0);
  const std::size_t dwell = r.count(head, "dwell_frames", "plan", std::nullopt, 1);

  const toml::table* turns = root.get_as<toml::table>("turns");
  double turn_rate = 0.0, turn_accel = 0.0, turn_settle = 0.0;
  std::size_t margin = 0;
  if (turns) {
    r.only_keys(*turns, "turns", {"rate_deg_per_s", "accel_deg_per_s2", "settle_s", "margin_frames"});
    turn_rate = r.number(*turns, "rate_deg_per_s", "turns", std::nullopt, 0.01, 1000.0) * kDeg;
    turn_accel = r.number(*turns, "accel_deg_per_s2", "turns", std::nullopt, 0.01, 10000.0) * kDeg;
    turn_settle = r.number(*turns, "settle_s", "turns", settle, 0.0, 3600.0);
    margin = r.count(*turns, "margin_frames", "turns", 10, 0);
  } else if (root.get("turns")) {
    r.fail(root.get("turns"), "turns", "must be a table");
  }

  const toml::node* positions_node = root.get("position");
  if (!positions_node && !root.get("stations") && !root.get("station"))
    r.fail(&root, "position", "missing: the plan needs [[position]] entries, or verification stations ([stations], [[station]])");
  const toml::array* positions = positions_node ? positions_node->as_array() : nullptr;
  if (positions_node && (!positions || positions->empty() || !positions->is_array_of_tables()))
    r.fail(positions_node, "position", "must be a non-empty array of tables ([[position]])");
  if (positions && positions->size() > kMaxPositions)
    r.fail(positions_node, "position", std::to_string(positions->size()) + " positions; a plan has at most " +
                                           std::to_string(kMaxPositions));
  double plan_frames = 0.0;  // acquired by the steps so far
  std::size_t frames_counted = 0;

  for (std::size_t k = 0; positions && k < positions->size(); ++k) {
    const toml::table& p = *positions->get(k)->as_table();
    const std::string where = "position[" + std::to_string(k) + "]";
    r.only_keys(p, where, {"up", "headings_deg", "turns", "dwell_frames", "settle_s", "record"});
    const toml::node* up_node = p.get("up");
    if (!up_node) r.fail(&p, where + ".up", "missing (one of +X, +Y, +Z, -X, -Y, -Z)");
    const std::optional<std::string> up_text = up_node->value<std::string>();
    const auto up = up_text ? model::parse_up_axis(*up_text) : std::nullopt;
    if (!up) r.fail(up_node, where + ".up", "must be one of +X, +Y, +Z, -X, -Y, -Z");
    const double p_settle = r.number(p, "settle_s", where, settle, 0.0, 3600.0);
    const std::size_t p_dwell = r.count(p, "dwell_frames", where, dwell, 1);

    // A position with a record may have no static points (a noise-only position).
    const bool has_record = p.get("record") != nullptr;
    const toml::node* headings_node = p.get("headings_deg");
    if (!headings_node && !has_record) r.fail(&p, where + ".headings_deg", "missing");
    static const toml::array kNoHeadings;
    const toml::array* headings = headings_node ? headings_node->as_array() : &kNoHeadings;
    if (!headings || (headings->empty() && !has_record))
      r.fail(headings_node, where + ".headings_deg", "must be a non-empty array (it may be empty only with a record)");
    if (headings->size() > kMaxHeadings)
      r.fail(headings_node, where + ".headings_deg", std::to_string(headings->size()) + " headings; a position has at most " +
                                                         std::to_string(kMaxHeadings) + " (one every 5°)");
    for (const toml::node& h : *headings) {
      const std::optional<double> v = h.value<double>();
      if (!v || !std::isfinite(*v) || *v < -720.0 || *v > 720.0)
        r.fail(&h, where + ".headings_deg", "each heading must be a number of degrees in [-720, 720]");
      plan.steps.push_back(calib::StaticStep{*up, *v * kDeg, p_settle, p_dwell});
    }

    if (const toml::node* t = p.get("turns")) {
      if (!t->is_boolean()) r.fail(t, where + ".turns", "must be true or false");
      if (*t->value<bool>()) {
        if (!turns) r.fail(t, where + ".turns", "is true but the plan has no [turns] table");
        for (double sense : {+1.0, -1.0})
          plan.steps.push_back(calib::TurnStep{*up, sense * 2.0 * units::kPi, turn_rate, turn_accel, turn_settle, margin});
      }
    }

    if (const toml::node* rec_node = p.get("record")) {
      const std::string rw = where + ".record";
      if (!rec_node->is_table()) r.fail(rec_node, rw, "must be a table: record = { duration_s = …, label = … }");
      const toml::table& rec = *rec_node->as_table();
      r.only_keys(rec, rw, {"frames", "duration_s", "heading_deg", "settle_s", "label"});
      calib::RecordStep step;
      step.up = *up;
      const bool has_frames = rec.get("frames") != nullptr, has_duration = rec.get("duration_s") != nullptr;
      if (has_frames == has_duration) r.fail(&rec, rw, "give exactly one of frames and duration_s");
      if (has_frames) {
        step.frames = r.count(rec, "frames", rw, std::nullopt, 8);
      } else {
        const double seconds = r.number(rec, "duration_s", rw, std::nullopt, 0.0, 1e7);
        const double frames = std::round(seconds * plan.sample_rate);
        if (frames < 8.0 || frames > 1e8)
          r.fail(rec.get("duration_s"), rw + ".duration_s",
                 "must give 8 to 100000000 frames at " + std::to_string(plan.sample_rate) + " Hz");
        step.frames = static_cast<std::size_t>(frames);
      }
      const toml::node* first_heading = headings->get(0);
      step.heading = r.number(rec, "heading_deg", rw, first_heading ? first_heading->value<double>() : 0.0, -720.0, 720.0) * kDeg;
      step.settle = r.number(rec, "settle_s", rw, p_settle, 0.0, 3600.0);
      if (const toml::node* label = rec.get("label")) {
        const std::optional<std::string> label_text = label->value<std::string>();
        if (!label_text || label_text->empty() || label_text->size() > 64 ||
            label_text->find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") != std::string::npos)
          r.fail(label, rw + ".label", "must be 1–64 characters of letters, digits, - _ .");
        step.label = *label_text;
      } else {
        step.label = "record-" + std::to_string(k);
      }
      for (const calib::PlanStep& other : plan.steps)
        if (const auto* o = std::get_if<calib::RecordStep>(&other); o && o->label == step.label)
          r.fail(rec_node, rw + ".label", "'" + step.label + "' is used by an earlier record");
      plan.steps.push_back(step);
    }
    if (plan.steps.size() > kMaxSteps)
      r.fail(&p, where, "the plan has " + std::to_string(plan.steps.size()) + " steps by this position; at most " +
                            std::to_string(kMaxSteps));
    for (std::size_t i = frames_counted; i < plan.steps.size(); ++i)
      plan_frames += step_frames(plan.steps[i], plan.sample_rate);
    frames_counted = plan.steps.size();
    if (plan_frames > kMaxFrames)
      r.fail(&p, where, "the plan's steps acquire " + Reader::fmt(plan_frames) + " frames by this position; at most " +
                            Reader::fmt(kMaxFrames) + " in all");
  }
  read_stations(r, root, plan, settle, dwell);
  for (std::size_t i = frames_counted; i < plan.steps.size(); ++i) plan_frames += step_frames(plan.steps[i], plan.sample_rate);
  if (plan_frames > kMaxFrames)
    r.fail(&root, "stations", "the plan's steps acquire " + Reader::fmt(plan_frames) + " frames with its stations; at most " +
                                  Reader::fmt(kMaxFrames) + " in all");
  read_temperatures(r, root, plan);
  read_temperature_model(r, root, plan);
  if (!plan.temperatures.empty() && plan_frames * static_cast<double>(plan.temperatures.size()) > kMaxFrames)
    r.fail(root.get("temperature"), "temperature",
           "the plan's steps acquire " + Reader::fmt(plan_frames * static_cast<double>(plan.temperatures.size())) +
               " frames at its set points; at most " + Reader::fmt(kMaxFrames) + " in all");
  return plan;
}

calib::Plan load_plan(const std::string& path) {
  return parse_plan(read_text_file(path, "plan file"), path);
}

}  // namespace fogcal::bench
