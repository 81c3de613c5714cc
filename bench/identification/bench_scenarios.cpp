// What `autoshaper identify` makes of the realistic scenario library today.
//
//   bench_scenarios [--seeds K] [--first-seed S] [--scenario NAME]... [--autoshaper PATH]
//                   [--keep DIR] [--min-white-noise-um X] [--resolution-nm X] [--per-estimate]
//                   [--min-coverage F]
//       For each scenario (all by default) and K seeds: writes the candump log to a temporary
//       folder, runs `autoshaper identify LOG --node N --counts-per-unit C --json` for each
//       node of the truth (with --interface when the command has it), compares the answer with
//       the scenario's ground truth and prints a markdown table: confident or refused (and the
//       reason), frequency and ζ error, share of z-scores within ±2. --min-white-noise-um raises
//       every axis's white noise (the truth follows): with a few µm the servo's tail sinks under
//       the noise and each scenario's own effect shows. --per-estimate adds one line per
//       matched estimate (f̂, ζ̂, their σ and z-scores against the truth). --resolution-nm
//       sets every encoder's count (the truth's counts per unit follow): rounding out of the way.
//       --min-coverage F exits 1 when a row has less than F of its z-scores within ±2 (ctest).
//   bench_scenarios --benchmark_filter=... (any --benchmark_ flag)
//       Google Benchmark: how fast a scenario's log is generated (scripts/bench runs this).
//
// The identification is run as the separate program a user runs, so the test plant and the
// code it tests share nothing but the log. The binary is taken from --autoshaper, else from
// the build tree beside this program (../../tools/autoshaper), else from the build's path.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/tools/process.hpp"

#include "autoshaper/scenarios/scenario.hpp"

namespace fs = std::filesystem;
namespace sc = autoshaper::scenarios;

namespace {

struct Options {
  int seeds = 3;
  std::uint64_t first_seed = 1;
  std::vector<std::string> scenarios;
  std::string autoshaper;
  std::string keep;
  double min_white_noise_m = 0.0;  // raise every axis's white noise to at least this
  double resolution_m = 0.0;       // > 0: every axis's encoder count (diagnosis: no rounding)
  bool per_estimate = false;       // one line per matched estimate: errors, σ and z-scores
  double min_coverage = 0.0;       // > 0: exit 1 when a row's |z| < 2 share is below it
};

struct Command {
  int exit_code = -1;
  std::string out, err;
};

// The binary run without a shell.
Command run(const std::vector<std::string>& argv) {
  const autoshaper::tools::ProcessRun p = autoshaper::tools::run_process(argv);
  return {p.started ? p.exit_code : -1, p.out, p.err};
}

std::string find_autoshaper(const Options& o) {
  if (!o.autoshaper.empty()) return o.autoshaper;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (const fs::path& p :
         {self.parent_path() / "../../tools/autoshaper", self.parent_path() / "autoshaper"}) {
      if (fs::exists(p, ec)) return fs::weakly_canonical(p, ec).string();
    }
  }
#ifdef AUTOSHAPER_BINARY
  return AUTOSHAPER_BINARY;
#else
  return "autoshaper";
#endif
}

// One estimate compared with the truth mode it is nearest to.
struct Match {
  double estimate_hz = 0.0;
  double band_min_hz = 0.0, band_max_hz = 0.0;  // the truth's band (equal for a fixed mode)
  double frequency_error = 0.0;                 // relative
  double damping_error = 0.0;                   // relative
  double damping_error_abs = 0.0;
  double z_frequency = 0.0, z_damping = 0.0;
  double truth_hz = 0.0, truth_damping = 0.0;
  double damping = 0.0, frequency_std_hz = 0.0, damping_std = 0.0;
  bool reported_band = false;  // the estimate says the mode moves (band_hz in the JSON)
  bool design_covers = false;  // its frequency ± 3σ holds the truth's whole band (and ζ ± 3σ its ζ)
  // A mode that moves with position, reported as a law: this match is the whole band, judged
  // only for the band note; its windows' estimates (at_position) carry the errors and z-scores.
  bool band_only = false;
  bool at_position = false;
  double position = 0.0;  // of a window's estimate (at_position)
};

