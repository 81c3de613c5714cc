// `autoshaper identify` end to end: recordings of a simulated machine written as candump logs
// and CSV files, identified by the real command, its JSON checked against the truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/tools/process.hpp"

#ifndef AUTOSHAPER_BINARY
#error "AUTOSHAPER_BINARY must name the autoshaper executable"
#endif

namespace {

namespace fs = std::filesystem;

struct Machine {
  double frequency_hz = 7.5;
  double damping = 0.03;
  double noise_counts = 0.5;
  double counts_per_unit = 1000.0;  // positions in mm, 1 µm counts
  int moves = 4;
  double drop_fraction = 0.0;
  unsigned seed = 1;
};

struct Sample {
  double t, target, measured;
  bool dropped;
};

// Point-to-point moves of 10 mm (smooth cosine velocity, 0.25 s) every 2.5 s through one
// mode ω²/(s² + 2ζωs + ω²), integrated with RK4 at 10 µs and sampled at 1 kHz.
std::vector<Sample> simulate(const Machine& m) {
  const double w = 2 * M_PI * m.frequency_hz, z = m.damping;
  std::mt19937 rng(m.seed);
  std::normal_distribution<double> noise(0.0, m.noise_counts / m.counts_per_unit);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  auto target_at = [&](double t) {
    const int k = static_cast<int>(std::floor(t / 2.5));
    const double local = t - 2.5 * k, start = 10.0 * std::min(k, m.moves);
    if (k >= m.moves || local >= 0.25) return 10.0 * std::min(k + 1, m.moves) - (k >= m.moves ? 0.0 : 0.0);
    return start + 10.0 * (local / 0.25 - std::sin(2 * M_PI * local / 0.25) / (2 * M_PI));
  };
  std::vector<Sample> out;
  double x = 0, v = 0;
  const double h = 1e-5;
  const int per_sample = 100;
  const double end = 2.5 * m.moves + 0.5;
  for (int i = 0; i * 1e-3 < end; ++i) {
    const double t = i * 1e-3;
    const double tq = std::round((target_at(t)) * m.counts_per_unit) / m.counts_per_unit;
    const double xq = std::round((x + noise(rng)) * m.counts_per_unit) / m.counts_per_unit;
    out.push_back({t, tq, xq, u01(rng) < m.drop_fraction});
    for (int s = 0; s < per_sample; ++s) {
      const double tt = t + s * h;
      auto acc = [&](double tx, double xx, double vv) { return w * w * (target_at(tx) - xx) - 2 * z * w * vv; };
      const double k1x = v, k1v = acc(tt, x, v);
      const double k2x = v + 0.5 * h * k1v, k2v = acc(tt + h / 2, x + 0.5 * h * k1x, v + 0.5 * h * k1v);
      const double k3x = v + 0.5 * h * k2v, k3v = acc(tt + h / 2, x + 0.5 * h * k2x, v + 0.5 * h * k2v);
      const double k4x = v + h * k3v, k4v = acc(tt + h, x + h * k3x, v + h * k3v);
      x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
      v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    }
  }
  return out;
}

std::string le32(std::int32_t v) {
  const auto u = static_cast<std::uint32_t>(v);
  return fmt::format("{:02X}{:02X}{:02X}{:02X}", u & 0xFF, (u >> 8) & 0xFF, (u >> 16) & 0xFF, u >> 24);
}

// How the log was captured: the TPDO's latency after its SYNC (uniform in [lo, hi]), the
// adapter's timestamp batches (0: exact kernel timestamps), the interfaces the same traffic is
// logged on (candump -L any with one node on two buses).
struct Capture {
  double latency_lo_s = 120e-6, latency_hi_s = 120e-6;
  double batch_s = 0.0;
  double batch_phase_s = 0.37e-3;  // where the adapter's batches end relative to the SYNCs
  std::vector<std::string> interfaces = {"can0"};
  unsigned seed = 3;
  bool sync = true;  // false: the SYNC frames are left out of the log (a filtering logger)
};

void write_candump(const fs::path& path, const std::vector<Sample>& samples, double cpu, int node = 1,
                   const Capture& c = {}) {
  std::ofstream out(path);
  const double t0 = 1765600000.0;
  std::mt19937 rng(c.seed);
  std::uniform_real_distribution<double> latency(c.latency_lo_s, c.latency_hi_s);
  auto stamp = [&](double t) {
    return c.batch_s > 0.0 ? std::ceil((t - c.batch_phase_s) / c.batch_s) * c.batch_s + c.batch_phase_s : t;
  };
  for (const Sample& s : samples) {
    const auto target = static_cast<std::int32_t>(std::lround(s.target * cpu));
    const auto pos = static_cast<std::int32_t>(std::lround(s.measured * cpu));
    const double reply = latency(rng);
    for (const std::string& iface : c.interfaces) {
      if (c.sync) out << fmt::format("({:.6f}) {} 080#\n", stamp(t0 + s.t), iface);
      out << fmt::format("({:.6f}) {} {:03X}#0F00{}\n", stamp(t0 + s.t + 50e-6), iface, 0x200 + node, le32(target));
      if (!s.dropped)
        out << fmt::format("({:.6f}) {} {:03X}#3700{}\n", stamp(t0 + s.t + reply), iface, 0x180 + node, le32(pos));
    }
  }
}

void write_csv(const fs::path& path, const std::vector<Sample>& samples) {
  std::ofstream out(path);
  out << "time_s,target,measured\n";
  for (const Sample& s : samples) {
    if (!s.dropped) out << fmt::format("{:.6f},{:.6f},{:.6f}\n", s.t, s.target, s.measured);
  }
}

struct CommandRun {
  int exit_code;
  std::string out, err;
};

// Runs the binary without a shell: `args` split at spaces (no test path holds one).
CommandRun run_command(const std::string& args) {
  std::vector<std::string> argv{AUTOSHAPER_BINARY};
  std::istringstream words(args);
  for (std::string w; words >> w;) argv.push_back(w);
  const autoshaper::tools::ProcessRun r = autoshaper::tools::run_process(argv);
  return {r.started ? r.exit_code : -1, r.out, r.err};
}

class IdentifyCommand : public ::testing::Test {
 protected:
  fs::path dir_;
  void SetUp() override {
    dir_ = fs::temp_directory_path() / fmt::format("autoshaper-identify-test-{}-{}", ::getpid(),
                                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  // AUTOSHAPER_KEEP_TEST_FILES=1 keeps the logs for a look by hand.
  void TearDown() override {
    if (!std::getenv("AUTOSHAPER_KEEP_TEST_FILES")) fs::remove_all(dir_);
  }
};

TEST_F(IdentifyCommand, RecoversTheModeFromACandumpLog) {
  const Machine m;
  const fs::path log = dir_ / "machine.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  const CommandRun r = run_command(fmt::format("identify {} --counts-per-unit 1000 --json --plot {}", log.string(),
                                (dir_ / "fit.png").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_GE(j["modes"].size(), 1u);
  const auto& mode = j["modes"][0];
  const double f = mode["frequency_hz"], f_std = mode["frequency_std_hz"];
  const double z = mode["damping_ratio"], z_std = mode["damping_ratio_std"];
  EXPECT_NEAR(f, m.frequency_hz, std::max(4 * f_std, 1e-3)) << r.out;
  EXPECT_NEAR(z, m.damping, std::max(4 * z_std, 1e-4)) << r.out;
  EXPECT_GT(f_std, 0.0);
  EXPECT_LT(f_std, 0.01 * m.frequency_hz);
  EXPECT_GE(j["windows_used"].get<int>(), 2);
  ASSERT_TRUE(j["recommended_shaper"].is_object());
  EXPECT_LT(j["recommended_shaper"]["residual_vibration"].get<double>(), 1e-9);
  EXPECT_TRUE(fs::file_size(dir_ / "fit.png") > 1000);
}

TEST_F(IdentifyCommand, CsvAndDroppedFramesGiveTheSameMode) {
  Machine m;
  m.drop_fraction = 0.1;
  m.seed = 7;
  const fs::path csv = dir_ / "machine.csv";
  write_csv(csv, simulate(m));
  const CommandRun r = run_command(fmt::format("identify {} --json", csv.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_GE(j["modes"].size(), 1u);
  const double f = j["modes"][0]["frequency_hz"], f_std = j["modes"][0]["frequency_std_hz"];
  EXPECT_NEAR(f, m.frequency_hz, std::max(4 * f_std, 1e-3)) << r.out;
}

TEST_F(IdentifyCommand, NoiseOnlyGivesNoConfidentEstimateAndExitCode3) {
  Machine m;
  m.moves = 0;  // the axis never moves: no free decay at all
  const fs::path log = dir_ / "still.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  const CommandRun r = run_command(fmt::format("identify {} --json", log.string()));
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("no confident estimate"), std::string::npos) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["modes"].empty());
  EXPECT_TRUE(j["recommended_shaper"].is_null());
  // Nothing fitted: the plot is an empty frame, and the exit code still says why.
  const CommandRun p = run_command(fmt::format("identify {} --plot {}", log.string(), (dir_ / "none.png").string()));
  EXPECT_EQ(p.exit_code, 3) << p.err;
  EXPECT_TRUE(fs::exists(dir_ / "none.png")) << p.err;
}

TEST_F(IdentifyCommand, AMissingNodeIsNamed) {
  const Machine m;
  const fs::path log = dir_ / "machine.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  const CommandRun r = run_command(fmt::format("identify {} --node 5", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("node 5: no usable RPDO1 (0x205) frames"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("nodes with TPDO1: 1"), std::string::npos) << r.err;
}

TEST_F(IdentifyCommand, MalformedLinesAreSkippedAndCountedOrFailStrictly) {
  const Machine m;
  const fs::path log = dir_ / "machine.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  {
    std::ofstream out(log, std::ios::app);
    out << "(1765600100.000000) can0 181#123\n";         // odd number of hex digits
    out << "garbage line\n";
    out << "(1765600100.000100) can0 181#3700\n";        // TPDO1 too short
  }
  const CommandRun lenient = run_command(fmt::format("identify {} --counts-per-unit 1000", log.string()));
  EXPECT_EQ(lenient.exit_code, 0) << lenient.err;
  EXPECT_NE(lenient.err.find("skipped 2 malformed lines, 1 frames of the wrong length"), std::string::npos) << lenient.err;
  const CommandRun strict = run_command(fmt::format("identify {} --strict", log.string()));
  EXPECT_EQ(strict.exit_code, 2);
  EXPECT_NE(strict.err.find("line "), std::string::npos) << strict.err;
}

TEST_F(IdentifyCommand, BadInputsHaveClearMessages) {
  const fs::path empty = dir_ / "empty.log";
  std::ofstream(empty).close();
  CommandRun r = run_command(fmt::format("identify {}", empty.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is empty"), std::string::npos) << r.err;
  r = run_command(fmt::format("identify {}", (dir_ / "missing.log").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cannot open"), std::string::npos) << r.err;
  r = run_command(fmt::format("identify {}", (dir_ / "data.bin").string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--format"), std::string::npos) << r.err;
  const fs::path csv = dir_ / "nan.csv";
  std::ofstream(csv) << "time_s,target,measured\n0.0,0,0\n0.001,0,nan\n";
  r = run_command(fmt::format("identify {} --strict", csv.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line 3"), std::string::npos) << r.err;
  r = run_command(fmt::format("identify {} --signal 181:7:i32", csv.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("do not fit a classic frame"), std::string::npos) << r.err;
}

// A log cut while it was written (mid-line, with or without a final newline): strict mode
// names the line and what is wrong; lenient mode warns for that line and gives the same result
// as the log of the complete lines before it.
TEST_F(IdentifyCommand, ATruncatedLastLineFailsStrictlyAndIsSkippedLeniently) {
  const Machine m;
  const fs::path full = dir_ / "full.log";
  write_candump(full, simulate(m), m.counts_per_unit);
  std::string text;
  {
    std::ifstream in(full);
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  ASSERT_EQ(text.back(), '\n');
  // The last line is a TPDO1: "(1765600010.499120) can0 181#3700XXXXXXXX".
  const std::size_t last_start = text.rfind('\n', text.size() - 2) + 1;
  const std::string complete = text.substr(0, last_start);
  const std::string last = text.substr(last_start, text.size() - last_start - 1);
  const auto line_number = static_cast<std::size_t>(std::count(complete.begin(), complete.end(), '\n')) + 1;
  ASSERT_EQ(last.substr(19, 10), " can0 181#") << last;

  const fs::path kept = dir_ / "complete-lines.log";
  std::ofstream(kept) << complete;
  const CommandRun reference = run_command(fmt::format("identify {} --counts-per-unit 1000 --json", kept.string()));
  ASSERT_EQ(reference.exit_code, 0) << reference.err;
  const auto ref = nlohmann::json::parse(reference.out);

  struct Cut {
    const char* where;
    std::size_t length;       // characters of the last line kept
    const char* strict_what;  // in the strict message
  };
  const Cut cuts[] = {
      {"inside the timestamp", 9, "timestamp"},
      {"inside the interface", 22, "missing frame after interface"},
      {"inside the id", 27, "missing '#' between identifier and data"},
      {"after the '#'", 29, "has 0 data bytes, the mapping needs 6"},
      {"inside the data, odd digits", 34, "odd number of hex digits"},
      {"inside the data, even digits", 35, "has 3 data bytes, the mapping needs 6"},
  };
  for (const Cut& cut : cuts) {
    for (bool newline : {false, true}) {
      SCOPED_TRACE(fmt::format("cut {} ({}), {}", cut.where, last.substr(0, cut.length),
                               newline ? "with a newline" : "without a newline"));
      const fs::path log = dir_ / "cut.log";
      std::ofstream(log, std::ios::trunc) << complete << last.substr(0, cut.length) << (newline ? "\n" : "");
      const CommandRun strict = run_command(fmt::format("identify {} --counts-per-unit 1000 --strict", log.string()));
      EXPECT_EQ(strict.exit_code, 2) << strict.err;
      EXPECT_NE(strict.err.find(fmt::format("line {}", line_number)), std::string::npos) << strict.err;
      EXPECT_NE(strict.err.find(cut.strict_what), std::string::npos) << strict.err;
      EXPECT_EQ(std::count(strict.err.begin(), strict.err.end(), '\n'), 1) << "one line: " << strict.err;

      const CommandRun lenient = run_command(fmt::format("identify {} --counts-per-unit 1000 --json", log.string()));
      ASSERT_EQ(lenient.exit_code, 0) << lenient.err;
      EXPECT_NE(lenient.err.find(fmt::format("line {}", line_number)), std::string::npos) << lenient.err;
      const auto j = nlohmann::json::parse(lenient.out);
      ASSERT_EQ(j["modes"].size(), ref["modes"].size());
      EXPECT_EQ(j["modes"][0]["frequency_hz"], ref["modes"][0]["frequency_hz"]);
      EXPECT_EQ(j["modes"][0]["damping_ratio"], ref["modes"][0]["damping_ratio"]);
      EXPECT_EQ(j["windows_used"], ref["windows_used"]);
    }
  }
}

// A fine encoder on a ringing axis: the position changes by about 16 counts per 100 µs while it
// rings, so the TPDO's receive-time jitter is a position error far above the encoder noise.
Machine lively_machine() {
  Machine m;
  m.frequency_hz = 12.0;
  m.damping = 0.02;
  m.counts_per_unit = 100000.0;  // 10 nm counts: a linear encoder
  m.noise_counts = 0.5;
  return m;
}

nlohmann::json identify_json(const fs::path& log, const std::string& extra, int expected_exit, CommandRun* run = nullptr) {
  const CommandRun r = run_command(fmt::format("identify {} --counts-per-unit 100000 --json {}", log.string(), extra));
  if (run) *run = r;
  EXPECT_EQ(r.exit_code, expected_exit) << r.err << r.out.substr(0, 3000);
  return r.out.empty() ? nlohmann::json() : nlohmann::json::parse(r.out);
}

TEST_F(IdentifyCommand, JitteredRepliesAreSampledAtTheirSyncTime) {
  const Machine m = lively_machine();
  const fs::path log = dir_ / "jitter.log";
  Capture c;
  c.latency_lo_s = 60e-6;
  c.latency_hi_s = 200e-6;
  write_candump(log, simulate(m), m.counts_per_unit, 1, c);
  const auto j = identify_json(log, "", 0);
  ASSERT_GE(j["modes"].size(), 1u);
  EXPECT_NEAR(j["modes"][0]["frequency_hz"].get<double>(), m.frequency_hz, 0.002 * m.frequency_hz);
  EXPECT_NEAR(j["modes"][0]["damping_ratio"].get<double>(), m.damping, 0.1 * m.damping);
  EXPECT_EQ(j["time_base"]["mode"], "sync");
  EXPECT_NEAR(j["time_base"]["mean_reply_latency_s"].get<double>(), 130e-6, 10e-6);
  EXPECT_NEAR(j["time_base"]["sync_period_s"].get<double>(), 1e-3, 1e-7);
  // The receive times put the ringing position at the wrong instants: refused.
  const auto receive = identify_json(log, "--time-base receive", 3);
  EXPECT_TRUE(receive["modes"].empty());
}

TEST_F(IdentifyCommand, BatchedTimestampsAreRebuiltFromTheSyncGrid) {
  const Machine m = lively_machine();
  const fs::path log = dir_ / "batched.log";
  Capture c;
  c.batch_s = 1e-3;
  c.latency_lo_s = 300e-6;
  c.latency_hi_s = 900e-6;  // replies in the SYNC's batch or the next one
  write_candump(log, simulate(m), m.counts_per_unit, 1, c);
  const auto j = identify_json(log, "", 0);
  ASSERT_GE(j["modes"].size(), 1u);
  EXPECT_NEAR(j["modes"][0]["frequency_hz"].get<double>(), m.frequency_hz, 0.002 * m.frequency_hz);
  EXPECT_NEAR(j["modes"][0]["damping_ratio"].get<double>(), m.damping, 0.15 * m.damping);
  EXPECT_EQ(j["time_base"]["mode"], "sync-grid");
  EXPECT_TRUE(j["time_base"]["batched_timestamps"].get<bool>());
  identify_json(log, "--time-base receive", 3);
}

// The jittered log of JitteredRepliesAreSampledAtTheirSyncTime without its SYNC frames: the
// TPDO still comes once a millisecond, so its own sequence rebuilds the grid.
TEST_F(IdentifyCommand, WithoutSyncAPeriodicSignalIsPutOnAGridOfItsOwn) {
  const Machine m = lively_machine();
  const fs::path log = dir_ / "no-sync.log";
  Capture c;
  c.latency_lo_s = 60e-6;
  c.latency_hi_s = 200e-6;
  c.sync = false;
  write_candump(log, simulate(m), m.counts_per_unit, 1, c);
  const auto j = identify_json(log, "", 0);
  ASSERT_GE(j["modes"].size(), 1u);
  EXPECT_NEAR(j["modes"][0]["frequency_hz"].get<double>(), m.frequency_hz, 0.002 * m.frequency_hz);
  EXPECT_NEAR(j["modes"][0]["damping_ratio"].get<double>(), m.damping, 0.1 * m.damping);
  EXPECT_EQ(j["time_base"]["mode"], "pdo-grid");
  EXPECT_NEAR(j["time_base"]["pdo_period_s"].get<double>(), 1e-3, 1e-7);
  // Uniform 60-200 µs: σ 40 µs, which the grid took out (its phase follows the mean).
  EXPECT_NEAR(j["time_base"]["receive_minus_grid_std_s"].get<double>(), 40e-6, 8e-6);
  EXPECT_LT(std::abs(j["time_base"]["receive_minus_grid_mean_s"].get<double>()), 10e-6);
  EXPECT_EQ(j["time_base"]["missing_pdos"], 0);
  // On the receive times the same log is refused, as with SYNC.
  const auto receive = identify_json(log, "--time-base receive", 3);
  EXPECT_TRUE(receive["modes"].empty());
  // Asked for explicitly, the same.
  EXPECT_EQ(identify_json(log, "--time-base pdo-grid", 0)["time_base"]["mode"], "pdo-grid");
  // 10 % of the frames lost: still periodic; each gap is counted in periods from the start.
  const fs::path lossy = dir_ / "lossy.log";
  const fs::path irregular = dir_ / "irregular.log";
  {
    std::ifstream in(log);
    std::ofstream out_lossy(lossy), out_irregular(irregular);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::string line;
    while (std::getline(in, line)) {
      if (line.find(" 181#") == std::string::npos) {
        out_lossy << line << '\n';
        out_irregular << line << '\n';
        continue;
      }
      if (u(rng) < 0.9) out_lossy << line << '\n';
      // Sent at any instant of the 1 ms (a TPDO on change, an event timer on another clock).
      const double t = std::stod(line.substr(1)) + 0.9e-3 * u(rng);
      out_irregular << fmt::format("({:.6f})", t) << line.substr(line.find(')') + 1) << '\n';
    }
  }
  const auto l = identify_json(lossy, "", 0);
  EXPECT_EQ(l["time_base"]["mode"], "pdo-grid");
  EXPECT_NEAR(l["time_base"]["pdo_period_s"].get<double>(), 1e-3, 1e-7);
  EXPECT_EQ(l["time_base"]["grid_restarts"], 0);
  ASSERT_GE(l["modes"].size(), 1u);
  EXPECT_NEAR(l["modes"][0]["frequency_hz"].get<double>(), m.frequency_hz, 0.002 * m.frequency_hz);
  // Where the signal is not periodic, receive times, and why.
  const auto r = identify_json(irregular, "", 3);
  EXPECT_EQ(r["time_base"]["mode"], "receive");
  EXPECT_NE(r["time_base"]["why"].get<std::string>().find("not periodic"), std::string::npos) << r["time_base"];
}

TEST_F(IdentifyCommand, ALogOfTwoBusesNeedsTheInterface) {
  const Machine m;
  const fs::path log = dir_ / "two-buses.log";
  Capture c;
  c.interfaces = {"can0", "can1"};
  write_candump(log, simulate(m), m.counts_per_unit, 1, c);
  CommandRun r = run_command(fmt::format("identify {}", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("node 1 appears on 2 interfaces (can0, can1): choose one with --interface"), std::string::npos) << r.err;
  r = run_command(fmt::format("identify {} --interface can1 --counts-per-unit 1000 --json", log.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j["modes"][0]["frequency_hz"].get<double>(), m.frequency_hz, 0.01);
  r = run_command(fmt::format("identify {} --interface can7", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--interface can7: not in"), std::string::npos) << r.err;
}

TEST_F(IdentifyCommand, CandumpScreenOutputIsNamedAsTheWrongFormat) {
  const fs::path log = dir_ / "screen.log";
  std::ofstream(log) << "  can0  080   [0]\n  can0  181   [6]  37 00 10 27 00 00\n";
  const CommandRun r = run_command(fmt::format("identify {}", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no line is a candump log line"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("candump -l"), std::string::npos) << r.err;
}

TEST_F(IdentifyCommand, BadTimeBaseFlagsAreNamed) {
  const Machine m;
  const fs::path log = dir_ / "machine.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  CommandRun r = run_command(fmt::format("identify {} --time-base grid", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--time-base must be auto, receive, sync, sync-grid or pdo-grid, got 'grid'"), std::string::npos) << r.err;
  r = run_command(fmt::format("identify {} --sample-offset-s 5", log.string()));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--sample-offset-s must be within"), std::string::npos) << r.err;
}

CommandRun run_argv(std::vector<std::string> args) {
  args.insert(args.begin(), AUTOSHAPER_BINARY);
  const autoshaper::tools::ProcessRun r = autoshaper::tools::run_process(args);
  return {r.started ? r.exit_code : -1, r.out, r.err};
}

// Issue 15 row 2: a plot name went into a gnuplot double-quoted string (gnuplot runs
// backquotes there) and the command line through sh -c. Names with a backquote, a newline or
// a quote are now only ever a file system name.
TEST_F(IdentifyCommand, PlotNamesAndTitlesAreNeverRunAsCode) {
  // The commands would run in the current folder: the marker's name has no '/'.
  const std::string mark = fmt::format("autoshaper-pwned-{}", ::getpid());
  const fs::path marker = fs::current_path() / mark;
  for (const std::string name :
       {"a`touch " + mark + "`.png", "b\nset output '" + mark + "'\n.png", "c'\"$(touch " + mark + ").svg"}) {
    const fs::path out = dir_ / name;
    const CommandRun r = run_argv({"sensitivity", "--frequency-hz", "1", "--damping", "0.2", "--plot", out.string()});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(fs::exists(out)) << name;
    EXPECT_FALSE(fs::exists(marker)) << name;
  }
  // TMPDIR reached sh -c too.
  const std::vector<std::string> argv{"env", "TMPDIR=/tmp/`touch " + mark + "`", AUTOSHAPER_BINARY,
                                      "sensitivity", "--frequency-hz", "1", "--damping", "0.2",
                                      "--plot", (dir_ / "tmpdir.png").string()};
  const autoshaper::tools::ProcessRun r = autoshaper::tools::run_process(argv);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(marker));
  // No half file and no leftover temporary beside a name gnuplot cannot be asked to write.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 4);
}

// Issue 15 row 5: a CSV line without an end (/dev/zero, a sparse file) grew the memory
// without bound in std::getline; now the header is refused at its length.
TEST_F(IdentifyCommand, AnEndlessCsvLineIsRefusedInBoundedMemory) {
  CommandRun r = run_argv({"identify", "/dev/zero", "--format", "csv"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line 1: no end of line within 1048576 bytes"), std::string::npos) << r.err;
  const fs::path csv = dir_ / "long.csv";
  {
    std::ofstream out(csv);
    out << "time_s,target,measured\n" << std::string(3 << 20, '0');
  }
  r = run_argv({"identify", csv.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line 2: no end of line within 1048576 bytes"), std::string::npos) << r.err;
  {
    std::ofstream out(csv);
    out << std::string(5000, 'x') << "\n";
  }
  r = run_argv({"identify", csv.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line 1: the header is longer than 4096 bytes"), std::string::npos) << r.err;
  {
    std::ofstream out(csv);
    out << "time_s,target,measured\n" << std::string(5000, '1') << "\n";
  }
  r = run_argv({"identify", csv.string(), "--strict"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("line 2: longer than 4096 bytes"), std::string::npos) << r.err;
}

// Issue 15 row 6: "-4" went through stoul (wrapping, reading before the frame's data) and a
// COB-ID above 32 bits was truncated to 0x183.
TEST_F(IdentifyCommand, SignalSpecsAreParsedStrictly) {
  const Machine m;
  const fs::path log = dir_ / "machine.log";
  write_candump(log, simulate(m), m.counts_per_unit);
  CommandRun r = run_argv({"identify", log.string(), "--signal", "183:-4:i32"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--signal '183:-4:i32': byte offset '-4' must be a decimal number 0 to 7"), std::string::npos)
      << r.err;
  r = run_argv({"identify", log.string(), "--signal", "100000183:2:i32"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("COB-ID '100000183' must be hexadecimal digits 0 to 7FF"), std::string::npos) << r.err;
  r = run_argv({"identify", log.string(), "--signal", " 183:2:i32"});
  EXPECT_EQ(r.exit_code, 2);
}

// Issue 15 rows 8 and 10: control bytes from a file reach the terminal escaped; a directory,
// a header-only CSV, short RPDO1s and an infinite frequency get a message that says so.
TEST_F(IdentifyCommand, MessagesAreEscapedAndSayWhatIsWrong) {
  const fs::path csv = dir_ / "esc.csv";
  std::ofstream(csv) << "time_s,\x1b]0;owned\x07target\n1,2\n";
  CommandRun r = run_argv({"identify", csv.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.find('\x1b'), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\x07'), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("\\x1b]0;owned\\x07"), std::string::npos) << r.err;

  r = run_argv({"identify", dir_.string(), "--format", "csv"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is a directory, not a recording"), std::string::npos) << r.err;

  const fs::path header = dir_ / "header.csv";
  std::ofstream(header) << "time_s,target,measured\n";
  r = run_argv({"identify", header.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no data rows after the header (the file holds only its header)"), std::string::npos) << r.err;

  const fs::path shortpdo = dir_ / "short.log";
  std::ofstream(shortpdo) << "(1.000000) can0 201#0F000000\n(1.001000) can0 181#0000000000000000\n";
  r = run_argv({"identify", shortpdo.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("frames were too short for their mapping (first at line 1"), std::string::npos) << r.err;

  r = run_argv({"identify", header.string(), "--min-frequency-hz", "inf"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--min-frequency-hz must be finite and > 0, got inf"), std::string::npos) << r.err;
}

// Issue 15 row 9: a rest whose timestamps stand still held every sample in one window (52 MB
// for a 66 MB log); 100k short moves kept every rejection (15 MB of JSON). Now a window is cut
// at 100,000 samples, and the details of the first 100 rejections are kept, all counted.
TEST_F(IdentifyCommand, ALongRestIsCutAndOnlyTheFirstRejectionsAreListed) {
  const fs::path still = dir_ / "still.csv";
  {
    std::ofstream out(still);
    out << "time_s,target,measured\n0,0,0\n0.001,1,1\n";
    for (int k = 0; k < 150'000; ++k) out << "0.5,1," << 1.0 + 1e-3 * (k % 5) << "\n";
  }
  CommandRun r = run_argv({"identify", still.string(), "--json"});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["windows_cut"], 1) << r.out;
  bool said = false;
  for (const auto& note : j["notes"]) said |= note.get<std::string>().find("cut to its first 100000 samples") != std::string::npos;
  EXPECT_TRUE(said) << j["notes"].dump();

  // 3000 moves whose rests (50 ms) are too short to use.
  const fs::path shorts = dir_ / "shorts.csv";
  {
    std::ofstream out(shorts);
    out << "time_s,target,measured\n";
    for (int k = 0; k < 3000 * 50; ++k) {
      const int level = (k / 50) % 2;
      out << fmt::format("{:.3f},{},{}\n", k * 1e-3, level, level);
    }
  }
  r = run_argv({"identify", shorts.string(), "--json"});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["windows_rejected"].size(), 100u);
  EXPECT_EQ(j["windows_rejected_count"], 2999);
  EXPECT_EQ(j["windows_rejected_left_out"], 2899);
  EXPECT_EQ(j["windows_rejected_by_reason"]["too_short"], 2999);
  EXPECT_LT(r.out.size(), 40'000u);  // every rejection listed: about 415 kB
  r = run_argv({"identify", shorts.string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_LE(std::count(r.out.begin(), r.out.end(), '\n'), 30) << r.out;
  EXPECT_NE(r.out.find("and 2979 more rejected decays (2999 in all: 2999 too_short)"), std::string::npos) << r.out;
}

// Issue 15 row 11: `design --numeric` with modes far apart ran Ceres on overflowing residuals
// (1046 lines of its log on stderr, absurd amplitudes); sensitivity --json printed null for C
// and S with exit 0.
TEST(DesignCommand, FarApartModesAreRefusedAndTheSolverIsQuietUnlessVerbose) {
  CommandRun r = run_argv({"design", "--numeric", "--constraints", "zero-derivatives:1,0.05,1", "--constraints",
                           "zero-derivatives:10000,0.05,1", "--json"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_EQ(r.err,
            "autoshaper design: --numeric: the modes at 1 Hz and 10000 Hz are 1e+04 times apart, more than the "
            "100 one numerical design can resolve (the e^(ζωt) weights of the fast mode over the slow mode's "
            "duration overflow): design a shaper for each and convolve them\n");
  // Within the spread but infeasible: Ceres gives up with warnings, shown only with --verbose.
  const std::vector<std::string> hard{"design", "--numeric", "--constraints", "zero-derivatives:1,0.9,1",
                                      "--constraints", "zero-derivatives:100,0.9,2"};
  r = run_argv(hard);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("the constraints could not be met"), std::string::npos) << r.err;
  std::vector<std::string> verbose = hard;
  verbose.insert(verbose.begin() + 1, "--verbose");
  r = run_argv(verbose);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_GT(std::count(r.err.begin(), r.err.end(), '\n'), 5) << r.err;

  r = run_argv({"sensitivity", "--frequency-hz", "1", "--damping", "0.5", "--plant-damping", "0.99", "--to-ratio",
                "100", "--shaper", "zvd", "--json"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out.find("null"), std::string::npos);
  EXPECT_NE(r.err.find("zvd: C and S (the e^(ζωt)-weighted sums of (3)-(4)) overflow at frequency ratio"),
            std::string::npos) << r.err;
  r = run_argv({"sensitivity", "--frequency-hz", "1", "--damping", "0.5", "--plant-damping", "0.99", "--to-ratio",
                "100", "--shaper", "zvd"});
  EXPECT_EQ(r.exit_code, 0) << r.err;  // the table shows V only, finite
  r = run_argv({"sensitivity", "--frequency-hz", "1", "--damping", "0.5", "--plant-damping", "0.99", "--to-ratio",
                "50", "--shaper", "zvd", "--json"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("null"), std::string::npos);
}

}  // namespace
