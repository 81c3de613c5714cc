# The plugin: an internal library with the tuning loop (tests link it directly) and the shared
# library the host loads, whose only exported symbol is autoshaper_plugin_entry.
add_library(autoshaper_plugin_core STATIC
  src/config.cpp
  src/axis_rt.cpp
  src/redesign.cpp
  src/event_log.cpp
  src/tuner.cpp
  src/instance.cpp)
add_library(autoshaper::plugin_core ALIAS autoshaper_plugin_core)
target_include_directories(autoshaper_plugin_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(autoshaper_plugin_core
  PUBLIC autoshaper::shaping autoshaper::identification nlohmann_json::nlohmann_json fmt::fmt
         Threads::Threads)
autoshaper_defaults(autoshaper_plugin_core)

add_library(autoshaper_plugin SHARED src/abi.cpp)
add_library(autoshaper::plugin ALIAS autoshaper_plugin)
set_target_properties(autoshaper_plugin PROPERTIES OUTPUT_NAME autoshaper_plugin
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map)
target_compile_definitions(autoshaper_plugin PRIVATE AUTOSHAPER_BUILDING_PLUGIN
  AUTOSHAPER_PLUGIN_VERSION="${PROJECT_VERSION}")
target_include_directories(autoshaper_plugin PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(autoshaper_plugin PRIVATE autoshaper::plugin_core)
target_link_options(autoshaper_plugin PRIVATE
  "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map"
  "LINKER:--exclude-libs,ALL" "LINKER:--no-undefined")
autoshaper_defaults(autoshaper_plugin)
