// The subcommands of `autoshaper`. Each registers its options on `app` and, when it is the
// one chosen, sets `run` to the function that does the work and returns the exit code.
#pragma once

#include <functional>
#include <stdexcept>
#include <string>

#include <CLI/CLI.hpp>

#include "autoshaper/shaping/shaper.hpp"
#include "values.hpp"

namespace autoshaper::cli {

using Runner = std::function<int()>;

void add_design_command(CLI::App& app, Runner& run);
void add_sensitivity_command(CLI::App& app, Runner& run);
void add_identify_command(CLI::App& app, Runner& run);
void add_demo_command(CLI::App& app, Runner& run);
void add_host_command(CLI::App& app, Runner& run);
void add_virtual_axis_command(CLI::App& app, Runner& run);
void add_soak_command(CLI::App& app, Runner& run);
void add_scenario_command(CLI::App& app, Runner& run);

}  // namespace autoshaper::cli