// The truth's law at a position: linear between its points, held beyond them.
std::pair<double, double> truth_at(const sc::ModeTruth& t, double position_mm) {
  const auto& law = t.position_law;
  if (position_mm <= law.front().position_m * 1e3) return {law.front().frequency_hz, law.front().damping_ratio};
  for (std::size_t i = 1; i < law.size(); ++i) {
    const double x0 = law[i - 1].position_m * 1e3, x1 = law[i].position_m * 1e3;
    if (position_mm <= x1) {
      const double a = x1 > x0 ? (position_mm - x0) / (x1 - x0) : 1.0;
      return {law[i - 1].frequency_hz + a * (law[i].frequency_hz - law[i - 1].frequency_hz),
              law[i - 1].damping_ratio + a * (law[i].damping_ratio - law[i - 1].damping_ratio)};
    }
  }
  return {law.back().frequency_hz, law.back().damping_ratio};
}

struct Run {
  int exit_code = 0;
  bool confident = false;
  std::string reason;          // refusal reason or error message
  std::vector<Match> matches;  // identifiable truth modes found
  std::size_t expected = 0;    // identifiable truth modes
  std::size_t found = 0;       // of them matched by an estimate
  std::size_t spurious = 0;    // estimates matching no closed-loop mode of the truth
  std::size_t weak = 0;        // estimates of a real mode the truth calls not identifiable
};

struct Row {
  std::string scenario, node;
  bool expect_refusal = false;
  std::vector<Run> runs;
};

// "no window holds a confident mode (10 windows: 7 low_confidence, 3 outlier); first: residuals
// are not white (portmanteau ...)" -> "low_confidence, outlier: residuals are not white", so
// that the same cause on different seeds counts once.
std::string short_reason(std::string r) {
  for (char& c : r) {
    if (c == '\n' || c == '|') c = ' ';
  }
  std::string kinds, first;
  if (const auto w = r.find("windows: "); w != std::string::npos) {
    const auto end = r.find(')', w);
    for (char c : r.substr(w + 9, end == std::string::npos ? std::string::npos : end - w - 9)) {
      if (!std::isdigit(static_cast<unsigned char>(c))) kinds += c;
    }
    while (kinds.find("  ") != std::string::npos) kinds.erase(kinds.find("  "), 1);
    while (!kinds.empty() && kinds.front() == ' ') kinds.erase(0, 1);
    while (kinds.find(", ") != std::string::npos && kinds.find(" ,") != std::string::npos)
      kinds.erase(kinds.find(" ,"), 1);
  }
  if (const auto f = r.find("first: "); f != std::string::npos) {
    first = r.substr(f + 7);
    for (const char* stop : {" (", ":", ";"}) {
      if (const auto e = first.find(stop); e != std::string::npos) first.resize(e);
    }
  }
  if (!kinds.empty() || !first.empty()) r = kinds + (first.empty() ? "" : ": " + first);
  // Numbers differ from seed to seed: "3 sample(s) stand off" and "5 sample(s)" are one cause.
  std::string out;
  for (std::size_t i = 0; i < r.size(); ++i) {
    const bool digit = std::isdigit(static_cast<unsigned char>(r[i])) ||
                       (r[i] == '.' && i > 0 && std::isdigit(static_cast<unsigned char>(r[i - 1])));
    if (!digit)
      out += r[i];
    else if (out.empty() || out.back() != '#')
      out += '#';
  }
  r = out;
  if (r.size() > 90) r = r.substr(0, 87) + "...";
  return r;
}

