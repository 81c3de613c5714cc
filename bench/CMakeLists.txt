# autoshaper_bench(name SOURCES ... LIBS ...)
function(autoshaper_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} benchmark::benchmark)
  autoshaper_defaults(${name})
endfunction()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_shaping.cpp)
  autoshaper_bench(bench_shaping SOURCES bench_shaping.cpp LIBS autoshaper::shaping)
endif()
autoshaper_bench(bench_numerical_design SOURCES bench_numerical_design.cpp LIBS autoshaper::shaping)
autoshaper_bench(bench_shortest_design SOURCES bench_shortest_design.cpp LIBS autoshaper::shaping)
foreach(module identification can_io plugin)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

# The TSC rate, for bench/linuxcnc/hal_bench.py (the HAL module's cost inside halrun).
add_executable(bench_tsc_hz linuxcnc/tsc_hz.cpp)
autoshaper_defaults(bench_tsc_hz)

# Writes shaping/src/design_table.inc (the redesign's warm starts): run by hand, offline.
add_executable(gen_design_table gen_design_table.cpp)
target_link_libraries(gen_design_table PRIVATE autoshaper::shaping)
autoshaper_defaults(gen_design_table)
