// autoshaper identify: the flexible modes of a machine, with their uncertainty, from a
// recording of its moves (a candump log of the bus or a CSV file), and the shaper to use.
//
// The file is streamed: frames are decoded one at a time into the identification's
// StreamingIdentifier, which keeps only the current window, so a log of any size is read in
// bounded memory. On a terminal a progress line shows how far it got.
#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <optional>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/sample_clock.hpp"
#include "autoshaper/identification/csv_reader.hpp"
#include "autoshaper/identification/identify.hpp"
#include "autoshaper/shaping/robust_design.hpp"
#include "autoshaper/tools/plot.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

namespace id = identification;

struct IdentifyOptions {
  std::string file;
  std::string format;  // candump | csv; empty: by extension
  int node = 1;
  std::string signal = "position";
  double counts_per_unit = 1.0;
  int max_modes = 3;
  double min_frequency_hz = 0.5;
  double max_frequency_hz = 0.0;
  double tolerance = 0.05;
  bool strict = false;
  bool json = false;
  std::string plot;
  std::string interface;           // empty: the one the node is on
  std::string time_base = "auto";  // auto | receive | sync | sync-grid | pdo-grid
  double sample_offset_s = 0.0;
};

// A progress line on stderr when it is a terminal, at most twice a second.
class Progress {
 public:
  explicit Progress(std::uintmax_t total_bytes)
      : total_(total_bytes), enabled_(isatty(STDERR_FILENO) == 1) {}
  void update(std::uintmax_t bytes, std::size_t windows) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_ < std::chrono::milliseconds(500)) return;
    last_ = now;
    std::fprintf(stderr, "\r  read %.1f of %.1f MB (%.0f %%), %zu decays  ", static_cast<double>(bytes) / 1e6, static_cast<double>(total_) / 1e6,
                 total_ ? 100.0 * static_cast<double>(bytes) / static_cast<double>(total_) : 100.0, windows);
  }
  void done() {
    if (enabled_) std::fprintf(stderr, "\r%70s\r", "");
  }

 private:
  std::uintmax_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point last_{};
};

struct Counters {
  std::uint64_t targets = 0, measurements = 0, wrong_length = 0, backwards = 0;
  std::size_t first_wrong_length_line = 0, first_backwards_line = 0;
  std::set<int> nodes_seen;
  std::vector<std::string> skipped;  // first few messages of skipped lines
  std::uint64_t skipped_lines = 0;
  double first_time_s = 0.0;  // of the first sample, the origin of times in messages
  bool have_first = false;
  void saw(double t) {
    if (!have_first) first_time_s = t, have_first = true;
  }
};

// What the first records of a log say about its time base: which interfaces carry the node,
// whether the bus has SYNC and the signal follows it, and whether the timestamps come in batches.
struct LogSurvey {
  std::set<std::string> node_interfaces;  // interfaces with the node's RPDO1 or signal
  std::uint64_t syncs = 0;
  std::uint64_t signal_frames = 0;
  std::uint64_t records = 0;
  std::uint64_t tied = 0;      // records with the same timestamp as the one before
  std::uint64_t on_ms = 0;     // records whose timestamp is a whole millisecond
  bool batched() const {
    return records >= 100 && (static_cast<double>(tied) > 0.2 * static_cast<double>(records) ||
                              static_cast<double>(on_ms) > 0.9 * static_cast<double>(records));
  }
  // A synchronous signal: about one frame per SYNC (or one per n SYNCs), not several.
  bool signal_follows_sync() const {
    return syncs >= 10 && static_cast<double>(signal_frames) <= 1.3 * static_cast<double>(syncs);
  }
  // The signal's receive intervals (first records), to tell a periodic PDO without SYNC.
  std::vector<double> signal_gaps_s;
  double last_signal_s = 0.0;
  // Periodic: at least 100 intervals, 95 % of them within 0.3 periods of a whole number of
  // periods (a lost frame is two), the period their median. 0 when not periodic.
  double signal_period_s() const {
    if (signal_gaps_s.size() < 100) return 0.0;
    std::vector<double> g = signal_gaps_s;
    std::nth_element(g.begin(), g.begin() + static_cast<std::ptrdiff_t>(g.size() / 2), g.end());
    const double period = g[g.size() / 2];
    if (!(period > 0.0)) return 0.0;
    std::size_t regular = 0;
    for (const double d : signal_gaps_s) {
      const double n = d / period;
      if (n > 0.5 && std::abs(n - std::round(n)) < 0.3) ++regular;
    }
    return static_cast<double>(regular) >= 0.95 * static_cast<double>(signal_gaps_s.size()) ? period : 0.0;
  }
};

bool is_sync_frame(const can_io::CanFrame& f) {
  return f.id == 0x080 && !f.extended && !f.remote && !f.error && !f.fd && f.len <= 1;
}

