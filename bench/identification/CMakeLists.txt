autoshaper_bench(bench_identification
  SOURCES
    bench_identification.cpp
    ../../tests/identification/synth.cpp
  LIBS autoshaper::identification)
target_include_directories(bench_identification PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../../tests/identification)

# The scenario library through `autoshaper identify` (a plain table by default; Google
# Benchmark of the log generation with --benchmark_* flags, as scripts/bench runs it).
autoshaper_bench(bench_scenarios
  SOURCES bench_scenarios.cpp
  LIBS autoshaper::scenarios autoshaper::tools_support nlohmann_json::nlohmann_json fmt::fmt)
target_compile_definitions(bench_scenarios PRIVATE AUTOSHAPER_BINARY="$<TARGET_FILE:autoshaper>")
add_dependencies(bench_scenarios autoshaper)