Run judge(const Command& c, const sc::NodeTruth& truth, const std::string& stderr_text) {
  Run r;
  r.exit_code = c.exit_code;
  std::vector<const sc::ModeTruth*> want;
  for (const auto& m : truth.modes) {
    if (m.identifiable) want.push_back(&m);
  }
  r.expected = want.size();
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(c.out);
  } catch (const std::exception&) {
    std::string msg = stderr_text;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    const auto nl = msg.rfind('\n');
    r.reason =
        fmt::format("exit {}: {}", c.exit_code, nl == std::string::npos ? msg : msg.substr(nl + 1));
    return r;
  }
  r.confident = c.exit_code == 0 && !j["modes"].empty();
  if (!r.confident) {
    r.reason = j.value("no_confidence_reason", std::string("exit ") + std::to_string(c.exit_code));
    return r;
  }
  std::vector<bool> used(want.size(), false);
  for (const auto& e : j["modes"]) {
    // An amplitude-dependent mode's frequency_hz is the middle of the band it rings over; the
    // truth's is the small-amplitude (linear) one, which the estimate's backbone is.
    const bool chirped = e.value("amplitude_dependent", false);
    const double f = chirped ? e.value("small_amplitude_frequency_hz", 0.0) : e.value("frequency_hz", 0.0);
    const double fs_ = chirped ? e.value("small_amplitude_frequency_std_hz", 0.0) : e.value("frequency_std_hz", 0.0);
    const double z = e.value("damping_ratio", 0.0), zs = e.value("damping_ratio_std", 0.0);
    std::size_t best = want.size();
    double best_d = 0.2;  // within 20 % in frequency, or it is spurious
    for (std::size_t i = 0; i < want.size(); ++i) {
      const double mid = 0.5 * (want[i]->frequency_min_hz + want[i]->frequency_max_hz);
      const double d = std::abs(std::log(f / mid));
      if (!used[i] && d < best_d) best_d = d, best = i;
    }
    if (best == want.size()) {
      // A mode the truth has but calls too weak or too damped is not spurious.
      const bool real =
          std::any_of(truth.modes.begin(), truth.modes.end(), [&](const sc::ModeTruth& t) {
            return !t.identifiable && std::abs(std::log(f / t.frequency_hz)) < 0.05;
          });
      ++(real ? r.weak : r.spurious);
      continue;
    }
    used[best] = true;
    ++r.found;
    const sc::ModeTruth& t = *want[best];
    // A mode that moves with position is judged against the middle of its band.
    const double ft = 0.5 * (t.frequency_min_hz + t.frequency_max_hz);
    Match m;
    m.estimate_hz = f;
    m.band_min_hz = t.frequency_min_hz;
    m.band_max_hz = t.frequency_max_hz;
    m.frequency_error = (f - ft) / ft;
    m.damping_error = (z - t.damping_ratio) / t.damping_ratio;
    m.damping_error_abs = z - t.damping_ratio;
    m.z_frequency = fs_ > 0.0 ? (f - ft) / fs_ : INFINITY;
    m.z_damping = zs > 0.0 ? (z - t.damping_ratio) / zs : INFINITY;
    m.truth_hz = ft;
    m.truth_damping = t.damping_ratio;
    m.damping = z;
    m.frequency_std_hz = fs_;
    m.damping_std = zs;
    m.reported_band = e.contains("band_hz");
    const double fd = e.value("frequency_hz", 0.0), fds = e.value("frequency_std_hz", 0.0);  // designed for
    m.design_covers = fd - 3 * fds <= t.frequency_min_hz && fd + 3 * fds >= t.frequency_max_hz;
    for (const auto& p : t.position_law)  // ζ too, where it moves with the position
      m.design_covers = m.design_covers && z - 3 * zs <= p.damping_ratio && z + 3 * zs >= p.damping_ratio;
    // A law over positions: each window's estimate against the truth where it was taken.
    if (t.position_law.size() >= 2 && e.value("position_dependent", false) &&
        j.contains("window_estimates")) {
      m.band_only = true;
      for (const auto& w : j["window_estimates"]) {
        const double x = w.value("rest_position", 0.0);
        const auto [fx, zx] = truth_at(t, x);
        for (const auto& we : w["modes"]) {
          const double wf = we.value("frequency_hz", 0.0), wfs = we.value("frequency_std_hz", 0.0);
          const double wz = we.value("damping_ratio", 0.0), wzs = we.value("damping_ratio_std", 0.0);
          if (std::abs(std::log(wf / fx)) > 0.05) continue;  // another mode of that window
          Match p = m;
          p.band_only = false;
          p.at_position = true;
          p.position = x;
          p.estimate_hz = wf;
          p.truth_hz = fx;
          p.truth_damping = zx;
          p.damping = wz;
          p.frequency_std_hz = wfs;
          p.damping_std = wzs;
          p.frequency_error = (wf - fx) / fx;
          p.damping_error = (wz - zx) / zx;
          p.damping_error_abs = wz - zx;
          p.z_frequency = wfs > 0.0 ? (wf - fx) / wfs : INFINITY;
          p.z_damping = wzs > 0.0 ? (wz - zx) / wzs : INFINITY;
          r.matches.push_back(p);
        }
      }
    }
    r.matches.push_back(m);
  }
  return r;
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

