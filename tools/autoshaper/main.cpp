// autoshaper: design, analyse and identify input shapers for CAN servo axes.
#include <cstdio>
#include <exception>

#include <fmt/format.h>
#include <glog/logging.h>

#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

int main(int argc, char** argv) {
  using namespace autoshaper;
  CLI::App app{
      "autoshaper: input shapers for CAN servo axes.\n"
      "Exit codes: 0 ok, 1 internal or environment error, 2 bad flag, value or input,\n"
      "3 no confident estimate (identify), 4 a fault stopped the axes (host)."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "autoshaper 0.1.0");
  // Ceres writes its warnings (a thousand lines for one hard design) through glog to stderr:
  // shown only when asked for.
  bool verbose = false;
  app.add_flag("--verbose", verbose, "Show the numerical solver's (Ceres) log on stderr");
  app.fallthrough();
  cli::Runner run;
  cli::add_design_command(app, run);
  cli::add_sensitivity_command(app, run);
  cli::add_identify_command(app, run);
  cli::add_host_command(app, run);
  cli::add_virtual_axis_command(app, run);
  cli::add_demo_command(app, run);
  cli::add_soak_command(app, run);
  cli::add_scenario_command(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "autoshaper: %s\nRun 'autoshaper --help' or 'autoshaper COMMAND --help'.\n",
                 tools::printable(e.what()).c_str());
    return tools::kExitBadInput;
  }
  FLAGS_minloglevel = verbose ? google::GLOG_INFO : google::GLOG_FATAL;
  const std::string command = app.get_subcommands().empty() ? "" : app.get_subcommands().front()->get_name();
  try {
    return run();
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "autoshaper %s: %s\n", command.c_str(), tools::printable(e.what()).c_str());
    return tools::kExitBadInput;
  } catch (const host::HostError& e) {
    // A refused plugin, configuration or program: the user's to fix.
    std::fprintf(stderr, "autoshaper %s: %s\n", command.c_str(), tools::printable(e.what()).c_str());
    return tools::kExitBadInput;
  } catch (const shaping::InvalidArgument& e) {
    std::fprintf(stderr, "autoshaper %s: %s\n", command.c_str(), tools::printable(e.what()).c_str());
    return tools::kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "autoshaper %s: %s\n", command.c_str(), tools::printable(e.what()).c_str());
    return tools::kExitInternal;
  }
}
