#include "autoshaper/tools/plot.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

namespace autoshaper::tools {
namespace {

std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

// A private temporary folder, removed on scope exit.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "autoshaper-plot-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("plot: cannot create a temporary folder");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace

bool is_plot_path(const std::filesystem::path& output) {
  return output.extension() == ".png" || output.extension() == ".svg";
}

void render(const Figure& figure, const std::filesystem::path& output) {
  const std::string ext = output.extension().string();
  std::string terminal;
  const int height = figure.height_px_per_panel * static_cast<int>(std::max<std::size_t>(1, figure.panels.size()));
  if (ext == ".png") {
    terminal = fmt::format("pngcairo size {},{} font \"sans,11\" noenhanced", figure.width_px, height);
  } else if (ext == ".svg") {
    terminal = fmt::format("svg size {},{} font \"sans,11\" noenhanced background \"white\"",
                           figure.width_px, height);
  } else {
    throw std::runtime_error(
        fmt::format("plot file '{}' must end in .png or .svg", output.string()));
  }
  TempDir dir;
  const std::filesystem::path script_path = dir.path() / "plot.gp";
  std::ofstream script(script_path);
  script << "set terminal " << terminal << "\n";
  script << "set output " << quoted(std::filesystem::absolute(output).string()) << "\n";
  script << "set grid lc rgb '#dddddd'\nset key outside right top box opaque\n";
  script << "set border lc rgb '#444444'\nset tics nomirror\n";
  // Fixed margins so that stacked panels share their x axis position.
  script << "set lmargin 12\nset rmargin 26\n";
  if (figure.panels.size() > 1 || !figure.title.empty()) {
    script << fmt::format("set multiplot layout {},1 title {} font \"sans,13\"\n",
                          std::max<std::size_t>(1, figure.panels.size()), quoted(figure.title));
  }
  int data_index = 0;
  for (const Panel& panel : figure.panels) {
    script << "unset arrow\nunset logscale y\n";
    script << "set title " << quoted(panel.title) << "\n";
    script << "set xlabel " << quoted(panel.x_label) << "\nset ylabel " << quoted(panel.y_label) << "\n";
    script << "set yrange [" << (panel.y_min ? fmt::format("{}", *panel.y_min) : "*") << ":"
           << (panel.y_max ? fmt::format("{}", *panel.y_max) : "*") << "]\n";
    script << "set xrange [" << (panel.x_min ? fmt::format("{}", *panel.x_min) : "*") << ":"
           << (panel.x_max ? fmt::format("{}", *panel.x_max) : "*") << "]\n";
    if (panel.log_y) script << "set logscale y\n";
    for (double y : panel.horizontal_lines) {
      script << fmt::format(
          "set arrow from graph 0, first {0} to graph 1, first {0} nohead dt 2 lc rgb '#888888'\n", y);
    }
    for (double x : panel.vertical_lines) {
      script << fmt::format(
          "set arrow from first {0}, graph 0 to first {0}, graph 1 nohead dt 2 lc rgb '#888888'\n", x);
    }
    std::vector<std::string> plots;
    for (const Series& s : panel.series) {
      const std::filesystem::path data = dir.path() / fmt::format("d{}.dat", data_index++);
      std::ofstream out(data);
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        out << fmt::format("{:.10g} {:.10g}\n", s.x[i], s.y[i]);
      }
      std::string style = fmt::format("with {} lw {}", s.style, s.width);
      if (!s.color.empty()) style += fmt::format(" lc rgb {}", quoted(s.color));
      if (s.dashed) style += " dt 2";
      plots.push_back(fmt::format("{} using 1:2 {} title {}", quoted(data.string()), style,
                                  quoted(s.title)));
    }
    if (plots.empty()) {
      // An empty frame (gnuplot refuses to autoscale a plot with no points).
      script << "set xrange [0:1]\nset yrange [0:1]\nplot NaN notitle\n";
      continue;
    }
    script << "plot ";
    for (std::size_t i = 0; i < plots.size(); ++i) script << (i ? ", \\\n     " : "") << plots[i];
    script << "\n";
  }
  if (figure.panels.size() > 1 || !figure.title.empty()) script << "unset multiplot\n";
  script.close();

  const std::filesystem::path log = dir.path() / "gnuplot.log";
  const std::string command =
      fmt::format("gnuplot {} > {} 2>&1", quoted(script_path.string()), quoted(log.string()));
  const int status = std::system(command.c_str());
  if (status != 0) {
    std::ifstream in(log);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127) {
      throw std::runtime_error("plot: gnuplot is not installed (Debian: apt-get install gnuplot-nox)");
    }
    throw std::runtime_error(fmt::format("plot: gnuplot failed writing '{}': {}", output.string(), text));
  }
}

}  // namespace autoshaper::tools