// Prints the table; returns the lowest share of z-scores within ±2 over the rows that have any
// (1 when none has).
double print_table(const std::vector<Row>& rows, const Options& o, const std::string& binary) {
  double lowest_coverage = 1.0;
  std::printf("\n## Identification on the scenario library (%d seed%s from %llu; %s%s)\n\n",
              o.seeds, o.seeds == 1 ? "" : "s", static_cast<unsigned long long>(o.first_seed),
              binary.c_str(),
              o.min_white_noise_m > 0.0
                  ? fmt::format("; white noise raised to at least {:g} µm on every axis",
                                o.min_white_noise_m * 1e6)
                        .c_str()
                  : "");
  std::printf(
      "| scenario | node | confident | refusal / error (most frequent) | modes found | freq err %% "
      "(median / max) | ζ err %% (median / max) | \\|z\\|<2 | verdict |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& row : rows) {
    int confident = 0;
    std::map<std::string, int> reasons;
    std::vector<double> fe, ze;
    int z_in = 0, z_all = 0, z_far = 0;
    std::size_t found = 0, expected = 0, spurious = 0, weak = 0;
    bool accuracy_ok = true;
    std::string band_note;
    int moving = 0, banded = 0, covered = 0;  // estimates of a moving mode; with a band; covering it
    double band_lo = 0.0, band_hi = 0.0;
    for (const Run& r : row.runs) {
      if (r.confident) {
        ++confident;
        found += r.found;
        expected += r.expected;
        spurious += r.spurious;
        weak += r.weak;
      } else {
        ++reasons[short_reason(r.reason)];
      }
      for (const Match& m : r.matches) {
        if (m.band_max_hz > 1.0001 * m.band_min_hz && !m.at_position) {
          ++moving;
          if (m.reported_band) ++banded;
          if (m.reported_band && m.design_covers) ++covered;
          band_lo = m.band_min_hz;
          band_hi = m.band_max_hz;
        }
        if (m.band_only) continue;  // judged by its windows' estimates
        fe.push_back(100 * std::abs(m.frequency_error));
        ze.push_back(100 * std::abs(m.damping_error));
        for (double z : {m.z_frequency, m.z_damping}) {
          ++z_all;
          if (std::abs(z) < 2) ++z_in;
          if (std::abs(z) > 4) ++z_far;
        }
        if (std::abs(m.frequency_error) > 0.01 ||
            (std::abs(m.damping_error) > 0.2 && std::abs(m.damping_error_abs) > 0.005)) {
          accuracy_ok = false;
        }
      }
    }
    if (moving > 0)
      band_note = banded == moving
                      ? fmt::format("band reported; ±3σ covers the truth's {:.2f}-{:.2f} Hz and its ζ "
                                    "in {} of {}",
                                    band_lo, band_hi, covered, moving)
                      : fmt::format("{} of {} estimates of a mode that moves over {:.2f}-{:.2f} Hz "
                                    "without a band",
                                    moving - banded, moving, band_lo, band_hi);
    std::string reason = "-";
    if (!reasons.empty()) {
      const auto top = std::max_element(reasons.begin(), reasons.end(),
                                        [](auto& a, auto& b) { return a.second < b.second; });
      reason = fmt::format("{}× {}", top->second, top->first);
      if (reasons.size() > 1) reason += fmt::format(" (+{} other)", reasons.size() - 1);
    }
    const int n = static_cast<int>(row.runs.size());
    std::string verdict;
    if (row.expect_refusal) {
      verdict = confident == 0 ? "ok (refused)"
                               : fmt::format("**WRONG**: confident on {} of {} logs without a mode",
                                             confident, n);
    } else {
      std::vector<std::string> bad;
      if (confident < n) bad.push_back(fmt::format("refused {}/{}", n - confident, n));
      if (found < expected)
        bad.push_back(
            fmt::format("missed {} mode{}", expected - found, expected - found == 1 ? "" : "s"));
      if (spurious > 0) bad.push_back(fmt::format("{} spurious", spurious));
      if (weak > 0)
        bad.push_back(fmt::format("(+{} estimate{} of a mode the truth calls too weak or damped)",
                                  weak, weak == 1 ? "" : "s"));
      if (!accuracy_ok) bad.push_back("error > 1 % / 20 %");
      if (z_far > 0) bad.push_back(fmt::format("**{} of {} z-scores beyond 4**", z_far, z_all));
      if (!band_note.empty()) bad.push_back(band_note);
      const bool only_weak = bad.size() == 1 && weak > 0;
      if (bad.empty()) verdict = "ok";
      if (only_weak) verdict = "ok ";
      for (std::size_t i = 0; i < bad.size(); ++i) verdict += (i ? ", " : "") + bad[i];
    }
    auto pair = [](const std::vector<double>& v) {
      return v.empty()
                 ? std::string("-")
                 : fmt::format("{:.2f} / {:.2f}", median(v), *std::max_element(v.begin(), v.end()));
    };
    std::printf("| %s | %s | %d/%d | %s | %s | %s | %s | %s | %s |\n", row.scenario.c_str(),
                row.node.c_str(), confident, n, reason.c_str(),
                confident ? fmt::format("{}/{}", found, expected).c_str() : "-", pair(fe).c_str(),
                pair(ze).c_str(),
                z_all ? fmt::format("{:.0f} %", 100.0 * z_in / z_all).c_str() : "-",
                verdict.c_str());
    if (z_all > 0) lowest_coverage = std::min(lowest_coverage, static_cast<double>(z_in) / z_all);
  }
  std::printf(
      "\nfreq/ζ errors are |estimate − truth| / truth over the estimates matched to an "
      "identifiable "
      "truth mode (within 20 %% in frequency; a mode that moves with position is compared with the "
      "middle of its band; when it is reported as a law over positions, each window's estimate "
      "is compared with the truth at the window's rest position instead); |z|<2 counts both the "
      "frequency and the ζ z-score of each matched estimate.\n");
  return lowest_coverage;
}