// The time base of a log: the SYNC timeline and the node's synchronous signal, or receive times.
struct TimeBaseState {
  can_io::TimeBase base = can_io::TimeBase::receive;
  std::string why;  // how the base was chosen
  bool batched = false;
  std::optional<can_io::SyncTimeline> timeline;
  std::optional<can_io::SynchronousStream> stream;
  // pdo_grid: receive time − grid time of the signal's frames (the reply jitter it removed).
  struct {
    std::uint64_t n = 0;
    double sum = 0.0, sum2 = 0.0;
    void add(double d) { ++n, sum += d, sum2 += d * d; }
    double mean() const { return n ? sum / static_cast<double>(n) : 0.0; }
    double std() const { return n ? std::sqrt(std::max(sum2 / static_cast<double>(n) - mean() * mean(), 0.0)) : 0.0; }
  } grid_scatter;
};

void read_candump(std::istream& in, const IdentifyOptions& o, const SignalSpec& signal,
                  id::StreamingIdentifier& ident, Counters& n, Progress& progress,
                  TimeBaseState& tb) {
  can_io::CandumpReader reader(in, {.strict = o.strict});
  const std::uint32_t rpdo1 = 0x200u + static_cast<std::uint32_t>(o.node);
  auto read_one = [&](can_io::CandumpRecord& rec) {
    can_io::CandumpParseError error;
    const can_io::ReadStatus st = reader.read(rec, &error);
    if (st == can_io::ReadStatus::malformed) throw UsageError(fmt::format("{}: {}", o.file, error.to_string()));
    if (st == can_io::ReadStatus::stream_error) throw std::runtime_error(fmt::format("{}: read error", o.file));
    return st == can_io::ReadStatus::record;
  };

  // Survey the first records (kept, then processed like the rest), to choose the time base.
  constexpr std::size_t kSurveyRecords = 20000;
  std::vector<can_io::CandumpRecord> head;
  LogSurvey survey;
  {
    can_io::CandumpRecord rec;
    std::int64_t last_ns = -1;
    while (head.size() < kSurveyRecords && read_one(rec)) {
      const can_io::CanFrame& f = rec.frame;
      const bool on_interface = o.interface.empty() || rec.interface == o.interface;
      if (!f.extended && (f.id == rpdo1 || f.id == signal.cob_id)) survey.node_interfaces.insert(rec.interface);
      if (on_interface) {
        const std::int64_t ns = rec.timestamp.count();
        ++survey.records;
        if (ns == last_ns) ++survey.tied;
        if (ns % 1'000'000 == 0) ++survey.on_ms;
        last_ns = ns;
        if (is_sync_frame(f)) ++survey.syncs;
        if (!f.extended && f.id == signal.cob_id && !f.remote && !f.error && !f.fd) {
          const double t = static_cast<double>(ns) * 1e-9;
          if (survey.signal_frames++ > 0) survey.signal_gaps_s.push_back(t - survey.last_signal_s);
          survey.last_signal_s = t;
        }
      }
      head.push_back(rec);
    }
  }
  if (reader.stats().records == 0 && reader.stats().malformed_lines > 0) {
    const std::string first = reader.skipped().empty() ? std::string() : reader.skipped().front().to_string();
    throw UsageError(fmt::format(
        "{}: no line is a candump log line ({} lines skipped; first: {}). autoshaper reads the log "
        "format of `candump -l` or `candump -L` (\"(1436509052.249713) can0 185#...\"), not "
        "candump's screen output",
        o.file, reader.stats().malformed_lines, first));
  }
  if (o.interface.empty() && survey.node_interfaces.size() > 1) {
    std::string names;
    for (const auto& s : survey.node_interfaces) names += (names.empty() ? "" : ", ") + s;
    throw UsageError(fmt::format("{}: node {} appears on {} interfaces ({}): choose one with --interface",
                                 o.file, o.node, survey.node_interfaces.size(), names));
  }
  if (!o.interface.empty() && !head.empty()) {
    std::set<std::string> all;
    for (const auto& r : head) all.insert(r.interface);
    auto list = [](const std::set<std::string>& names) {
      std::string text;
      for (const auto& name : names) text += (text.empty() ? "" : ", ") + name;
      return text;
    };
    if (!all.contains(o.interface))
      throw UsageError(fmt::format("--interface {}: not in '{}' (interfaces: {})", o.interface, o.file, list(all)));
    if (!survey.node_interfaces.empty() && !survey.node_interfaces.contains(o.interface))
      throw UsageError(fmt::format("--interface {}: node {} is not on it (it is on {})", o.interface, o.node,
                                   list(survey.node_interfaces)));
  }
  std::string interface = o.interface;
  if (interface.empty() && !survey.node_interfaces.empty()) interface = *survey.node_interfaces.begin();

  // The time base.
  tb.batched = survey.batched();
  if (o.time_base == "auto") {
    if (survey.syncs < 10 && !tb.batched && survey.signal_period_s() > 0.0) {
      tb.base = can_io::TimeBase::pdo_grid;
      tb.why = fmt::format("no SYNC in the log, the signal comes every {:.4g} ms: a grid rebuilt from its own sequence",
                           1e3 * survey.signal_period_s());
    } else if (!survey.signal_follows_sync()) {
      tb.base = can_io::TimeBase::receive;
      tb.why = survey.syncs < 10 ? "no SYNC on the bus and the signal is not periodic: receive times"
                                 : "the signal is not synchronous (more frames than SYNCs): receive times";
    } else if (tb.batched) {
      tb.base = can_io::TimeBase::sync_grid;
      tb.why = "timestamps come in batches: the SYNC grid rebuilt from the SYNC sequence";
    } else {
      tb.base = can_io::TimeBase::sync;
      tb.why = "synchronous PDOs: each sample at the time of its SYNC";
    }
  } else {
    tb.base = *can_io::time_base_from_string(o.time_base);
    tb.why = "as asked (--time-base)";
    if (tb.base != can_io::TimeBase::receive && tb.base != can_io::TimeBase::pdo_grid && survey.syncs == 0 &&
        !head.empty()) {
      throw UsageError(fmt::format("--time-base {}: no SYNC (0x080) frames in the first {} records of '{}'",
                                   o.time_base, head.size(), o.file));
    }
  }
  // pdo_grid: the signal's frames are the timeline's ticks; targets keep their receive times.
  const bool pdo_grid = tb.base == can_io::TimeBase::pdo_grid;
  const bool synced = tb.base != can_io::TimeBase::receive && !pdo_grid;
  if (synced || pdo_grid) {
    can_io::SyncTimelineOptions so;
    so.time_base = tb.base;
    so.sample_offset_s = o.sample_offset_s;
    if (pdo_grid) so.period_hint_s = survey.signal_period_s();
    tb.timeline.emplace(so);
    tb.stream.emplace(*tb.timeline);
  }

  double last_target_t = -1e300, last_measured_t = -1e300;
  const double scale = 1.0 / o.counts_per_unit;
  std::size_t line = 0;
  auto backwards = [&](double t, double& last) {
    if (t >= last) {
      last = t;
      return false;
    }
    if (o.strict) {
      throw UsageError(fmt::format("{}: line {}: timestamp {:.6f} goes back in time (previous {:.6f})",
                                   o.file, line, t, last));
    }
    if (n.backwards++ == 0) n.first_backwards_line = line;
    return true;
  };
  auto push_measured = [&](double t, double value) {
    if (backwards(t, last_measured_t)) return;
    n.saw(t);
    ident.push_measured(t, value);
    ++n.measurements;
  };
  auto handle = [&](const can_io::CandumpRecord& rec) {
    const can_io::CanFrame& f = rec.frame;
    line = rec.line;
    if ((n.targets + n.measurements) % 4096 == 0) progress.update(in.tellg() < 0 ? 0 : static_cast<std::uintmax_t>(in.tellg()), ident.windows_seen());
    if (!interface.empty() && rec.interface != interface) {
      if (!f.extended && (f.id == rpdo1 || f.id == signal.cob_id) && o.interface.empty()) {
        throw UsageError(fmt::format("{}: line {}: node {} appears on interface {} too (first on {}): choose one with --interface",
                                     o.file, rec.line, o.node, rec.interface, interface));
      }
      return;
    }
    if (f.extended || f.remote || f.error || f.fd) return;
    if (f.id >= 0x181 && f.id <= 0x1FF) n.nodes_seen.insert(static_cast<int>(f.id - 0x180));
    const double t = static_cast<double>(rec.timestamp.count()) * 1e-9;
    if (synced && is_sync_frame(f)) {
      tb.timeline->on_sync(t, f.len == 1 ? std::optional<std::uint8_t>(f.data[0]) : std::nullopt);
      return;
    }
    auto bad_length = [&](std::size_t need) {
      if (f.len >= need) return false;
      if (o.strict) {
        throw UsageError(fmt::format("{}: line {}: frame {:03X} has {} data bytes, the mapping needs {}",
                                     o.file, rec.line, f.id, f.len, need));
      }
      if (n.wrong_length++ == 0) n.first_wrong_length_line = rec.line;
      return true;
    };
    if (f.id == rpdo1) {
      if (bad_length(6)) return;
      const auto target = static_cast<std::int32_t>(static_cast<std::uint32_t>(f.data[2]) | static_cast<std::uint32_t>(f.data[3]) << 8 |
                                                    static_cast<std::uint32_t>(f.data[4]) << 16 | static_cast<std::uint32_t>(f.data[5]) << 24);
      double tt = t;
      if (synced) {
        // A set-point sent after SYNC k is taken at SYNC k+1 (CSP).
        if (!tb.timeline->has_sync()) return;
        tt = *tb.timeline->time_of(tb.timeline->latest_index()) + tb.timeline->period_s();
      }
      if (backwards(tt, last_target_t)) return;
      n.saw(tt);
      ident.push_target(tt, target * scale);
      ++n.targets;
    } else if (f.id == signal.cob_id) {
      if (bad_length(signal.offset + signal.size())) return;
      const double value = extract(f, signal) * scale;
      if (pdo_grid) {
        tb.timeline->on_sync(t);
        const double ts = *tb.timeline->time_of(tb.timeline->latest_index());
        tb.grid_scatter.add(t - ts);
        push_measured(ts, value);
        return;
      }
      if (!synced) {
        push_measured(t, value);
        return;
      }
      can_io::TimedSample s;
      if (tb.stream->push(t, value, s)) push_measured(s.time_s, s.value);
    }
  };
  for (const auto& rec : head) handle(rec);
  head.clear();
  head.shrink_to_fit();
  can_io::CandumpRecord rec;
  while (read_one(rec)) handle(rec);
  if (synced) {
    can_io::TimedSample s;
    if (tb.stream->flush(s)) push_measured(s.time_s, s.value);
  }
  n.skipped_lines = reader.stats().malformed_lines;
  for (const auto& e : reader.skipped()) n.skipped.push_back(e.to_string());
}

