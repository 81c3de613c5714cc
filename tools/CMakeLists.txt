# Support shared by the subcommands: plots, reports.
add_library(autoshaper_tools_support STATIC support/src/plot.cpp support/src/process.cpp support/src/report.cpp)
add_library(autoshaper::tools_support ALIAS autoshaper_tools_support)
target_include_directories(autoshaper_tools_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support/include)
target_link_libraries(autoshaper_tools_support PUBLIC autoshaper::shaping nlohmann_json::nlohmann_json fmt::fmt)
autoshaper_defaults(autoshaper_tools_support)

# The reference host, the virtual axis and the demo scenario (tests link it directly).
add_library(autoshaper_host STATIC
  host/src/config.cpp
  host/src/demo.cpp
  host/src/fault_scenario.cpp
  host/src/host_cycle.cpp
  host/src/host_run.cpp
  host/src/lockstep_channel.cpp
  host/src/plugin_library.cpp
  host/src/private_file.cpp
  host/src/realtime.cpp
  host/src/run_report.cpp
  host/src/virtual_axis.cpp)
add_library(autoshaper::host ALIAS autoshaper_host)
target_include_directories(autoshaper_host PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/host/include
  ${PROJECT_SOURCE_DIR}/plugin/include)
target_link_libraries(autoshaper_host PUBLIC autoshaper::sim autoshaper::scenarios autoshaper::can_io autoshaper::shaping
  nlohmann_json::nlohmann_json fmt::fmt Threads::Threads ${CMAKE_DL_LIBS})
autoshaper_defaults(autoshaper_host)

# The flag values that are more than a number (--signal, --constraints) and the numeric
# checks: apart so that the fuzz target fuzz_cli_values links them.
add_library(autoshaper_cli_values STATIC autoshaper/values.cpp)
add_library(autoshaper::cli_values ALIAS autoshaper_cli_values)
target_include_directories(autoshaper_cli_values PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/autoshaper)
target_link_libraries(autoshaper_cli_values PUBLIC autoshaper::shaping autoshaper::can_io fmt::fmt)
autoshaper_defaults(autoshaper_cli_values)

# The `autoshaper` command: one source file per subcommand.
add_executable(autoshaper
  autoshaper/main.cpp
  autoshaper/design_command.cpp
  autoshaper/sensitivity_command.cpp
  autoshaper/identify_command.cpp
  autoshaper/demo_command.cpp
  autoshaper/host_command.cpp
  autoshaper/virtual_axis_command.cpp
  autoshaper/soak_command.cpp
  autoshaper/scenario_command.cpp)
# glog: Ceres logs through it to stderr; main keeps it quiet unless --verbose.
target_link_libraries(autoshaper PRIVATE autoshaper::tools_support autoshaper::identification
  autoshaper::can_io autoshaper::host autoshaper::scenarios autoshaper::cli_values CLI11::CLI11 glog::glog)
# Where the demo finds the plugin by default: the build tree's library.
if(TARGET autoshaper_plugin)
  target_compile_definitions(autoshaper PRIVATE
    AUTOSHAPER_DEFAULT_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
  add_dependencies(autoshaper autoshaper_plugin)
endif()
autoshaper_defaults(autoshaper)