// One line per matched estimate: which component (frequency or ζ) is off, by how many σ and
// with which sign, and the σ themselves; then per row the median σ_f/f and σ_ζ/ζ.
void print_estimates(const std::vector<Row>& rows, const Options& o) {
  std::printf("\n## Per estimate\n\n");
  std::printf(
      "| scenario | node | seed | f̂ Hz | f truth Hz | σ_f/f | z_f | ζ̂ | ζ truth | σ_ζ/ζ | z_ζ |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& row : rows) {
    std::vector<double> sf, sz;
    for (std::size_t k = 0; k < row.runs.size(); ++k) {
      for (const Match& m : row.runs[k].matches) {
        if (m.band_only) continue;  // its windows' estimates are listed
        const std::string seed =
            m.at_position ? fmt::format("{} at {:g}", o.first_seed + k, m.position)
                          : fmt::format("{}", o.first_seed + k);
        std::printf("| %s | %s | %s | %.5f | %.5f | %.2e | %+.2f | %.5f | %.5f | %.2e | %+.2f |\n",
                    row.scenario.c_str(), row.node.c_str(), seed.c_str(), m.estimate_hz, m.truth_hz,
                    m.frequency_std_hz / m.estimate_hz, m.z_frequency, m.damping, m.truth_damping,
                    m.damping_std / m.damping, m.z_damping);
        sf.push_back(m.frequency_std_hz / m.estimate_hz);
        sz.push_back(m.damping_std / m.damping);
      }
    }
    if (!sf.empty())
      std::printf("| %s | %s | median | | | %.2e | | | | %.2e | |\n", row.scenario.c_str(),
                  row.node.c_str(), median(sf), median(sz));
  }
}