void read_csv(std::istream& in, const IdentifyOptions& o, id::StreamingIdentifier& ident, Counters& n,
              Progress& progress) {
  try {
    id::CsvReader reader(in, {.strict = o.strict});
    id::CsvRow row;
    while (reader.next(row)) {
      n.saw(row.time_s);
      ident.push_target(row.time_s, row.target);
      ident.push_measured(row.time_s, row.measured);
      ++n.targets;
      ++n.measurements;
      if (n.targets % 4096 == 0) progress.update(in.tellg() < 0 ? 0 : static_cast<std::uintmax_t>(in.tellg()), ident.windows_seen());
    }
    n.skipped_lines = reader.skipped_lines();
    for (const auto& issue : reader.issues()) n.skipped.push_back(fmt::format("line {}: {}", issue.line, issue.message));
  } catch (const id::CsvError& e) {
    throw UsageError(fmt::format("{}: {}", o.file, e.what()));
  }
}

nlohmann::json time_base_json(const TimeBaseState& tb) {
  nlohmann::json j = {{"mode", std::string(can_io::to_string(tb.base))}, {"why", tb.why}, {"batched_timestamps", tb.batched}};
  if (tb.timeline && tb.base == can_io::TimeBase::pdo_grid) {
    const auto& ts = tb.timeline->stats();
    j["pdo_period_s"] = ts.period_s;
    j["pdo_frames"] = ts.syncs;
    j["missing_pdos"] = ts.missing_syncs;
    j["grid_restarts"] = ts.resyncs;
    j["receive_minus_grid_mean_s"] = tb.grid_scatter.mean();
    j["receive_minus_grid_std_s"] = tb.grid_scatter.std();
  } else if (tb.timeline) {
    const auto& ts = tb.timeline->stats();
    const auto& ss = tb.stream->stats();
    j["sync_period_s"] = ts.period_s;
    j["sample_offset_s"] = tb.timeline->options().sample_offset_s;
    j["mean_reply_latency_s"] = tb.stream->mean_latency_s();
    j["syncs"] = ts.syncs;
    j["missing_syncs"] = ts.missing_syncs;
    j["grid_restarts"] = ts.resyncs;
    j["bunched_replies"] = ss.bunched;
    j["replies_to_unlogged_syncs"] = ss.unlogged_sync;
    j["dropped_before_first_sync"] = ss.before_sync;
    j["dropped_extra_replies"] = ss.duplicates;
  }
  return j;
}

