# libFuzzer targets (clang only: configure with CXX=clang++ -DAUTOSHAPER_FUZZ=ON; scripts/fuzz).
# Each runs for a bounded time in CI from its checked-in seed corpus (tests/fuzz/corpus/).
foreach(target candump csv config)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(fuzz_candump PRIVATE autoshaper::can_io)
target_link_libraries(fuzz_csv PRIVATE autoshaper::identification)
target_link_libraries(fuzz_config PRIVATE autoshaper::plugin_core)