int run_table(const Options& o) {
  const std::string binary = find_autoshaper(o);
  const Command help = run({binary, "identify", "--help"});
  if (help.exit_code != 0) {
    std::fprintf(
        stderr,
        "bench_scenarios: cannot run '%s identify --help' (exit %d); give --autoshaper PATH\n",
        binary.c_str(), help.exit_code);
    return 2;
  }
  const bool has_interface = help.out.find("--interface") != std::string::npos;
  std::error_code ec;
  fs::path dir = o.keep.empty()
                     ? fs::temp_directory_path() / fmt::format("bench_scenarios.{}", getpid())
                     : fs::path(o.keep);
  fs::create_directories(dir, ec);
  if (ec) {
    std::fprintf(stderr, "bench_scenarios: cannot create %s: %s\n", dir.c_str(),
                 ec.message().c_str());
    return 1;
  }
  std::vector<std::string> names = o.scenarios;
  if (names.empty()) {
    for (const auto& s : sc::scenario_list()) names.emplace_back(s.name);
  }
  std::vector<Row> rows;
  for (const std::string& name : names) {
    std::map<std::string, std::size_t> row_of;  // "iface node" -> row
    for (int k = 0; k < o.seeds; ++k) {
      const std::uint64_t seed = o.first_seed + static_cast<std::uint64_t>(k);
      std::optional<sc::Scenario> s = sc::make_scenario(name, seed);
      if (!s) {
        std::fprintf(stderr, "bench_scenarios: unknown scenario '%s'\n", name.c_str());
        return 2;
      }
      for (sc::AxisScenario& a : s->axes) {
        a.measurement.white_noise_m = std::max(a.measurement.white_noise_m, o.min_white_noise_m);
        if (o.resolution_m > 0.0) a.measurement.resolution_m = o.resolution_m;
      }
      const sc::ScenarioTruth truth = sc::compute_truth(*s);
      const fs::path log = dir / fmt::format("{}-{}.log", name, seed);
      {
        std::ofstream out(log, std::ios::binary);
        sc::write_candump(*s, out);
        std::ofstream(dir / fmt::format("{}-{}.truth.json", name, seed))
            << sc::to_json(truth).dump(2) << '\n';
      }
      std::map<int, bool> node_done;
      for (const sc::NodeTruth& n : truth.nodes) {
        // Without --interface the command mixes the buses; a node is run once then.
        if (!has_interface && node_done[n.node]) continue;
        node_done[n.node] = true;
        const fs::path err = dir / "stderr.txt";
        std::vector<std::string> cmd{binary, "identify", log.string(), "--node",
                                     std::to_string(n.node), "--counts-per-unit",
                                     fmt::format("{}", n.counts_per_unit), "--json"};
        if (has_interface) {
          cmd.push_back("--interface");
          cmd.push_back(n.interface);
        }
        const Command c = run(cmd);
        std::ofstream(err) << c.err;
        std::ifstream ein(err);
        std::stringstream etext;
        etext << ein.rdbuf();
        std::set<std::string> interfaces;
        for (const sc::NodeTruth& m : truth.nodes) interfaces.insert(m.interface);
        const std::string key =
            interfaces.size() == 1 ? std::to_string(n.node)
            : has_interface        ? fmt::format("{} {}", n.interface, n.node)
                            : fmt::format("{} (no --interface: {} compared)", n.node, n.interface);
        auto it = row_of.find(key);
        if (it == row_of.end()) {
          it = row_of.emplace(key, rows.size()).first;
          rows.push_back({name, key, s->expect_refusal, {}});
        }
        rows[it->second].runs.push_back(judge(c, n, etext.str()));
      }
      if (o.keep.empty()) fs::remove(log, ec);
    }
    std::fprintf(stderr, "bench_scenarios: %s done\n", name.c_str());
  }
  if (o.keep.empty()) fs::remove_all(dir, ec);
  const double coverage = print_table(rows, o, binary);
  if (o.per_estimate) print_estimates(rows, o);
  if (o.min_coverage > 0.0 && coverage < o.min_coverage) {
    std::fprintf(stderr, "bench_scenarios: a row has only %.0f %% of its z-scores within ±2 (--min-coverage %.0f %%)\n",
                 100.0 * coverage, 100.0 * o.min_coverage);
    return 1;
  }
  return 0;
}

