// The fit over temperature (docs/model.md §Temperature model): the degree of each polynomial by
// backward elimination, the joint full fit, the per-set-point fits.
#include "fogcal/calib/temperature_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "fogcal/calib/allan.hpp"  // chi2_quantile

namespace fogcal::calib {

namespace {

struct Tagged {
  double temperature = 0.0;
  bool turn = false;
  std::size_t index = 0;
};

std::vector<Tagged> by_temperature(const Observations& obs) {
  std::vector<Tagged> all;
  for (std::size_t k = 0; k < obs.points.size(); ++k) all.push_back({obs.points[k].temperature, false, k});
  for (std::size_t k = 0; k < obs.turns.size(); ++k) all.push_back({obs.turns[k].temperature, true, k});
  for (const Tagged& t : all)
    if (!std::isfinite(t.temperature))
      throw std::invalid_argument(std::string("fit over temperature: ") + (t.turn ? "rate turn " : "static point ") +
                                  std::to_string(t.index) + " has no temperature");
  std::stable_sort(all.begin(), all.end(), [](const Tagged& a, const Tagged& b) { return a.temperature < b.temperature; });
  return all;
}

model::TemperatureModel shape_of(const TemperatureFitOptions& options, const std::vector<int>& degrees) {
  model::TemperatureModel m;
  m.reference_temperature = options.reference_temperature;
  for (std::size_t k = 0; k < degrees.size(); ++k)
    if (degrees[k] > 0)
      m.terms.push_back({options.dependent[k], std::vector<double>(static_cast<std::size_t>(degrees[k]), 0.0)});
  return m;
}

// (a_d / σ_d)² of the highest term of coefficient `coefficient` in `fit`.
double highest_term_statistic(const FullFitResult& fit, int coefficient, int degree) {
  const std::string name = model::temperature_term_name(coefficient, degree);
  for (const EstimatedValue& v : fit.temperature_values)
    if (v.name == name) return (v.value / v.sigma) * (v.value / v.sigma);
  throw std::logic_error("fit over temperature: no term " + name);
}

}  // namespace

std::vector<Observations> split_by_temperature(const Observations& obs, double gap) {
  const std::vector<Tagged> sorted = by_temperature(obs);
  std::vector<std::vector<Tagged>> groups;
  for (std::size_t k = 0; k < sorted.size(); ++k) {
    if (k == 0 || sorted[k].temperature - sorted[k - 1].temperature > gap) groups.emplace_back();
    groups.back().push_back(sorted[k]);
  }
  std::vector<Observations> out;
  for (std::vector<Tagged>& g : groups) {
    std::sort(g.begin(), g.end(), [](const Tagged& a, const Tagged& b) {
      return a.turn != b.turn ? !a.turn : a.index < b.index;
    });
    Observations o = obs;
    o.points.clear();
    o.turns.clear();
    for (const Tagged& t : g)
      if (t.turn) o.turns.push_back(obs.turns[t.index]);
      else o.points.push_back(obs.points[t.index]);
    out.push_back(std::move(o));
  }
  return out;
}

TemperatureFitResult fit_over_temperature(const Observations& obs, const TemperatureFitOptions& options) {
  if (options.max_degree < 0 || options.max_degree > model::kMaxTemperatureDegree)
    throw std::invalid_argument("fit over temperature: max_degree " + std::to_string(options.max_degree) +
                                " is outside 0 to " + std::to_string(model::kMaxTemperatureDegree));
  if (!(options.significance > 0.0 && options.significance < 1.0))
    throw std::invalid_argument("fit over temperature: significance must be in (0, 1)");
  if (!(options.set_point_gap > 0.0)) throw std::invalid_argument("fit over temperature: set_point_gap must be > 0");
  std::vector<bool> named(static_cast<std::size_t>(model::kCoefficientCount), false);
  for (int c : options.dependent) {
    if (c < 0 || c >= model::kCoefficientCount)
      throw std::invalid_argument("fit over temperature: dependent coefficient " + std::to_string(c) + " is outside the layout");
    if (named[static_cast<std::size_t>(c)])
      throw std::invalid_argument("fit over temperature: " + model::coefficient_name(c) + " is named twice as dependent");
    named[static_cast<std::size_t>(c)] = true;
  }
  const std::vector<Tagged> sorted = by_temperature(obs);
  if (sorted.empty()) throw std::invalid_argument("fit over temperature: no static points and no rate turns");

  TemperatureFitResult result;
  result.min_temperature = sorted.front().temperature;
  result.max_temperature = sorted.back().temperature;
  const double keep = chi2_quantile(1.0 - options.significance, 1.0);

  // Backward elimination: every polynomial starts at max_degree; after each joint fit, every one
  // whose highest term fails the test loses it, until all highest terms pass (or are gone).
  std::vector<int> degrees(options.dependent.size(), options.max_degree);
  for (std::size_t k = 0; k < options.dependent.size(); ++k)
    result.degrees.push_back({options.dependent[k], model::coefficient_name(options.dependent[k]), options.max_degree,
                              std::vector<double>(static_cast<std::size_t>(options.max_degree), 0.0)});
  FullFitOptions fo = options.fit;
  for (;;) {
    fo.temperature = shape_of(options, degrees);
    result.joint = fit_full(obs, fo);
    ++result.fits;
    if (!options.choose_degrees) break;
    bool changed = false;
    for (std::size_t k = 0; k < degrees.size(); ++k) {
      if (degrees[k] == 0) continue;
      const double z2 = highest_term_statistic(result.joint, options.dependent[k], degrees[k]);
      result.degrees[k].statistics[static_cast<std::size_t>(options.max_degree - degrees[k])] = z2;
      if (z2 < keep) {
        --degrees[k];
        changed = true;
      }
    }
    if (!changed) break;
  }
  for (std::size_t k = 0; k < degrees.size(); ++k) {
    result.degrees[k].degree = degrees[k];
    result.degrees[k].statistics.resize(static_cast<std::size_t>(options.max_degree - std::max(degrees[k], 1) + 1));
  }

  if (options.per_temperature_fits) {
    FullFitOptions single = options.fit;
    single.temperature.reset();
    for (const Observations& group : split_by_temperature(obs, options.set_point_gap)) {
      SetPointFit s;
      s.points = group.points.size();
      s.turns = group.turns.size();
      double sum = 0.0;
      s.min_temperature = std::numeric_limits<double>::infinity();
      s.max_temperature = -s.min_temperature;
      auto add = [&](double t) {
        sum += t;
        s.min_temperature = std::min(s.min_temperature, t);
        s.max_temperature = std::max(s.max_temperature, t);
      };
      for (const StaticPoint& p : group.points) add(p.temperature);
      for (const RateTurn& t : group.turns) add(t.temperature);
      s.temperature = sum / static_cast<double>(s.points + s.turns);
      try {
        s.fit = fit_full(group, single);
      } catch (const std::exception& e) {
        s.error = e.what();
      }
      result.set_points.push_back(std::move(s));
    }
  }
  return result;
}

}  // namespace fogcal::calib