nlohmann::json noise_json(const id::ArNoise& noise, double innovation_std) {
  nlohmann::json j = {{"kind", noise.white() ? "white" : "autoregressive"}, {"innovation_std", innovation_std}};
  if (!noise.white()) {
    j["ar"] = noise.ar;
    j["process_std"] = std::sqrt(noise.process_variance);
  }
  return j;
}

std::string time_base_text(const TimeBaseState& tb) {
  std::string s = fmt::format("{} ({})", can_io::to_string(tb.base), tb.why);
  if (tb.timeline && tb.base == can_io::TimeBase::pdo_grid) {
    const auto& ts = tb.timeline->stats();
    s += fmt::format("; period {:.4g} ms, receive times {:.0f} ± {:.0f} µs off the grid", 1e3 * ts.period_s,
                     1e6 * tb.grid_scatter.mean(), 1e6 * tb.grid_scatter.std());
    if (ts.missing_syncs) s += fmt::format(", {} frames missing", ts.missing_syncs);
    if (ts.resyncs) s += fmt::format(", grid restarted {} times", ts.resyncs);
  } else if (tb.timeline) {
    const auto& ts = tb.timeline->stats();
    const auto& ss = tb.stream->stats();
    s += fmt::format("; SYNC period {:.4g} ms, replies {:.0f} µs after SYNC on average", 1e3 * ts.period_s,
                     1e6 * tb.stream->mean_latency_s());
    if (ss.bunched) s += fmt::format(", {} late replies put on their own SYNC", ss.bunched);
    if (ts.missing_syncs) s += fmt::format(", {} SYNCs missing", ts.missing_syncs);
    if (ss.unlogged_sync)
      s += fmt::format(" ({} of them answered: the replies put on their instants)", ss.unlogged_sync);
    if (ts.resyncs) s += fmt::format(", grid restarted {} times", ts.resyncs);
    if (ss.duplicates) s += fmt::format(", {} extra replies dropped", ss.duplicates);
  }
  return s;
}