// Google Benchmark mode: log generation speed.
void BM_GenerateLog(benchmark::State& state, const char* name) {
  const sc::Scenario s = *sc::make_scenario(name, 1);
  std::uint64_t lines = 0;
  for (auto _ : state) {
    std::ostringstream out;
    lines += sc::write_candump(s, out).lines_written;
    benchmark::DoNotOptimize(out);
  }
  state.counters["lines/s"] =
      benchmark::Counter(static_cast<double>(lines), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_GenerateLog, clean_baseline, "clean-baseline")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_GenerateLog, everything_together, "everything-together")
    ->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--benchmark_", 12) == 0) {
      benchmark::Initialize(&argc, argv);
      benchmark::RunSpecifiedBenchmarks();
      benchmark::Shutdown();
      return 0;
    }
  }
  Options o;
  auto value = [&](int& i, const char* flag) -> std::string {
    if (i + 1 >= argc) {
      std::fprintf(stderr, "bench_scenarios: %s needs a value\n", flag);
      std::exit(2);
    }
    return argv[++i];
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    try {
      if (a == "--seeds")
        o.seeds = std::stoi(value(i, "--seeds"));
      else if (a == "--first-seed")
        o.first_seed = std::stoull(value(i, "--first-seed"));
      else if (a == "--scenario")
        o.scenarios.push_back(value(i, "--scenario"));
      else if (a == "--autoshaper")
        o.autoshaper = value(i, "--autoshaper");
      else if (a == "--keep")
        o.keep = value(i, "--keep");
      else if (a == "--min-white-noise-um")
        o.min_white_noise_m = 1e-6 * std::stod(value(i, "--min-white-noise-um"));
      else if (a == "--resolution-nm")
        o.resolution_m = 1e-9 * std::stod(value(i, "--resolution-nm"));
      else if (a == "--min-coverage")
        o.min_coverage = std::stod(value(i, "--min-coverage"));
      else if (a == "--per-estimate")
        o.per_estimate = true;
      else if (a == "--list") {
        for (const auto& s : sc::scenario_list())
          std::printf("%s  %s\n", std::string(s.name).c_str(), std::string(s.description).c_str());
        return 0;
      } else if (a == "--help" || a == "-h") {
        std::puts(
            "bench_scenarios [--seeds K] [--first-seed S] [--scenario NAME]... [--autoshaper PATH] "
            "[--keep DIR]\n"
            "                [--min-white-noise-um X] [--resolution-nm X] [--per-estimate] [--min-coverage F] | --list");
        return 0;
      } else {
        std::fprintf(stderr, "bench_scenarios: unknown flag '%s' (see --help)\n", a.c_str());
        return 2;
      }
    } catch (const std::logic_error&) {
      std::fprintf(stderr, "bench_scenarios: bad value for %s\n", a.c_str());
      return 2;
    }
  }
  if (o.seeds < 1 || !(o.min_white_noise_m >= 0.0)) {
    std::fprintf(stderr, "bench_scenarios: --seeds must be >= 1 and --min-white-noise-um >= 0\n");
    return 2;
  }
  return run_table(o);
}
