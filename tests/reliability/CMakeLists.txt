# Reliability (issue 5): the bus fault campaign and the soak, over the in-process bus with the
# real plugin. They fail (never skip) where the plugin is not built.
autoshaper_test(reliability_bus_fault_tests
  SOURCES bus_fault_test.cpp
  LIBS autoshaper::host
  LABELS faults)

# The soak: one hour of simulated time in the release flavour; under the sanitizers a short
# run of the same code (5 simulated minutes) so that LeakSanitizer sees it.
add_executable(reliability_soak_tests soak_test.cpp)
target_link_libraries(reliability_soak_tests PRIVATE autoshaper::host GTest::gtest GTest::gtest_main)
autoshaper_defaults(reliability_soak_tests)
if(AUTOSHAPER_SANITIZE)
  target_compile_definitions(reliability_soak_tests PRIVATE AUTOSHAPER_SOAK_MINUTES=5)
  set(_soak_labels faults)
else()
  target_compile_definitions(reliability_soak_tests PRIVATE AUTOSHAPER_SOAK_MINUTES=60)
  set(_soak_labels soak)
endif()
gtest_discover_tests(reliability_soak_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${_soak_labels}" TIMEOUT 900)

foreach(t reliability_bus_fault_tests reliability_soak_tests)
  if(TARGET autoshaper_plugin)
    target_compile_definitions(${t} PRIVATE AUTOSHAPER_REAL_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
    add_dependencies(${t} autoshaper_plugin)
  endif()
endforeach()
