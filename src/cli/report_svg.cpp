#include "report_svg.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace fogcal::cli::svg {

namespace {

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

/// "Nice" tick values covering [lo, hi]: steps of 1, 2 or 5 × 10^k, about `target` of them.
std::vector<double> linear_ticks(double lo, double hi, int target) {
  const double span = hi - lo;
  if (!(span > 0.0)) return {lo};
  const double raw = span / target, mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double r = raw / mag;
  const double step = (r < 1.5 ? 1.0 : r < 3.5 ? 2.0 : r < 7.5 ? 5.0 : 10.0) * mag;
  std::vector<double> t;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
  return t;
}

std::string tick_label(double v, bool log) {
  char b[32];
  if (log) {
    const double e = std::log10(v);
    if (std::abs(e - std::round(e)) < 1e-9) {
      std::snprintf(b, sizeof b, "1e%d", static_cast<int>(std::lround(e)));
      return b;
    }
  }
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

}  // namespace

std::string escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string Chart::render() const {
  const double left = 64, right = 14, top = 26, bottom = 58;
  const double pw = width - left - right, ph = height - top - bottom;
  // Data ranges (with the bands and the error bars).
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const Series& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      const double e = s.error.empty() ? 0.0 : s.error[i];
      if (log_x && !(s.x[i] > 0.0)) continue;
      if (log_y && !(s.y[i] > 0.0)) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, log_y ? s.y[i] : s.y[i] - e);
      y1 = std::max(y1, log_y ? s.y[i] : s.y[i] + e);
    }
  for (const Band& b : bands) {
    if (fit_data) continue;
    y0 = std::min(y0, b.low);
    y1 = std::max(y1, b.high);
  }
  for (double g : y_guides) {
    y0 = std::min(y0, g);
    y1 = std::max(y1, g);
  }
  for (double t : x_ticks) {
    x0 = std::min(x0, t);
    x1 = std::max(x1, t);
  }
  if (!std::isfinite(x0)) x0 = 0.0, x1 = 1.0;
  if (!std::isfinite(y0)) y0 = -1.0, y1 = 1.0;
  if (x1 <= x0) x1 = x0 + 1.0;
  if (y1 <= y0) y1 = y0 + 1.0;
  std::vector<double> xt = x_ticks, yt;
  if (log_x) {
    x0 = std::pow(10.0, std::floor(std::log10(x0)));
    x1 = std::pow(10.0, std::ceil(std::log10(x1)));
    if (xt.empty())
      for (double v = x0; v <= x1 * 1.0001; v *= 10.0) xt.push_back(v);
  } else {
    const double pad = 0.04 * (x1 - x0);
    x0 -= pad;
    x1 += pad;
    if (xt.empty()) xt = linear_ticks(x0, x1, 8);
  }
  if (log_y) {
    y0 = std::pow(10.0, std::floor(std::log10(y0)));
    y1 = std::pow(10.0, std::ceil(std::log10(y1)));
    for (double v = y0; v <= y1 * 1.0001; v *= 10.0) yt.push_back(v);
  } else {
    const double pad = 0.08 * (y1 - y0);
    y0 -= pad;
    y1 += pad;
    yt = linear_ticks(y0, y1, 6);
  }
  auto fx = [&](double x) { return log_x ? std::log10(x) : x; };
  auto fy = [&](double y) { return log_y ? std::log10(y) : y; };
  auto X = [&](double x) { return left + (fx(x) - fx(x0)) / (fx(x1) - fx(x0)) * pw; };
  auto Y = [&](double y) { return top + (fy(y1) - fy(std::clamp(y, y0, y1))) / (fy(y1) - fy(y0)) * ph; };

  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 " << num(width) << " " << num(height)
    << "\" class=\"chart\" role=\"img\" aria-label=\"" << escape(title) << "\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\"11\">\n";
  s << "<rect x=\"0\" y=\"0\" width=\"" << num(width) << "\" height=\"" << num(height) << "\" fill=\"white\"/>\n";
  s << "<text x=\"" << num(left) << "\" y=\"16\" font-size=\"12\" font-weight=\"bold\" fill=\"#222\">" << escape(title) << "</text>\n";
  for (const Band& b : bands)  // Y clamps to the plot: a band wider than the data fills it
    s << "<rect x=\"" << num(left) << "\" y=\"" << num(Y(b.high)) << "\" width=\"" << num(pw) << "\" height=\""
      << num(Y(b.low) - Y(b.high)) << "\" fill=\"" << b.fill << "\"/>\n";
  s << "<g stroke=\"#d0d0d0\" stroke-width=\"0.6\">\n";
  for (double t : xt)
    if (t >= x0 && t <= x1) s << "<line x1=\"" << num(X(t)) << "\" y1=\"" << num(top) << "\" x2=\"" << num(X(t)) << "\" y2=\"" << num(top + ph) << "\"/>\n";
  for (double t : yt)
    if (t >= y0 && t <= y1) s << "<line x1=\"" << num(left) << "\" y1=\"" << num(Y(t)) << "\" x2=\"" << num(left + pw) << "\" y2=\"" << num(Y(t)) << "\"/>\n";
  s << "</g>\n";
  for (double g : y_guides)
    s << "<line x1=\"" << num(left) << "\" y1=\"" << num(Y(g)) << "\" x2=\"" << num(left + pw) << "\" y2=\"" << num(Y(g))
      << "\" stroke=\"#b22222\" stroke-width=\"0.8\" stroke-dasharray=\"4,3\"/>\n";
  if (!log_y && y0 < 0.0 && y1 > 0.0)
    s << "<line x1=\"" << num(left) << "\" y1=\"" << num(Y(0.0)) << "\" x2=\"" << num(left + pw) << "\" y2=\"" << num(Y(0.0))
      << "\" stroke=\"#666\" stroke-width=\"0.8\"/>\n";
  s << "<rect x=\"" << num(left) << "\" y=\"" << num(top) << "\" width=\"" << num(pw) << "\" height=\"" << num(ph)
    << "\" fill=\"none\" stroke=\"#444\" stroke-width=\"0.8\"/>\n";
  for (double t : xt)
    if (t >= x0 && t <= x1)
      s << "<text x=\"" << num(X(t)) << "\" y=\"" << num(top + ph + 14) << "\" text-anchor=\"middle\" fill=\"#333\">" << tick_label(t, log_x) << "</text>\n";
  for (double t : yt)
    if (t >= y0 && t <= y1)
      s << "<text x=\"" << num(left - 5) << "\" y=\"" << num(Y(t) + 4) << "\" text-anchor=\"end\" fill=\"#333\">" << tick_label(t, log_y) << "</text>\n";
  s << "<text x=\"" << num(left + pw / 2) << "\" y=\"" << num(top + ph + 30) << "\" text-anchor=\"middle\" fill=\"#222\">" << escape(x_label) << "</text>\n";
  s << "<text x=\"14\" y=\"" << num(top + ph / 2) << "\" transform=\"rotate(-90 14 " << num(top + ph / 2)
    << ")\" text-anchor=\"middle\" fill=\"#222\">" << escape(y_label) << "</text>\n";
  for (const Series& se : series) {
    if (se.line) {
      s << "<polyline fill=\"none\" stroke=\"" << se.colour << "\" stroke-width=\"1.2\" points=\"";
      for (std::size_t i = 0; i < se.x.size(); ++i)
        if ((!log_x || se.x[i] > 0) && (!log_y || se.y[i] > 0)) s << num(X(se.x[i])) << "," << num(Y(se.y[i])) << " ";
      s << "\"/>\n";
    }
    for (std::size_t i = 0; i < se.x.size(); ++i) {
      if ((log_x && !(se.x[i] > 0)) || (log_y && !(se.y[i] > 0))) continue;
      const double cx = X(se.x[i]), cy = Y(se.y[i]);
      if (!se.error.empty() && se.error[i] > 0.0)
        s << "<line x1=\"" << num(cx) << "\" y1=\"" << num(Y(se.y[i] - se.error[i])) << "\" x2=\"" << num(cx) << "\" y2=\""
          << num(Y(se.y[i] + se.error[i])) << "\" stroke=\"" << se.colour << "\" stroke-width=\"0.8\"/>\n";
      if (!se.markers) continue;
      if (se.marker == "square")
        s << "<rect x=\"" << num(cx - 2.4) << "\" y=\"" << num(cy - 2.4) << "\" width=\"4.8\" height=\"4.8\" fill=\"" << se.colour << "\"/>\n";
      else if (se.marker == "diamond")
        s << "<polygon points=\"" << num(cx) << "," << num(cy - 3.2) << " " << num(cx + 3.2) << "," << num(cy) << " " << num(cx) << ","
          << num(cy + 3.2) << " " << num(cx - 3.2) << "," << num(cy) << "\" fill=\"" << se.colour << "\"/>\n";
      else
        s << "<circle cx=\"" << num(cx) << "\" cy=\"" << num(cy) << "\" r=\"2.4\" fill=\"" << se.colour << "\"/>\n";
    }
  }
  // Legend: one row under the axis label.
  double lx = left;
  const double ly = height - 6;
  auto width_of = [](const std::string& t) { return 6.0 * static_cast<double>(t.size()) + 28.0; };
  for (const Band& b : bands) {
    if (b.label.empty()) continue;
    s << "<rect x=\"" << num(lx) << "\" y=\"" << num(ly - 8) << "\" width=\"12\" height=\"9\" fill=\"" << b.fill
      << "\" stroke=\"#999\" stroke-width=\"0.5\"/><text x=\"" << num(lx + 16) << "\" y=\"" << num(ly) << "\" fill=\"#222\">"
      << escape(b.label) << "</text>\n";
    lx += width_of(b.label);
  }
  for (const Series& se : series) {
    if (se.label.empty()) continue;
    s << "<circle cx=\"" << num(lx + 6) << "\" cy=\"" << num(ly - 4) << "\" r=\"2.6\" fill=\"" << se.colour << "\"/><text x=\""
      << num(lx + 16) << "\" y=\"" << num(ly) << "\" fill=\"#222\">" << escape(se.label) << "</text>\n";
    lx += width_of(se.label);
  }
  s << "</svg>\n";
  return s.str();
}

}  // namespace fogcal::cli::svg
