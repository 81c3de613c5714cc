# Host tests: plugin loading against test doubles, configuration and program parsing, the
# host cycle and the virtual axes over the in-process bus.
set(_fake_variants passthrough=1 wrong_abi=2 lying_table=3 no_entry=4)
set(_fake_defs "")
foreach(v ${_fake_variants})
  string(REPLACE "=" ";" kv ${v})
  list(GET kv 0 name)
  list(GET kv 1 number)
  add_library(fake_plugin_${name} MODULE fake_plugin.cpp)
  target_compile_definitions(fake_plugin_${name} PRIVATE FAKE_VARIANT=${number})
  target_include_directories(fake_plugin_${name} PRIVATE ${PROJECT_SOURCE_DIR}/plugin/include)
  target_link_libraries(fake_plugin_${name} PRIVATE nlohmann_json::nlohmann_json)
  autoshaper_defaults(fake_plugin_${name})
  string(TOUPPER ${name} upper)
  list(APPEND _fake_defs "FAKE_PLUGIN_${upper}=\"$<TARGET_FILE:fake_plugin_${name}>\"")
endforeach()

autoshaper_test(host_tests
  SOURCES
    plugin_library_test.cpp
    config_test.cpp
    host_cycle_test.cpp
    host_run_test.cpp
    run_report_test.cpp
  LIBS autoshaper::host autoshaper::test_allocation_counter
  LABELS host)
target_compile_definitions(host_tests PRIVATE ${_fake_defs}
  AUTOSHAPER_VIRTUAL_AXIS_EDS="${PROJECT_SOURCE_DIR}/tools/host/data/autoshaper-virtual-axis.eds"
  AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS="${PROJECT_SOURCE_DIR}/tests/host/data/cia402-default-drive.eds")
if(TARGET autoshaper_plugin)
  target_compile_definitions(host_tests PRIVATE AUTOSHAPER_REAL_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
  add_dependencies(host_tests autoshaper_plugin)
endif()
foreach(v ${_fake_variants})
  string(REPLACE "=" ";" kv ${v})
  list(GET kv 0 name)
  add_dependencies(host_tests fake_plugin_${name})
endforeach()

# The acceptance scenario with the real plugin (fails where it is not built).
autoshaper_test(demo_acceptance_tests
  SOURCES demo_acceptance_test.cpp late_bus_test.cpp realistic_demo_test.cpp
  LIBS autoshaper::host
  LABELS "host;acceptance")
target_compile_definitions(demo_acceptance_tests PRIVATE ${_fake_defs})
if(TARGET autoshaper_plugin)
  target_compile_definitions(demo_acceptance_tests PRIVATE
    AUTOSHAPER_REAL_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
  add_dependencies(demo_acceptance_tests autoshaper_plugin)
endif()

# The same scenario over real vcan (SocketCAN), short: run in the VM.
add_executable(demo_vcan_tests demo_vcan_test.cpp)
target_link_libraries(demo_vcan_tests PRIVATE autoshaper::host GTest::gtest GTest::gtest_main)
target_compile_definitions(demo_vcan_tests PRIVATE ${_fake_defs})
if(TARGET autoshaper_plugin)
  target_compile_definitions(demo_vcan_tests PRIVATE AUTOSHAPER_REAL_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
  add_dependencies(demo_vcan_tests autoshaper_plugin)
endif()
autoshaper_defaults(demo_vcan_tests)
if(COMMAND autoshaper_vcan_test)
  autoshaper_vcan_test(demo_vcan_tests)
endif()
add_dependencies(demo_vcan_tests fake_plugin_passthrough)
if(COMMAND autoshaper_vcan_command AND TARGET autoshaper_plugin)
  autoshaper_vcan_command(${CMAKE_CURRENT_SOURCE_DIR}/host_vcan_smoke "'$<TARGET_FILE:autoshaper>'"
                          "'$<TARGET_FILE:autoshaper_plugin>'")
endif()

# Fault campaign (issue 5): an encoder that wraps, with the real plugin.
if(TARGET autoshaper_plugin)
  autoshaper_test(host_encoder_wrap_tests
    SOURCES encoder_wrap_test.cpp
    LIBS autoshaper::host
    LABELS faults)
  target_compile_definitions(host_encoder_wrap_tests PRIVATE
    AUTOSHAPER_REAL_PLUGIN="$<TARGET_FILE:autoshaper_plugin>")
  add_dependencies(host_encoder_wrap_tests autoshaper_plugin)
endif()
