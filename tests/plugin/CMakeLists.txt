autoshaper_test(plugin_closed_loop_test
  SOURCES closed_loop_test.cpp
  LIBS autoshaper::plugin_core
  LABELS plugin
  CONCURRENCY "ClosedLoop.RunsWithTheWorkerThread")
autoshaper_test(plugin_axis_rt_test
  SOURCES axis_rt_test.cpp
  LIBS autoshaper::plugin_core autoshaper::test_allocation_counter
  LABELS plugin
  CONCURRENCY "AxisRt.ProcessAllocatesNothingOverManyCyclesWithSwaps")
autoshaper_test(plugin_abi_test
  SOURCES abi_test.cpp
  LIBS ${CMAKE_DL_LIBS} autoshaper::tools_support
  LABELS plugin)
target_include_directories(plugin_abi_test PRIVATE ${PROJECT_SOURCE_DIR}/plugin/include)
target_compile_definitions(plugin_abi_test PRIVATE
  AUTOSHAPER_PLUGIN_PATH="$<TARGET_FILE:autoshaper_plugin>")
add_dependencies(plugin_abi_test autoshaper_plugin)
autoshaper_test(plugin_config_test
  SOURCES config_test.cpp
  LIBS autoshaper::plugin_core
  LABELS plugin)
autoshaper_test(plugin_redesign_test
  SOURCES redesign_test.cpp
  LIBS autoshaper::plugin_core
  LABELS plugin)

# Fault campaign (issue 5): measurement and plant faults, a configuration that changes while
# running (through the C ABI).
autoshaper_test(plugin_measurement_faults_test
  SOURCES measurement_faults_test.cpp
  LIBS autoshaper::plugin_core autoshaper::sim
  LABELS faults)
# Both run the plugin's worker against process() through the C ABI (one with commands from a
# third thread): also under ThreadSanitizer.
autoshaper_test(plugin_config_change_test
  SOURCES config_change_test.cpp
  LIBS autoshaper::sim ${CMAKE_DL_LIBS} nlohmann_json::nlohmann_json Threads::Threads
  LABELS faults
  CONCURRENCY "ConfigChange.*")
target_include_directories(plugin_config_change_test PRIVATE ${PROJECT_SOURCE_DIR}/plugin/include)
target_compile_definitions(plugin_config_change_test PRIVATE
  AUTOSHAPER_PLUGIN_PATH="$<TARGET_FILE:autoshaper_plugin>")
add_dependencies(plugin_config_change_test autoshaper_plugin)
# Threads against each other (ring, swaps, reclamation, the plugin through its C ABI): all of
# it is labelled `concurrency` and also runs under ThreadSanitizer (scripts/build tsan).
autoshaper_test(plugin_concurrency_test
  SOURCES concurrency_test.cpp
  LIBS autoshaper::plugin_core ${CMAKE_DL_LIBS}
  LABELS plugin CONCURRENCY "*")
target_compile_definitions(plugin_concurrency_test PRIVATE
  AUTOSHAPER_PLUGIN_PATH="$<TARGET_FILE:autoshaper_plugin>")
add_dependencies(plugin_concurrency_test autoshaper_plugin)
