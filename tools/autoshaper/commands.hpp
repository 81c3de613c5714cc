// The subcommands of `autoshaper`. Each registers its options on `app` and, when it is the
// one chosen, sets `run` to the function that does the work and returns the exit code.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>

#include <CLI/CLI.hpp>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::cli {

using Runner = std::function<int()>;

// A flag or value the user got wrong; main prints "autoshaper <command>: <message>" and
// exits with kExitBadInput.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Checks that a flag's value is finite (and in range); the message names the flag.
double require_finite(const std::string& flag, double value);
double require_positive(const std::string& flag, double value);
double require_damping(const std::string& flag, double value);
// A sample period (> 0) shorter than half the period of `mode` (Nyquist), else UsageError.
double require_sampled(const std::string& flag, double period_s, const shaping::Mode& mode);

void add_design_command(CLI::App& app, Runner& run);
void add_sensitivity_command(CLI::App& app, Runner& run);
void add_identify_command(CLI::App& app, Runner& run);
void add_demo_command(CLI::App& app, Runner& run);
void add_host_command(CLI::App& app, Runner& run);
void add_virtual_axis_command(CLI::App& app, Runner& run);
void add_soak_command(CLI::App& app, Runner& run);
void add_scenario_command(CLI::App& app, Runner& run);

}  // namespace autoshaper::cli
