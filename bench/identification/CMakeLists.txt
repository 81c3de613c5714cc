autoshaper_bench(bench_identification
  SOURCES
    bench_identification.cpp
    ../../tests/identification/synth.cpp
  LIBS autoshaper::identification)
target_include_directories(bench_identification PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../../tests/identification)
