#pragma once
// A small SVG chart for the certificate (fogcal report): linear or logarithmic axes with ticks and
// a grid, horizontal bands (tolerances), points with error bars, lines, and a legend. Inline in
// the HTML, no script, no network: what a printer and a headless browser render alike.

#include <string>
#include <vector>

namespace fogcal::cli::svg {

struct Band {
  double low = 0.0, high = 0.0;   // y range
  std::string fill;               // e.g. "#e8f4e8"
  std::string label;              // in the legend
};

struct Series {
  std::string label;
  std::string colour = "#1f4e79";
  std::vector<double> x, y;
  std::vector<double> error;      // ± on y (empty: none)
  bool line = false;              // join the points
  bool markers = true;
  std::string marker = "circle";  // circle, square, diamond
};

struct Chart {
  std::string title, x_label, y_label;
  double width = 680, height = 300;   // px (the HTML scales it to the column)
  bool log_x = false, log_y = false;
  std::vector<Band> bands;
  std::vector<Series> series;
  std::vector<double> x_ticks;        // empty: chosen from the data
  std::vector<double> y_guides;       // y values drawn as a dashed line (e.g. ±4σ)
  /// The y range from the data (and the guides) alone: bands wider than the data are clipped to
  /// it (a plot whose every point lies well within a band shows the band filling it).
  bool fit_data = false;
  /// The SVG element.
  std::string render() const;
};

/// Escapes text for HTML and SVG.
std::string escape(const std::string& text);

}  // namespace fogcal::cli::svg
