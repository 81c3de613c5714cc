// autoshaper scenario: writes the candump log of a named realistic scenario (servo axis with
// closed-loop modes, friction, backlash, bus timing, capture effects) and its ground truth.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>

#include <fmt/format.h>

#include "autoshaper/scenarios/scenario.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

struct ScenarioOptions {
  std::string name;
  bool list = false;
  std::uint64_t seed = 1;
  std::string out;
  std::string truth_json;
};

std::string known_names() {
  std::string names;
  for (const auto& s : scenarios::scenario_list())
    names += fmt::format("{}{}", names.empty() ? "" : ", ", s.name);
  return names;
}

int run_scenario(const ScenarioOptions& o) {
  if (o.list) {
    if (!o.name.empty() || !o.out.empty() || !o.truth_json.empty()) {
      throw UsageError("--list takes no scenario name, --out or --truth-json");
    }
    std::size_t width = 0;
    for (const auto& s : scenarios::scenario_list()) width = std::max(width, s.name.size());
    for (const auto& s : scenarios::scenario_list()) {
      std::printf("%-*s  %s\n", static_cast<int>(width), std::string(s.name).c_str(),
                  std::string(s.description).c_str());
    }
    return tools::kExitOk;
  }
  if (o.name.empty()) throw UsageError("give a scenario NAME (or --list); known: " + known_names());
  if (o.out.empty()) throw UsageError("--out FILE.log is required");
  const std::optional<scenarios::Scenario> s = scenarios::make_scenario(o.name, o.seed);
  if (!s) throw UsageError(fmt::format("unknown scenario '{}'; known: {}", o.name, known_names()));

  // The truth first: it is quick, and a bad path for it should not cost the log's time.
  const scenarios::ScenarioTruth truth = scenarios::compute_truth(*s);
  std::ofstream log(o.out, std::ios::binary | std::ios::trunc);
  if (!log)
    throw UsageError(fmt::format("--out: cannot write '{}': {}", o.out, std::strerror(errno)));
  std::ofstream truth_file;
  if (!o.truth_json.empty()) {
    truth_file.open(o.truth_json, std::ios::trunc);
    if (!truth_file)
      throw UsageError(
          fmt::format("--truth-json: cannot write '{}': {}", o.truth_json, std::strerror(errno)));
  }
  const scenarios::GenerationStats st = scenarios::write_candump(*s, log);
  log.flush();
  if (!log) throw std::runtime_error(fmt::format("writing '{}' failed", o.out));
  if (truth_file.is_open()) {
    truth_file << scenarios::to_json(truth).dump(2) << '\n';
    if (!truth_file) throw std::runtime_error(fmt::format("writing '{}' failed", o.truth_json));
  }
  std::fprintf(
      stderr,
      "%s (seed %llu): %.1f s, %llu SYNC cycles, %llu lines written, %llu frames lost -> %s\n",
      s->name.c_str(), static_cast<unsigned long long>(o.seed), st.duration_s,
      static_cast<unsigned long long>(st.sync_cycles),
      static_cast<unsigned long long>(st.lines_written),
      static_cast<unsigned long long>(st.frames_lost), o.out.c_str());
  return tools::kExitOk;
}

}  // namespace

void add_scenario_command(CLI::App& app, Runner& run) {
  auto o = std::make_shared<ScenarioOptions>();
  CLI::App* cmd = app.add_subcommand(
      "scenario", "Write the candump log and ground truth of a realistic test scenario");
  cmd->add_option("NAME", o->name, "Scenario name (see --list)");
  cmd->add_flag("--list", o->list, "Print the scenario names and descriptions");
  cmd->add_option("--seed", o->seed,
                  "Seed of the scenario's randomness (noise, jitter, loss, random targets)")
      ->check(CLI::Validator(
          [](std::string& v) {
            return !v.empty() && v.find_first_not_of("0123456789") == std::string::npos
                       ? std::string()
                       : "must be a non-negative integer, got '" + v + "'";
          },
          "UINT64"))
      ->capture_default_str();
  cmd->add_option("--out", o->out, "The candump log to write (.log)");
  cmd->add_option("--truth-json", o->truth_json,
                  "Also write the ground truth as JSON to this file");
  cmd->callback([&run, o] { run = [o] { return run_scenario(*o); }; });
}

}  // namespace autoshaper::cli
