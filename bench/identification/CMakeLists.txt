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

# Issue 11's "|z| < 2 for 95 ± 3 %" on the cheapest scenario that showed it failing, 20 seeds
# (about 10 s): exits 1 when less than 85 % of the 40 z-scores are within ±2 (20 % before the
# servo tail was modelled and the windows' scatter widened σ; 92 % after). 85 % leaves room for
# chance (2σ below 95 % for 40 z-scores is 88 %).
if(AUTOSHAPER_BUILD_TESTS)
  add_test(NAME ScenarioCoverage.CleanBaseline
           COMMAND bench_scenarios --seeds 20 --scenario clean-baseline --min-coverage 0.85)
  set_tests_properties(ScenarioCoverage.CleanBaseline PROPERTIES LABELS "identification;sim")
endif()
