// libFuzzer target: the plot writer's gnuplot script for figures of any text and numbers:
// titles, labels, styles and colours of arbitrary bytes (quotes, backquotes, newlines,
// backslashes, NUL), data and ranges of any bit pattern. No text of the figure may become
// gnuplot code: every line outside the inline data blocks closes each single-quoted string it
// opens, has no backquote and no double-quoted string but the script's own fixed ones, and no
// control character; every data block holds exactly the series' points as two numbers a line,
// so no value can end a block early.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/tools/plot.hpp"
#include "fuzz_input.hpp"

namespace {

using autoshaper::fuzz::FuzzInput;
namespace tools = autoshaper::tools;

std::string text(FuzzInput& in) {
  std::string s;
  const std::size_t n = in.u8() % 48;
  for (std::size_t i = 0; i < n; ++i) s.push_back(static_cast<char>(in.u8()));
  return s;
}

double number(FuzzInput& in) {
  const std::uint8_t how = in.u8();
  if (how < 128) return static_cast<double>(static_cast<std::int16_t>(in.u16())) / 64.0;
  return in.f64();
}

std::optional<double> maybe(FuzzInput& in) {
  if (!in.flag()) return std::nullopt;
  return number(in);
}

bool is_number_text(std::string_view t) {
  if (t.empty()) return false;
  for (const char c : t) {
    if (!((c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'e' || c == 'n' ||
          c == 'a' || c == 'i' || c == 'f'))
      return false;
  }
  return true;
}

// A line of gnuplot code: single-quoted strings closed on the line ('' is a quote inside),
// outside them no backquote, no control character, and double quotes only around the fixed
// font and colour names the writer itself puts there.
void check_code_line(std::string_view line) {
  bool in_single = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    FUZZ_CHECK(static_cast<unsigned char>(c) >= 0x20 && c != 0x7f);
    if (in_single) {
      if (c == '\'') {
        if (i + 1 < line.size() && line[i + 1] == '\'') {
          ++i;
        } else {
          in_single = false;
        }
      }
      continue;
    }
    FUZZ_CHECK(c != '`');
    if (c == '\'') {
      in_single = true;
    } else if (c == '"') {
      const std::size_t end = line.find('"', i + 1);
      FUZZ_CHECK(end != std::string_view::npos);
      const std::string_view inside = line.substr(i + 1, end - i - 1);
      FUZZ_CHECK(inside == "sans,11" || inside == "sans,13" || inside == "white");
      i = end;
    }
  }
  FUZZ_CHECK(!in_single);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  tools::Figure fig;
  fig.title = text(in);
  std::vector<std::size_t> points;  // per series, in order
  const std::size_t panels = in.u8() % 4;
  for (std::size_t p = 0; p < panels; ++p) {
    tools::Panel panel;
    panel.title = text(in);
    panel.x_label = text(in);
    panel.y_label = text(in);
    panel.y_min = maybe(in);
    panel.y_max = maybe(in);
    panel.x_min = maybe(in);
    panel.x_max = maybe(in);
    panel.log_y = in.flag();
    for (std::size_t k = in.u8() % 3; k > 0; --k) panel.horizontal_lines.push_back(number(in));
    for (std::size_t k = in.u8() % 3; k > 0; --k) panel.vertical_lines.push_back(number(in));
    const std::size_t series = in.u8() % 4;
    for (std::size_t s = 0; s < series; ++s) {
      tools::Series sr;
      sr.title = text(in);
      sr.style = text(in);
      sr.color = text(in);
      sr.width = number(in);
      sr.dashed = in.flag();
      const std::size_t nx = in.u8() % 24;
      const std::size_t ny = in.flag() ? nx : in.u8() % 24;
      for (std::size_t i = 0; i < nx; ++i) sr.x.push_back(number(in));
      for (std::size_t i = 0; i < ny; ++i) sr.y.push_back(number(in));
      points.push_back(std::min(nx, ny));
      panel.series.push_back(std::move(sr));
    }
    fig.panels.push_back(std::move(panel));
  }
  const std::string ext = in.flag() ? ".png" : (in.flag() ? ".svg" : text(in));
  std::string script;
  try {
    script = tools::gnuplot_script(fig, ext);
  } catch (const std::runtime_error& e) {
    FUZZ_CHECK(ext != ".png" && ext != ".svg");
    FUZZ_CHECK(std::string_view(e.what()).find("must end in .png or .svg") != std::string_view::npos);
    return 0;
  }
  FUZZ_CHECK(ext == ".png" || ext == ".svg");
  FUZZ_CHECK(!script.empty() && script.back() == '\n');
  std::size_t block = 0;
  std::size_t in_block = 0;
  bool in_data = false;
  std::size_t start = 0;
  while (start < script.size()) {
    const std::size_t end = script.find('\n', start);
    const std::string_view line(script.data() + start, end - start);
    start = end + 1;
    if (in_data) {
      if (line == "EOD") {
        FUZZ_CHECK(in_block == points[block]);
        in_data = false;
        ++block;
        continue;
      }
      const std::size_t space = line.find(' ');
      FUZZ_CHECK(space != std::string_view::npos);
      FUZZ_CHECK(is_number_text(line.substr(0, space)) && is_number_text(line.substr(space + 1)));
      ++in_block;
      continue;
    }
    if (line.starts_with('$') && line.ends_with(" << EOD")) {
      FUZZ_CHECK(block < points.size());
      FUZZ_CHECK(line == "$d" + std::to_string(block) + " << EOD");
      in_data = true;
      in_block = 0;
      continue;
    }
    check_code_line(line);
  }
  FUZZ_CHECK(!in_data);
  FUZZ_CHECK(block == points.size());
  return 0;
}
