#include "chamber_controller.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "fogcal/model/units.hpp"

namespace fogcal::sim {

namespace {
constexpr int kIllegalFunction = 1, kIllegalAddress = 2, kIllegalValue = 3;

wire::RegisterField field(int address, wire::RegisterType type, double scale, wire::RegisterAccess access) {
  wire::RegisterField f;
  f.address = address;
  f.type = type;
  f.scale = scale;
  f.access = access;
  return f;
}
}  // namespace

bench::ChamberConfig ChamberOptions::default_chamber_map() {
  using T = wire::RegisterType;
  using A = wire::RegisterAccess;
  bench::ChamberConfig c;
  c.name = "sim";
  c.set_point = field(0, T::I16, 0.1, A::ReadWrite);
  c.air_temperature = field(1, T::I16, 0.1, A::Read);
  c.run = field(2, T::U16, 1.0, A::ReadWrite);
  c.alarm = field(3, T::U16, 1.0, A::Read);
  c.ramp = field(4, T::U16, 0.1, A::ReadWrite);
  c.min_set_point_degc = -40.0;
  c.max_set_point_degc = 150.0;
  c.max_ramp_degc_per_min = 2.0;
  return c;
}

ChamberController::ChamberController(const ChamberOptions& o)
    : options_(o), set_point_(o.ambient_degc), ramp_(o.ramp_degc_per_min), target_(o.ambient_degc), air_(o.ambient_degc),
      block_(o.ambient_degc) {
  const bench::ChamberConfig& m = options_.map;
  std::vector<const wire::RegisterField*> fields = {&m.set_point, &m.air_temperature, &m.run, &m.alarm};
  if (m.ramp) fields.push_back(&*m.ramp);
  for (const wire::RegisterField* f : fields) register_count_ = std::max(register_count_, f->address + f->width());
  // Overlapping fields would make one register two values: a map no controller has.
  for (std::size_t i = 0; i < fields.size(); ++i)
    for (std::size_t j = i + 1; j < fields.size(); ++j)
      if (fields[i]->address < fields[j]->address + fields[j]->width() && fields[j]->address < fields[i]->address + fields[i]->width())
        throw std::invalid_argument("chamber map: the fields at " + fields[i]->describe() + " and " + fields[j]->describe() +
                                    " overlap");
}

void ChamberController::set_alarm(std::uint32_t bits) {
  alarm_ = bits;
  if (bits != 0) running_ = false;
}

void ChamberController::oscillate(double amplitude_degc, double period_s) {
  amplitude_ = amplitude_degc;
  period_ = period_s;
}

void ChamberController::tick(double dt) {
  time_ += dt;
  const bool controlling = running_ && alarm_ == 0;
  const double goal = controlling ? set_point_ : options_.ambient_degc;
  const double step = ramp_ / 60.0 * dt;
  target_ += std::clamp(goal - target_, -step, step);
  double drive = target_;
  if (controlling && amplitude_ > 0.0) drive += amplitude_ * std::sin(2.0 * units::kPi * time_ / period_);
  air_ += (drive - air_) * (1.0 - std::exp(-dt / std::max(options_.air_lag_s, 1e-9)));
  block_ += (air_ - block_) * (1.0 - std::exp(-dt / std::max(options_.block_lag_s, 1e-9)));
}

void ChamberController::put(std::vector<std::uint16_t>& image, const wire::RegisterField& f, double value) const {
  if (const auto regs = f.encode(value))
    std::copy(regs->begin(), regs->end(), image.begin() + f.address);
}

void ChamberController::fill(std::uint16_t* registers) const {
  const bench::ChamberConfig& m = options_.map;
  std::vector<std::uint16_t> image(static_cast<std::size_t>(register_count_), 0);
  put(image, m.set_point, set_point_);
  put(image, m.air_temperature, air_);
  put(image, m.run, static_cast<double>(running_ ? m.run_value : m.stop_value));
  put(image, m.alarm, static_cast<double>(alarm_));
  if (m.ramp) put(image, *m.ramp, ramp_);
  std::copy(image.begin(), image.end(), registers);
}

int ChamberController::handle(const std::uint8_t* pdu, int length, Clock::time_point) {
  if (length < 5) return kIllegalValue;
  const int function = pdu[0];
  const int address = (pdu[1] << 8) | pdu[2];
  if (function == 0x03 || function == 0x04) {
    const int count = (pdu[3] << 8) | pdu[4];
    if (count < 1 || count > 125) return kIllegalValue;
    return address + count <= register_count_ ? 0 : kIllegalAddress;
  }
  std::vector<std::pair<int, std::uint16_t>> writes;
  if (function == 0x06) {
    writes.emplace_back(address, static_cast<std::uint16_t>((pdu[3] << 8) | pdu[4]));
  } else if (function == 0x10) {
    const int count = (pdu[3] << 8) | pdu[4];
    if (count < 1 || count > 123 || length < 6 + 2 * count || pdu[5] != 2 * count) return kIllegalValue;
    for (int i = 0; i < count; ++i)
      writes.emplace_back(address + i, static_cast<std::uint16_t>((pdu[6 + 2 * i] << 8) | pdu[7 + 2 * i]));
  } else {
    return kIllegalFunction;
  }
  return apply(writes);
}

int ChamberController::apply(const std::vector<std::pair<int, std::uint16_t>>& writes) {
  const bench::ChamberConfig& m = options_.map;
  std::map<int, std::uint16_t> w(writes.begin(), writes.end());
  // Each written register must belong to a writable field, and a 32-bit field be written whole.
  std::vector<const wire::RegisterField*> writable = {&m.set_point, &m.run};
  if (m.ramp) writable.push_back(&*m.ramp);
  std::vector<std::pair<const wire::RegisterField*, double>> values;
  for (const wire::RegisterField* f : writable) {
    int present = 0;
    std::uint16_t regs[2] = {0, 0};
    for (int k = 0; k < f->width(); ++k)
      if (const auto it = w.find(f->address + k); it != w.end()) {
        regs[k] = it->second;
        ++present;
        w.erase(it);
      }
    if (present == 0) continue;
    if (present != f->width()) return kIllegalAddress;
    values.emplace_back(f, f->decode(regs));
  }
  if (!w.empty()) return kIllegalAddress;
  // Check every value before applying any.
  for (const auto& [f, v] : values) {
    if (f == &m.set_point && (refuse_ || !std::isfinite(v) || v < options_.min_set_point_degc || v > options_.max_set_point_degc))
      return kIllegalValue;
    if (f == &m.run && v != static_cast<double>(m.run_value) && v != static_cast<double>(m.stop_value)) return kIllegalValue;
    if (m.ramp && f == &*m.ramp && !(v > 0.0 && v <= 100.0)) return kIllegalValue;
  }
  for (const auto& [f, v] : values) {
    if (f == &m.set_point) set_point_ = v;
    if (f == &m.run) running_ = v == static_cast<double>(m.run_value) && alarm_ == 0;
    if (m.ramp && f == &*m.ramp) ramp_ = v;
  }
  return 0;
}

}  // namespace fogcal::sim
