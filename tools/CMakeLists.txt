# Support shared by the subcommands: plots, reports.
add_library(autoshaper_tools_support STATIC support/src/plot.cpp support/src/report.cpp)
add_library(autoshaper::tools_support ALIAS autoshaper_tools_support)
target_include_directories(autoshaper_tools_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support/include)
target_link_libraries(autoshaper_tools_support PUBLIC autoshaper::shaping nlohmann_json::nlohmann_json fmt::fmt)
autoshaper_defaults(autoshaper_tools_support)

# The `autoshaper` command: one source file per subcommand.
add_executable(autoshaper
  autoshaper/main.cpp
  autoshaper/design_command.cpp
  autoshaper/sensitivity_command.cpp
  autoshaper/identify_command.cpp)
target_link_libraries(autoshaper PRIVATE autoshaper::tools_support autoshaper::identification
  autoshaper::can_io CLI11::CLI11)
autoshaper_defaults(autoshaper)