void plot_fits(const id::IdentificationResult& r, double t0, const std::string& path) {
  tools::Figure fig;
  std::string modes;
  for (const auto& m : r.modes) {
    modes += fmt::format("  {:.4f} ± {:.2g} Hz, ζ = {:.4f} ± {:.2g}", m.frequency_hz, m.frequency_std_hz,
                         m.damping_ratio, m.damping_ratio_std);
  }
  fig.title = "Free decays and the fitted model:" + modes;
  const std::size_t shown = std::min<std::size_t>(r.fits.size(), 4);
  for (std::size_t w = 0; w < shown; ++w) {
    const id::FittedWindow& fit = r.fits[w];
    tools::Panel p{fmt::format("decay {} (after the move ending at {:.3f} s into the recording)", w + 1,
                               fit.decay.start_s - t0),
                   "time since move end [s]", "position - rest", {}, std::nullopt, std::nullopt,
                   std::nullopt, std::nullopt, {0.0}, {}, false};
    tools::Series measured{"measured", {}, {}, "points pt 7 ps 0.35", "#1f77b4", 1.0, false};
    tools::Series model{"fitted model", {}, {}, "lines", "#d62728", 2.0, false};
    tools::Series residual{"residual x10", {}, {}, "lines", "#2ca02c", 1.0, false};
    for (std::size_t i = 0; i < fit.decay.size(); ++i) {
      const double t = fit.decay.time_s[i], tau = t - fit.decay.start_s;
      const double y = fit.model(t) - fit.decay.rest_position;  // model() is absolute
      measured.x.push_back(tau);
      measured.y.push_back(fit.decay.value[i]);
      model.x.push_back(tau);
      model.y.push_back(y);
      residual.x.push_back(tau);
      residual.y.push_back(10.0 * (fit.decay.value[i] - y));  // magnified: structure shows
    }
    p.series = {std::move(measured), std::move(model), std::move(residual)};
    fig.panels.push_back(std::move(p));
  }
  if (fig.panels.empty()) {
    fig.panels.push_back({"no decay was fitted", "", "", {}, {}, {}, {}, {}, {}, {}, false});
  }
  tools::render(fig, path);
}

