include(GoogleTest)
# autoshaper_vcan_test() for the modules' SocketCAN tests; defined before the modules are added.
include(${CMAKE_CURRENT_SOURCE_DIR}/vcan/VcanTest.cmake)

# autoshaper_test(name SOURCES ... LIBS ... [LABELS ...] [CONCURRENCY filter]): one GoogleTest
# binary whose tests are registered with ctest one by one. CONCURRENCY is a GoogleTest filter
# (e.g. "Suite.*:Other.Test") of the tests that run threads against each other: they get the
# extra label `concurrency` and run under ThreadSanitizer (scripts/build tsan, scripts/test).
function(autoshaper_test name)
  cmake_parse_arguments(ARG "" "CONCURRENCY" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  autoshaper_defaults(${name})
  # gtest_discover_tests flattens a list given in PROPERTIES (LABELS "a;b" would set only "a"),
  # so the labels are set by ctest itself, after the discovered tests are included (their names
  # are in the TEST_LIST variables).
  set(labels_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
  if(ARG_CONCURRENCY)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${ARG_CONCURRENCY}"
                         TEST_LIST ${name}_other)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "${ARG_CONCURRENCY}"
                         TEST_LIST ${name}_concurrency)
    file(WRITE ${labels_file}
         "if(${name}_other)\n"
         "  set_tests_properties(\${${name}_other} PROPERTIES LABELS \"${ARG_LABELS}\")\n"
         "endif()\n"
         "if(${name}_concurrency)\n"
         "  set_tests_properties(\${${name}_concurrency} PROPERTIES LABELS \"${ARG_LABELS};concurrency\")\n"
         "endif()\n")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_LIST ${name}_tests)
    file(WRITE ${labels_file}
         "if(${name}_tests)\n"
         "  set_tests_properties(\${${name}_tests} PROPERTIES LABELS \"${ARG_LABELS}\")\n"
         "endif()\n")
  endif()
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${labels_file})
endfunction()

add_subdirectory(support)

foreach(module shaping identification can_io sim plugin host tools reliability vcan fuzz linuxcnc)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
