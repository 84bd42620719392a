#include "fogcal/calib/plan_design.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <variant>

#include "fogcal/model/stand.hpp"

namespace fogcal::calib {

Plan to_plan(const PlanDesign& d) {
  Plan plan;
  plan.name = d.name;
  plan.source = d.name;
  plan.sample_rate = d.sample_rate;
  for (const PositionDesign& p : d.positions) {
    for (double h : p.headings) plan.steps.push_back(StaticStep{p.up, h, p.settle, p.dwell_frames});
    if (p.turns)
      for (double sense : {+1.0, -1.0})
        plan.steps.push_back(TurnStep{p.up, sense * 2.0 * units::kPi, d.turns.rate, d.turns.accel, d.turns.settle, d.turns.margin_frames});
  }
  return plan;
}

std::optional<PlanDesign> design_of(const Plan& plan) {
  if (!plan.temperatures.empty()) return std::nullopt;  // chamber set points: not in the design (yet)
  PlanDesign d;
  d.name = plan.name;
  d.sample_rate = plan.sample_rate;
  bool have_turns = false;
  for (std::size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    if (const auto* st = std::get_if<StaticStep>(&s)) {
      // A new position when the axis up changes, after a turn pair, or at another dwell or settle.
      if (d.positions.empty() || d.positions.back().up != st->up || d.positions.back().turns ||
          d.positions.back().dwell_frames != st->dwell_frames || d.positions.back().settle != st->settle)
        d.positions.push_back(PositionDesign{st->up, {}, false, st->dwell_frames, st->settle});
      d.positions.back().headings.push_back(st->heading);
      continue;
    }
    const auto* t = std::get_if<TurnStep>(&s);
    if (!t || i + 1 >= plan.steps.size()) return std::nullopt;
    const auto* back = std::get_if<TurnStep>(&plan.steps[i + 1]);
    // A pair: +360° then −360° with the same profile, after the position's static points.
    if (!back || t->up != back->up || t->angle != 2.0 * units::kPi || back->angle != -2.0 * units::kPi ||
        t->rate != back->rate || t->accel != back->accel || t->settle != back->settle ||
        t->margin_frames != back->margin_frames || d.positions.empty() || d.positions.back().up != t->up ||
        d.positions.back().turns)
      return std::nullopt;
    const TurnDesign td{t->rate, t->accel, t->settle, t->margin_frames};
    if (have_turns && (td.rate != d.turns.rate || td.accel != d.turns.accel || td.settle != d.turns.settle ||
                       td.margin_frames != d.turns.margin_frames))
      return std::nullopt;  // the file's [turns] is one profile for all
    d.turns = td;
    have_turns = true;
    d.positions.back().turns = true;
    ++i;
  }
  if (d.positions.empty()) return std::nullopt;
  return d;
}

bool DesignEvaluation::meets(const std::vector<double>& target) const {
  if (!unobservable.empty() || sigma.size() < target.size()) return false;
  for (std::size_t i = 0; i < target.size(); ++i)
    if (!(sigma[i] <= target[i])) return false;
  return true;
}

namespace {

std::string fixed(double v, int precision) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(precision);
  o << v;
  return o.str();
}
std::string seconds(double s) { return fixed(s, 1) + " s"; }

class Search {
 public:
  Search(const DesignEvaluator& e, const PlanSearchOptions& o) : evaluate_(e), o_(o) {}

  DesignEvaluation eval(const PlanDesign& d) {
    ++result_.evaluations;
    return evaluate_(d);
  }

  /// Keeps `d` if it meets the target in less time than the best so far.
  bool offer(const PlanDesign& d, const DesignEvaluation& e, const std::string& why) {
    if (!e.meets(o_.target_sigma) || e.stand_time >= result_.evaluation.stand_time) return false;
    result_.design = d;
    result_.evaluation = e;
    result_.trail.push_back(why + ": " + seconds(e.stand_time));
    return true;
  }

