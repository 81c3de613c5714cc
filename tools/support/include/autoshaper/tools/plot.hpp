// Plots as PNG or SVG files, drawn by gnuplot from a generated script. Figures are plain
// data (panels of series); `render` feeds gnuplot the script (data inline) on its standard
// input without a shell and takes the image from its standard output, so no title or file
// name is ever gnuplot or shell code.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace autoshaper::tools {

struct Series {
  std::string title;
  std::vector<double> x;
  std::vector<double> y;
  std::string style = "lines";  // gnuplot "with" clause: lines, points, linespoints, impulses
  std::string color;            // gnuplot colour name or #rrggbb; empty: automatic
  double width = 2.0;
  bool dashed = false;
};

struct Panel {
  std::string title;
  std::string x_label;
  std::string y_label;
  std::vector<Series> series;
  std::optional<double> y_min, y_max;
  std::optional<double> x_min, x_max;
  std::vector<double> horizontal_lines;  // e.g. a tolerance, drawn dashed grey
  std::vector<double> vertical_lines;    // e.g. ω/ω_m = 1
  bool log_y = false;
};

struct Figure {
  std::string title;
  std::vector<Panel> panels;  // stacked vertically
  int width_px = 1100;
  int height_px_per_panel = 420;
};

// True when `output` names a file render can write (.png or .svg).
bool is_plot_path(const std::filesystem::path& output);

// The gnuplot script render() runs for an output of this extension (".png" or ".svg"; else
// std::runtime_error): the data inline, every title, label and colour in a single-quoted
// string (control characters dropped, quotes doubled), so no text of the figure is code.
std::string gnuplot_script(const Figure& figure, const std::string& extension);

// Throws std::runtime_error with a message that says what went wrong (no gnuplot, an
// extension that is neither .png nor .svg, gnuplot's own error output).
void render(const Figure& figure, const std::filesystem::path& output);

}  // namespace autoshaper::tools
