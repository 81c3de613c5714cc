# The fuzz targets (targets.txt: name and library). Two builds of each:
#  - AUTOSHAPER_FUZZ=ON (clang, scripts/fuzz): fuzz_<name>, a libFuzzer executable;
#  - otherwise (the test suite): fuzz_replay_<name>, the same LLVMFuzzerTestOneInput with a
#    main that runs every file of corpus/<name>/ and regressions/<name>/ (ctest label fuzz).
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/targets.txt lines REGEX "^[a-z]")
foreach(line IN LISTS lines)
  string(REPLACE " " ";" fields "${line}")
  list(GET fields 0 target)
  list(GET fields 1 library)
  if(AUTOSHAPER_FUZZ)
    add_executable(fuzz_${target} fuzz_${target}.cpp)
    target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${target} PRIVATE ${library})
    list(APPEND fuzz_targets fuzz_${target})
  else()
    add_executable(fuzz_replay_${target} fuzz_${target}.cpp replay_main.cpp)
    target_link_libraries(fuzz_replay_${target} PRIVATE ${library})
    autoshaper_defaults(fuzz_replay_${target})
    add_test(NAME fuzz.replay.${target}
             COMMAND fuzz_replay_${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target}
                     ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${target})
    set_tests_properties(fuzz.replay.${target} PROPERTIES LABELS fuzz)
  endif()
endforeach()
if(AUTOSHAPER_FUZZ)
  add_custom_target(fuzz_all DEPENDS ${fuzz_targets})
endif()