int run_identify(const IdentifyOptions& o, const CLI::App& cmd) {
  std::string format = o.format;
  const std::string ext = std::filesystem::path(o.file).extension().string();
  if (format.empty()) {
    if (ext == ".log" || ext == ".candump") format = "candump";
    else if (ext == ".csv") format = "csv";
    else throw UsageError(fmt::format("cannot tell the format of '{}' from its name: give --format candump or --format csv", o.file));
  }
  if (format != "candump" && format != "csv") {
    throw UsageError(fmt::format("--format must be candump or csv, got '{}'", format));
  }
  if (o.node < 1 || o.node > 127) throw UsageError(fmt::format("--node must be in 1..127, got {}", o.node));
  require_positive("--counts-per-unit", o.counts_per_unit);
  if (o.max_modes < 1 || o.max_modes > 6) throw UsageError(fmt::format("--max-modes must be in 1..6, got {}", o.max_modes));
  if (!(o.tolerance > 0.0 && o.tolerance < 1.0)) {
    throw UsageError(fmt::format("--vibration-tolerance must be in (0, 1), got {}", o.tolerance));
  }
  if (!o.plot.empty() && !tools::is_plot_path(o.plot)) {
    throw UsageError(fmt::format("--plot: '{}' must end in .png or .svg", o.plot));
  }
  const SignalSpec signal = parse_signal(o.signal, o.node);
  if (o.time_base != "auto" && !can_io::time_base_from_string(o.time_base)) {
    throw UsageError(fmt::format("--time-base must be auto, receive, sync, sync-grid or pdo-grid, got '{}'", o.time_base));
  }
  if (!(std::isfinite(o.sample_offset_s) && std::abs(o.sample_offset_s) <= 1.0)) {
    throw UsageError(fmt::format("--sample-offset-s must be within ±1 s, got {}", o.sample_offset_s));
  }
  if (format == "csv" && (!o.interface.empty() || o.time_base != "auto")) {
    throw UsageError("--interface and --time-base apply to candump logs; a CSV file has its own time column");
  }
  if (format == "csv" && cmd.count("--signal") > 0 && o.signal != "position") {
    throw UsageError("--signal applies to candump logs; a CSV file has its measured column");
  }

  if (!(std::isfinite(o.min_frequency_hz) && o.min_frequency_hz > 0.0)) {
    throw UsageError(fmt::format("--min-frequency-hz must be finite and > 0, got {}", o.min_frequency_hz));
  }
  if (!(std::isfinite(o.max_frequency_hz) && o.max_frequency_hz >= 0.0)) {
    throw UsageError(fmt::format("--max-frequency-hz must be finite and >= 0 (0: 0.45 × the sample rate), got {}",
                                 o.max_frequency_hz));
  }
  std::error_code ec;
  if (std::filesystem::is_directory(o.file, ec)) {
    throw UsageError(fmt::format("'{}' is a directory, not a recording", o.file));
  }
  std::ifstream in(o.file, std::ios::binary);
  if (!in) throw UsageError(fmt::format("cannot open '{}': {}", o.file, std::strerror(errno)));
  const std::uintmax_t size = std::filesystem::file_size(o.file, ec);
  if (!ec && size == 0) throw UsageError(fmt::format("'{}' is empty", o.file));

  id::IdentificationOptions options;
  options.max_modes = o.max_modes;
  options.min_frequency_hz = o.min_frequency_hz;
  options.max_frequency_hz = o.max_frequency_hz;
  if (cmd.count("--counts-per-unit") > 0 || format == "candump") options.counts_per_unit = o.counts_per_unit;
  std::string error;
  if (!options.is_valid(&error)) throw UsageError(error);

  id::StreamingIdentifier ident(options);
  Counters n;
  TimeBaseState tb;
  Progress progress(ec ? 0 : size);
  if (format == "candump") {
    read_candump(in, o, signal, ident, n, progress, tb);
  } else {
    read_csv(in, o, ident, n, progress);
  }
  progress.done();
  if (format == "candump" && n.targets == 0) {
    std::string seen;
    for (int node : n.nodes_seen) seen += fmt::format("{}{}", seen.empty() ? "" : ", ", node);
    std::string why;
    if (n.wrong_length > 0) {
      why = fmt::format("; {} frames were too short for their mapping (first at line {}: an RPDO1 needs 6 "
                        "bytes, control word and target)",
                        n.wrong_length, n.first_wrong_length_line);
    }
    if (n.skipped_lines > 0) why += fmt::format("; {} lines were malformed and skipped", n.skipped_lines);
    throw UsageError(fmt::format("node {}: no usable RPDO1 (0x{:03X}) frames in '{}'{}{}", o.node, 0x200 + o.node,
                                 o.file, seen.empty() ? std::string(" (no TPDO1 of any node either)") : "; nodes with TPDO1: " + seen,
                                 why));
  }
  if (format == "csv" && n.measurements == 0) {
    throw UsageError(fmt::format("'{}': no data rows after the header{}", o.file,
                                 n.skipped_lines > 0 ? fmt::format(" ({} lines skipped as malformed)", n.skipped_lines)
                                                     : std::string(" (the file holds only its header)")));
  }
  if (n.measurements == 0) {
    throw UsageError(fmt::format("no measured samples in '{}' (signal {:03X} for node {})", o.file, signal.cob_id, o.node));
  }
  const id::IdentificationResult r = ident.finish();

  // The recommended shaper: the shortest robust one for the modes found.
  std::optional<tools::ShaperReport> recommended;
  std::string recommendation_note;
  if (r.confident()) {
    std::vector<shaping::UncertainMode> modes;
    for (const auto& m : r.modes) {
      modes.push_back({shaping::Mode::from_hz(m.frequency_hz, m.damping_ratio),
                       2 * std::numbers::pi * m.frequency_std_hz, m.damping_ratio_std});
    }
    shaping::RobustDesignOptions ro;
    ro.vibration_tolerance = o.tolerance;
    const shaping::RobustDesign d = shaping::design_robust_shaper(modes, ro);
    recommended = tools::make_report(d.name(), modes.front().estimate, d.shaper, o.tolerance);
    if (!d.meets_tolerance) recommendation_note = d.reason;
  }

  if (o.json) {
    auto mode_json = [](const id::ModeEstimate& m) {
      nlohmann::json j = {{"frequency_hz", m.frequency_hz},
                          {"damping_ratio", m.damping_ratio},
                          {"frequency_std_hz", m.frequency_std_hz},
                          {"damping_ratio_std", m.damping_ratio_std},
                          {"amplitude", m.amplitude},
                          {"contribution", m.contribution}};
      if (m.amplitude_dependent || m.position_dependent) {
        j["band_hz"] = {m.band_lo_hz, m.band_hi_hz};
        j["band_std_hz"] = {m.band_lo_std_hz, m.band_hi_std_hz};
      }
      if (m.amplitude_dependent) {
        j["amplitude_dependent"] = true;
        j["small_amplitude_frequency_hz"] = m.small_amplitude_frequency_hz;
        j["small_amplitude_frequency_std_hz"] = m.small_amplitude_frequency_std_hz;
      }
      // The loud and the quiet part of the decays disagree (friction, backlash): in σ already.
      if (m.amplitude_spread_hz > 0.0 || m.amplitude_spread_damping > 0.0)
        j["amplitude_spread"] = {{"frequency_hz", m.amplitude_spread_hz},
                                 {"damping_ratio", m.amplitude_spread_damping}};
      if (m.position_dependent) {
        j["position_dependent"] = true;
        j["position_slope_hz_per_unit"] = m.position_slope_hz_per_unit;
        j["position_slope_std_hz_per_unit"] = m.position_slope_std_hz_per_unit;
        j["positions"] = {m.position_lo, m.position_hi};
        j["damping_band"] = {m.damping_band_lo, m.damping_band_hi};
        j["damping_band_std"] = {m.damping_band_lo_std, m.damping_band_hi_std};
        j["damping_slope_per_unit"] = m.damping_slope_per_unit;
        j["damping_slope_std_per_unit"] = m.damping_slope_std_per_unit;
      }
      return j;
    };
    nlohmann::json modes = nlohmann::json::array();
    for (const auto& m : r.modes) modes.push_back(mode_json(m));
    nlohmann::json windows = nlohmann::json::array();
    for (const auto& w : r.window_estimates) {
      nlohmann::json wm = nlohmann::json::array();
      for (const auto& m : w.modes) wm.push_back(mode_json(m));
      windows.push_back({{"start_s", w.start_s - n.first_time_s}, {"rest_position", w.rest_position},
                         {"modes", wm}, {"noise_ar_order", w.noise_order}, {"consistent", w.consistent}});
    }
    nlohmann::json rejected = nlohmann::json::array();
    for (const auto& w : r.windows_rejected) {
      rejected.push_back({{"start_s", w.start_s}, {"reason", std::string(id::to_string(w.reason))}, {"detail", w.detail}});
    }
    nlohmann::json by_reason = nlohmann::json::object();
    for (std::size_t k = 0; k < id::kRejectionReasonCount; ++k) {
      if (r.rejections_by_reason[k] > 0)
        by_reason[std::string(id::to_string(static_cast<id::RejectionReason>(k)))] = r.rejections_by_reason[k];
    }
    nlohmann::json j = {{"modes", modes},
                        {"windows_used", r.windows_used},
                        {"windows_seen", r.windows_seen},
                        {"windows_rejected", rejected},
                        {"windows_rejected_count", r.windows_rejected_total},
                        {"windows_rejected_left_out", r.windows_rejected_total - r.windows_rejected.size()},
                        {"windows_rejected_by_reason", by_reason},
                        {"windows_cut", r.windows_cut},
                        {"moves", r.moves},
                        {"noise_std", r.noise_std},
                        {"quantization_limited", r.quantization_limited},
                        {"notes", r.notes},
                        {"skipped_lines", n.skipped_lines},
                        {"wrong_length_frames", n.wrong_length},
                        {"backwards_timestamps", n.backwards}};
    if (format == "candump") j["time_base"] = time_base_json(tb);
    j["noise_model"] = noise_json(r.noise, r.noise_std);
    j["window_estimates"] = windows;
    nlohmann::json disturbances = nlohmann::json::array();
    for (const auto& d : r.disturbances) {
      disturbances.push_back({{"kind", d.kind == id::ComponentKind::persistent ? "persistent" : "transient"},
                              {"frequency_hz", d.frequency_hz()},
                              {"damping_ratio", d.mode.damping_ratio},
                              {"amplitude", d.amplitude}});
    }
    j["disturbances"] = disturbances;
    j["recommended_shaper"] = recommended ? tools::to_json(*recommended) : nlohmann::json(nullptr);
    if (!r.confident()) j["no_confidence_reason"] = r.no_confidence_reason;
    if (!recommendation_note.empty()) j["recommendation_note"] = recommendation_note;
    std::puts(j.dump(2).c_str());
  } else {
    std::printf("%s: %llu target and %llu measured samples, %zu moves, %zu decays (%zu used)\n", o.file.c_str(),
                static_cast<unsigned long long>(n.targets), static_cast<unsigned long long>(n.measurements),
                r.moves, r.windows_seen, r.windows_used);
    if (r.confident()) {
      std::printf("  %-3s %12s %10s %10s %10s %12s %8s\n", "#", "frequency_hz", "std", "damping", "std", "amplitude", "share");
      for (std::size_t i = 0; i < r.modes.size(); ++i) {
        const auto& m = r.modes[i];
        std::printf("  %-3zu %12.5f %10.3g %10.5f %10.3g %12.5g %7.1f%%\n", i + 1, m.frequency_hz, m.frequency_std_hz,
                    m.damping_ratio, m.damping_ratio_std, m.amplitude, 100 * m.contribution);
      }
    }
    // The first few; --json has the first max_rejected_windows_kept and the counts.
    constexpr std::size_t kRejectedShown = 20;
    for (std::size_t i = 0; i < std::min(r.windows_rejected.size(), kRejectedShown); ++i) {
      const auto& w = r.windows_rejected[i];
      std::printf("  rejected decay at %.3f s: %s (%s)\n", w.start_s - n.first_time_s, std::string(id::to_string(w.reason)).c_str(), w.detail.c_str());
    }
    if (r.windows_rejected_total > kRejectedShown) {
      std::string counts;
      for (std::size_t k = 0; k < id::kRejectionReasonCount; ++k) {
        if (r.rejections_by_reason[k] == 0) continue;
        counts += fmt::format("{}{} {}", counts.empty() ? "" : ", ", r.rejections_by_reason[k],
                              id::to_string(static_cast<id::RejectionReason>(k)));
      }
      std::printf("  ... and %zu more rejected decays (%zu in all: %s)\n", r.windows_rejected_total - kRejectedShown,
                  r.windows_rejected_total, counts.c_str());
    }
    if (format == "candump") std::printf("  time base: %s\n", time_base_text(tb).c_str());
    if (!r.noise.white()) {
      std::string phi;
      for (const double a : r.noise.ar) phi += fmt::format("{}{:.3f}", phi.empty() ? "" : ", ", a);
      std::printf("  noise: coloured, AR(%zu) with φ = %s (fitted by generalized least squares)\n", r.noise.order(), phi.c_str());
    }
    for (const auto& d : r.disturbances) {
      std::printf("  also fitted, not shaped: %s at %.4g Hz (ζ %.3g, amplitude %.4g)\n",
                  std::string(id::to_string(d.kind)).c_str(), d.frequency_hz(), d.mode.damping_ratio, d.amplitude);
    }
    for (const auto& note : r.notes) std::printf("  note: %s\n", note.c_str());
    if (recommended) {
      std::printf("\nrecommended: ");
      std::fputs(tools::to_text(*recommended).c_str(), stdout);
      if (!recommendation_note.empty()) std::printf("  note: %s\n", recommendation_note.c_str());
    }
  }
  if (n.skipped_lines + n.wrong_length + n.backwards > 0) {
    std::fprintf(stderr, "autoshaper identify: skipped %llu malformed lines, %llu frames of the wrong length%s, %llu samples going back in time%s (--strict fails on them)\n",
                 static_cast<unsigned long long>(n.skipped_lines), static_cast<unsigned long long>(n.wrong_length),
                 n.wrong_length ? fmt::format(" (first at line {})", n.first_wrong_length_line).c_str() : "",
                 static_cast<unsigned long long>(n.backwards),
                 n.backwards ? fmt::format(" (first at line {})", n.first_backwards_line).c_str() : "");
    for (const auto& s : n.skipped) std::fprintf(stderr, "  %s\n", tools::printable(s, false).c_str());
  }
  if (!o.plot.empty()) plot_fits(r, n.first_time_s, o.plot);
  if (!r.confident()) {
    std::fprintf(stderr, "autoshaper identify: no confident estimate: %s\n", tools::printable(r.no_confidence_reason).c_str());
    return tools::kExitNoConfidence;
  }
  return tools::kExitOk;
}

}  // namespace

