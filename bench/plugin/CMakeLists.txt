autoshaper_bench(bench_plugin SOURCES bench_plugin.cpp LIBS autoshaper::plugin_core)

# Real-time latency in the reference host (plain main, takes real time: scripts/bench latency).
add_library(bench_timing_shim MODULE timing_shim.cpp)
target_include_directories(bench_timing_shim PRIVATE ${PROJECT_SOURCE_DIR}/plugin/include)
target_link_libraries(bench_timing_shim PRIVATE ${CMAKE_DL_LIBS})
autoshaper_defaults(bench_timing_shim)
add_executable(bench_latency bench_latency.cpp)
target_link_libraries(bench_latency PRIVATE autoshaper::host ${CMAKE_DL_LIBS})
target_compile_definitions(bench_latency PRIVATE
  AUTOSHAPER_PLUGIN_PATH="$<TARGET_FILE:autoshaper_plugin>"
  AUTOSHAPER_TIMING_SHIM_PATH="$<TARGET_FILE:bench_timing_shim>")
add_dependencies(bench_latency autoshaper_plugin bench_timing_shim)
autoshaper_defaults(bench_latency)
