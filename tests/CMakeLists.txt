include(GoogleTest)
# autoshaper_vcan_test() for the modules' SocketCAN tests; defined before the modules are added.
include(${CMAKE_CURRENT_SOURCE_DIR}/vcan/VcanTest.cmake)

# autoshaper_test(name SOURCES ... LIBS ... [LABELS ...]): one GoogleTest binary whose
# tests are registered with ctest one by one.
function(autoshaper_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  autoshaper_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}")
endfunction()

add_subdirectory(support)

foreach(module shaping identification can_io sim plugin host tools reliability vcan)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