void add_identify_command(CLI::App& app, Runner& run) {
  auto o = std::make_shared<IdentifyOptions>();
  CLI::App* cmd = app.add_subcommand("identify", "Identify modes (ω, ζ ± σ) from a candump log or CSV recording");
  cmd->add_option("FILE", o->file, "candump log (.log) or CSV with time_s,target,measured (.csv)")->required();
  cmd->add_option("--format", o->format, "candump or csv (default: from the file name)");
  cmd->add_option("--node", o->node, "CANopen node id of the axis (candump)")->capture_default_str();
  cmd->add_option("--signal", o->signal,
                  "position (TPDO1 0x180+n), following-error (TPDO2 0x280+n) or ID:OFFSET:TYPE[:SCALE]")
      ->capture_default_str();
  cmd->add_option("--counts-per-unit", o->counts_per_unit, "Encoder counts per position unit")->capture_default_str();
  cmd->add_option("--max-modes", o->max_modes, "Most modes to fit")->capture_default_str();
  cmd->add_option("--min-frequency-hz", o->min_frequency_hz, "Lowest frequency of interest")->capture_default_str();
  cmd->add_option("--max-frequency-hz", o->max_frequency_hz, "Highest frequency of interest (0: 0.45 × sample rate)");
  cmd->add_option("--vibration-tolerance", o->tolerance, "Tolerance for the recommended shaper")->capture_default_str();
  cmd->add_option("--interface", o->interface,
                  "The bus to read in a log of several (candump -L any); default: the one the node is on");
  cmd->add_option("--time-base", o->time_base,
                  "Sample times: auto (SYNC times when the signal is synchronous, the rebuilt SYNC grid "
                  "when timestamps are batched, a grid rebuilt from the signal's own frames when the log "
                  "has no SYNC but the signal is periodic, else receive times), receive, sync, sync-grid "
                  "or pdo-grid")
      ->capture_default_str();
  cmd->add_option("--sample-offset-s", o->sample_offset_s,
                  "Added to each SYNC time: the drive's latching delay after SYNC (moves no mode)")
      ->capture_default_str();
  cmd->add_flag("--strict", o->strict, "Fail on the first malformed line or frame instead of skipping it");
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->add_option("--plot", o->plot, "Write the decays with the fitted model to this .png or .svg");
  cmd->callback([&run, o, cmd] { run = [o, cmd] { return run_identify(*o, *cmd); }; });
}

}  // namespace autoshaper::cli
