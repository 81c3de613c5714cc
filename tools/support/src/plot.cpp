#include "autoshaper/tools/plot.hpp"

#include "autoshaper/tools/process.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace autoshaper::tools {
namespace {

// A gnuplot single-quoted string: gnuplot runs backquotes and expands backslashes only in
// double-quoted ones; a quote is doubled, and control characters (a newline would end the
// command) become spaces.
std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += '\'';
    out += (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) ? ' ' : c;
  }
  return out + "'";
}

// A "with" clause ("lines", "points pt 7 ps 0.6", ...): letters, digits, '.', '-' and spaces
// only, so no string, backquote or second command can be in it.
std::string quoted_style(const std::string& style) {
  std::string out;
  for (char c : style) {
    if ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '-' || c == ' ') out += c;
  }
  return out.empty() ? "lines" : out;
}

// The output written beside its final name and renamed onto it once gnuplot succeeded: a
// failed plot leaves no half file, and an existing symlink at the name is replaced, not
// followed.
class PendingFile {
 public:
  explicit PendingFile(const std::filesystem::path& final_path) : final_(final_path) {
    std::string tmpl = final_path.string() + ".XXXXXX";
    fd_ = mkostemp(tmpl.data(), O_CLOEXEC);  // O_CREAT | O_EXCL, mode 0600
    if (fd_ < 0) {
      throw std::runtime_error(
          fmt::format("plot: cannot create '{}': {}", tmpl, std::strerror(errno)));
    }
    path_ = tmpl;
  }
  ~PendingFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!committed_) ::unlink(path_.c_str());
  }
  PendingFile(const PendingFile&) = delete;
  PendingFile& operator=(const PendingFile&) = delete;
  int fd() const { return fd_; }
  void commit() {
    const mode_t mask = ::umask(0);
    ::umask(mask);
    ::fchmod(fd_, 0666 & ~mask);
    if (::close(fd_) != 0 || ::rename(path_.c_str(), final_.c_str()) != 0) {
      fd_ = -1;
      throw std::runtime_error(
          fmt::format("plot: cannot write '{}': {}", final_.string(), std::strerror(errno)));
    }
    fd_ = -1;
    committed_ = true;
  }

 private:
  std::filesystem::path final_;
  std::string path_;
  int fd_ = -1;
  bool committed_ = false;
};

}  // namespace

bool is_plot_path(const std::filesystem::path& output) {
  return output.extension() == ".png" || output.extension() == ".svg";
}

std::string gnuplot_script(const Figure& figure, const std::string& ext) {
  std::string terminal;
  const int height = figure.height_px_per_panel * static_cast<int>(std::max<std::size_t>(1, figure.panels.size()));
  if (ext == ".png") {
    terminal = fmt::format("pngcairo size {},{} font \"sans,11\" noenhanced", figure.width_px, height);
  } else if (ext == ".svg") {
    terminal = fmt::format("svg size {},{} font \"sans,11\" noenhanced background \"white\"",
                           figure.width_px, height);
  } else {
    throw std::runtime_error(fmt::format("a plot file must end in .png or .svg, not '{}'", ext));
  }
  // The script goes to gnuplot's standard input and the image comes back on its standard
  // output ("set output" without a name): no file name and no data path is ever written into
  // gnuplot code, and no shell runs.
  std::ostringstream script;
  script << "set terminal " << terminal << "\n";
  script << "set output\n";
  script << "set grid lc rgb '#dddddd'\nset key outside right top box opaque\n";
  script << "set border lc rgb '#444444'\nset tics nomirror\n";
  // Fixed margins so that stacked panels share their x axis position.
  script << "set lmargin 12\nset rmargin 26\n";
  // The data as inline data blocks ($d0, $d1, ...), all defined before the first plot.
  int data_index = 0;
  for (const Panel& panel : figure.panels) {
    for (const Series& s : panel.series) {
      script << fmt::format("$d{} << EOD\n", data_index++);
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        script << fmt::format("{:.10g} {:.10g}\n", s.x[i], s.y[i]);
      }
      script << "EOD\n";
    }
  }
  if (figure.panels.size() > 1 || !figure.title.empty()) {
    script << fmt::format("set multiplot layout {},1 title {} font \"sans,13\"\n",
                          std::max<std::size_t>(1, figure.panels.size()), quoted(figure.title));
  }
  data_index = 0;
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
      std::string style = fmt::format("with {} lw {}", quoted_style(s.style), s.width);
      if (!s.color.empty()) style += fmt::format(" lc rgb {}", quoted(s.color));
      if (s.dashed) style += " dt 2";
      plots.push_back(fmt::format("$d{} using 1:2 {} title {}", data_index++, style, quoted(s.title)));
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
  script << "unset output\n";
  return script.str();
}

void render(const Figure& figure, const std::filesystem::path& output) {
  if (!is_plot_path(output)) {
    throw std::runtime_error(
        fmt::format("plot file '{}' must end in .png or .svg", output.string()));
  }
  const std::string script = gnuplot_script(figure, output.extension().string());
  PendingFile image(output);
  const ProcessRun run = run_process({"gnuplot"}, script, image.fd());
  if (!run.started) {
    throw std::runtime_error("plot: gnuplot is not installed (Debian: apt-get install gnuplot-nox)");
  }
  if (run.exit_code != 0) {
    throw std::runtime_error(
        fmt::format("plot: gnuplot failed writing '{}': {}", output.string(), run.err));
  }
  image.commit();
}

}  // namespace autoshaper::tools