  /// The least whole-frame scale of every dwell (from the design's own) that meets the target,
  /// by bisection on the factor (the predicted σ falls as the dwells grow); nullopt if even the
  /// largest factor tried fails.
  std::optional<std::pair<PlanDesign, DesignEvaluation>> least_dwell(const PlanDesign& d, double hi) {
    auto scaled = [&](double f) {
      PlanDesign s = d;
      for (PositionDesign& p : s.positions)
        p.dwell_frames = std::max(o_.min_dwell_frames, static_cast<std::size_t>(std::ceil(f * static_cast<double>(p.dwell_frames))));
      return s;
    };
    PlanDesign top = scaled(hi);
    DesignEvaluation e_top = eval(top);
    if (!e_top.meets(o_.target_sigma)) return std::nullopt;
    double lo = 0.0;
    std::pair<PlanDesign, DesignEvaluation> best{top, e_top};
    for (int k = 0; k < 7; ++k) {  // the factor to within hi/128
      const double mid = 0.5 * (lo + hi);
      PlanDesign m = scaled(mid);
      DesignEvaluation e = eval(m);
      if (e.meets(o_.target_sigma)) {
        hi = mid;
        best = {m, e};
      } else {
        lo = mid;
      }
    }
    return best;
  }

  /// `d` with one position per static point (each its own dwell), the turns after the face's last.
  static PlanDesign per_point(const PlanDesign& d) {
    PlanDesign out = d;
    out.positions.clear();
    for (const PositionDesign& p : d.positions)
      for (std::size_t h = 0; h < p.headings.size(); ++h) {
        PositionDesign one = p;
        one.headings = {p.headings[h]};
        one.turns = p.turns && h + 1 == p.headings.size();
        out.positions.push_back(one);
      }
    return out;
  }

  /// Consecutive positions of one face with the same dwell and settle and no turns between, merged
  /// (the same steps, a shorter file).
  static PlanDesign merged(const PlanDesign& d) {
    PlanDesign out = d;
    out.positions.clear();
    for (const PositionDesign& p : d.positions) {
      if (!out.positions.empty()) {
        PositionDesign& last = out.positions.back();
        if (last.up == p.up && !last.turns && last.dwell_frames == p.dwell_frames && last.settle == p.settle) {
          last.headings.insert(last.headings.end(), p.headings.begin(), p.headings.end());
          last.turns = p.turns;
          continue;
        }
      }
      out.positions.push_back(p);
    }
    return out;
  }

  /// Each point's dwell lowered by bisection while the target holds (the points that matter least
  /// give up their time first), for `rounds` passes over the points.
  void refine_dwells(PlanDesign d, DesignEvaluation e, int rounds) {
    d = per_point(d);
    for (int round = 0; round < rounds; ++round) {
      bool improved = false;
      for (std::size_t i = 0; i < d.positions.size(); ++i) {
        std::size_t lo = o_.min_dwell_frames, hi = d.positions[i].dwell_frames;  // hi meets the target
        if (lo >= hi) continue;
        PlanDesign trial = d;
        auto holds = [&](std::size_t frames) {  // keeps `frames` as the least known to meet the target
          trial.positions[i].dwell_frames = frames;
          DesignEvaluation at = eval(trial);
          if (!at.meets(o_.target_sigma)) return false;
          hi = frames;
          e = std::move(at);
          return true;
        };
        if (!holds(lo))
          while (hi - lo > std::max<std::size_t>(1, hi / 16))  // to within 1/16 of the dwell
            if (const std::size_t mid = lo + (hi - lo) / 2; !holds(mid)) lo = mid;
        if (hi < d.positions[i].dwell_frames) {
          d.positions[i].dwell_frames = hi;
          improved = true;
        }
      }
      if (!improved) break;
    }
    offer(merged(d), e, "every point's dwell lowered while the target holds");
  }

  PlanSearchResult run(const PlanDesign& start) {
    result_.design = start;
    result_.evaluation = eval(start);
    if (!result_.evaluation.meets(o_.target_sigma))
      throw std::invalid_argument("plan search: the starting plan '" + start.name + "' does not meet the target σ");
    result_.trail.push_back("start (" + start.name + "): " + seconds(result_.evaluation.stand_time));

    // 1. Structure: headings per face, which faces turn, the turns' profile, one or two passes
    //    over the faces; each at the least uniform dwell that meets the target.
    const std::vector<std::vector<double>> heading_sets = {
        {0.0, 90.0, 180.0, 270.0}, {0.0, 120.0, 240.0}, {0.0, 180.0}, {90.0, 270.0}, {0.0, 90.0}};
    std::vector<std::vector<bool>> turn_sets;
    std::vector<bool> as_given, all(start.positions.size(), true), none(start.positions.size(), false);
    for (const PositionDesign& p : start.positions) as_given.push_back(p.turns);
    turn_sets.push_back(as_given);
    for (const auto& t : {all, none})
      if (t != as_given) turn_sets.push_back(t);
    std::vector<TurnDesign> profiles{start.turns};
    TurnDesign fast = start.turns;
    fast.rate = o_.turn_limit.rate;
    fast.accel = o_.turn_limit.accel;
    fast.settle = o_.min_settle;
    if (fast.rate > 0.0 && fast.accel > 0.0) profiles.push_back(fast);
    std::size_t start_points = 0;
    for (const PositionDesign& p : start.positions) start_points += p.headings.size();
    const double start_dwell = static_cast<double>(start.positions.front().dwell_frames);

    struct Candidate {
      PlanDesign design;
      DesignEvaluation evaluation;
      std::string what;
    };
    // How the faces' points are arranged in time (docs/plan-design.md §The search):
    //  - the faces in the start's order, each with all its headings;
    //  - each face followed by its opposite (the g-sensitivity and the bias come from differences
    //    of opposite faces: adjacent in time, the slow noise cancels more);
    //  - chopped: opposite faces alternating one heading at a time (+X h0, −X h0, +X h1, −X h1, …),
    //    so that every difference is taken over one visit's separation;
    //  - a ring: at each heading in turn, the faces of the stand's toolface ring (+X, −Y, −X, +Y on
    //    a 3-axis stand: 90° toolface moves) and then the remaining faces alternating with their
    //    opposites, chopped the same way.
    // A visit is (position of the start, heading index); the turns follow a face's last visit.
    enum class Arrangement { AsGiven, Paired, Chopped, Ring };
    std::vector<std::size_t> given(start.positions.size()), paired;
    for (std::size_t i = 0; i < given.size(); ++i) given[i] = i;
    std::vector<bool> used(start.positions.size(), false);
    for (std::size_t i = 0; i < start.positions.size(); ++i) {
      if (used[i]) continue;
      used[i] = true;
      paired.push_back(i);
      const Eigen::Vector3d up = model::up_vector(start.positions[i].up);
      for (std::size_t j = i + 1; j < start.positions.size(); ++j)
        if (!used[j] && model::up_vector(start.positions[j].up).dot(up) < -0.5) {
          used[j] = true;
          paired.push_back(j);
          break;
        }
    }
    // The toolface ring: the faces a 3-axis stand holds at 90° inclination, by toolface.
    std::vector<std::size_t> ring, rest;
    for (std::size_t i : paired) {
      const model::StandPose pose = model::stand_pose_for(start.positions[i].up);
      (std::abs(pose.inclination - 0.5 * units::kPi) < 1e-9 ? ring : rest).push_back(i);
    }
    std::sort(ring.begin(), ring.end(), [&](std::size_t a, std::size_t b) {
      return model::stand_pose_for(start.positions[a].up).toolface < model::stand_pose_for(start.positions[b].up).toolface;
    });
    std::vector<Arrangement> arrangements{Arrangement::AsGiven};
    if (paired != given) arrangements.push_back(Arrangement::Paired);
    arrangements.push_back(Arrangement::Chopped);
    if (ring.size() >= 3) arrangements.push_back(Arrangement::Ring);
    auto arrangement_name = [](Arrangement a) {
      switch (a) {
        case Arrangement::AsGiven: return "faces as given";
        case Arrangement::Paired: return "opposite faces adjacent";
        case Arrangement::Chopped: return "opposite faces alternating at each heading";
        case Arrangement::Ring: return "toolface ring at each heading";
      }
      return "";
    };
    // The visits of one pass: (position of the start, heading index or -1 for all its headings).
    auto visits_of = [&](Arrangement a, std::size_t headings) {
      std::vector<std::pair<std::size_t, int>> v;
      if (a == Arrangement::AsGiven || a == Arrangement::Paired) {
        for (std::size_t i : a == Arrangement::AsGiven ? given : paired) v.emplace_back(i, -1);
        return v;
      }
      auto chop = [&](const std::vector<std::size_t>& faces) {  // consecutive opposite pairs, chopped
        for (std::size_t k = 0; k < faces.size(); k += 2) {
          const std::size_t n = std::min<std::size_t>(2, faces.size() - k);
          for (std::size_t h = 0; h < headings; ++h)
            for (std::size_t m = 0; m < n; ++m) v.emplace_back(faces[k + m], static_cast<int>(h));
        }
      };
      if (a == Arrangement::Chopped) {
        chop(paired);
      } else {
        for (std::size_t h = 0; h < headings; ++h)
          for (std::size_t i : ring) v.emplace_back(i, static_cast<int>(h));
        chop(rest);
      }
      return v;
    };

    std::vector<Candidate> candidates;
    for (const Arrangement arrangement : arrangements)
    for (int passes = 1; passes <= 2; ++passes)
      for (const auto& headings : heading_sets)
        for (const auto& turns : turn_sets)
          for (const TurnDesign& profile : profiles) {
            PlanDesign d = start;
            d.turns = profile;
            d.positions.clear();
            const std::size_t points = static_cast<std::size_t>(passes) * headings.size() * start.positions.size();
            // The start's total dwell shared among the points.
            const auto dwell = static_cast<std::size_t>(std::ceil(start_dwell * static_cast<double>(start_points) / static_cast<double>(points)));
            for (int pass = 0; pass < passes; ++pass) {
              // A second pass takes the headings halfway between the first's.
              const double offset = pass == 0 ? 0.0 : 180.0 / static_cast<double>(headings.size());
              const auto visits = visits_of(arrangement, headings.size());
              std::vector<std::size_t> last(start.positions.size(), visits.size());  // each face's last visit
              for (std::size_t k = 0; k < visits.size(); ++k) last[visits[k].first] = k;
              for (std::size_t k = 0; k < visits.size(); ++k) {
                const auto [i, h] = visits[k];
                PositionDesign p = start.positions[i];
                p.turns = pass == 0 && turns[i] && last[i] == k;
                p.settle = o_.min_settle;
                p.dwell_frames = dwell;
                p.headings.clear();
                if (h < 0) {
                  for (double x : headings) p.headings.push_back((x + offset) * units::kDeg);
                  // Serpentine: every other position walks its headings backwards (short moves).
                  if ((k + static_cast<std::size_t>(pass)) % 2 == 1) std::reverse(p.headings.begin(), p.headings.end());
                } else {
                  p.headings.push_back((headings[static_cast<std::size_t>(h)] + offset) * units::kDeg);
                }
                d.positions.push_back(p);
              }
            }
            const std::string what = std::string(arrangement_name(arrangement)) + ", " + std::to_string(passes) + " pass" + (passes > 1 ? "es" : "") + ", " +
                                     std::to_string(headings.size()) + " headings from " + fixed(headings.front(), 0) + " deg, " +
                                     std::to_string(std::count(turns.begin(), turns.end(), true)) + " faces turning at " +
                                     fixed(profile.rate / units::kDeg, 1) + " deg/s";
            if (auto r = least_dwell(d, 2.0)) {
              candidates.push_back({r->first, r->second, what});
              offer(r->first, r->second, what + ", least uniform dwell " + std::to_string(r->first.positions.front().dwell_frames) + " frames");
            }
          }

    // 2. Dwell per point, on the few fastest structures (and on the start).
    std::sort(candidates.begin(), candidates.end(),
              [](const Candidate& a, const Candidate& b) { return a.evaluation.stand_time < b.evaluation.stand_time; });
    candidates.resize(std::min<std::size_t>(candidates.size(), 3));
    candidates.push_back({start, result_.evaluation, "the start"});
    for (const Candidate& c : candidates) refine_dwells(c.design, c.evaluation, 2);
    return result_;
  }

 private:
  const DesignEvaluator& evaluate_;
  const PlanSearchOptions& o_;
  PlanSearchResult result_;
};

}  // namespace

PlanSearchResult optimise_plan(const PlanDesign& start, const DesignEvaluator& evaluate, const PlanSearchOptions& options) {
  Search s(evaluate, options);
  return s.run(start);
}

}  // namespace fogcal::calib
