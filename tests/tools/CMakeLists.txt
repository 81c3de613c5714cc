# The autoshaper command as a user runs it: exit codes and messages.
set(EXPECT ${CMAKE_CURRENT_SOURCE_DIR}/expect)

# autoshaper_cli_test(name CODE REGEX ARGS...)
function(autoshaper_cli_test name code regex)
  add_test(NAME cli.${name} COMMAND ${EXPECT} ${code} ${regex} -- $<TARGET_FILE:autoshaper> ${ARGN})
  set_tests_properties(cli.${name} PROPERTIES LABELS tools)
endfunction()

autoshaper_cli_test(design_paper_example 0 "0\\.510310 +0\\.451924"
  design --shaper zvd --frequency-hz 1 --damping 0.2)
autoshaper_cli_test(design_json_keys 0 "\"duration_s\": 1\\.0206"
  design --shaper zvd --frequency-hz 1 --damping 0.2 --json)
autoshaper_cli_test(design_discretized 0 "\"sample_period_s\": 0\\.001"
  design --shaper zvd --frequency-hz 73 --damping 0.05 --sample-period-s 0.001 --json)
autoshaper_cli_test(design_negative_frequency 2 "^autoshaper design: --frequency-hz must be finite and > 0, got -1$"
  design --frequency-hz -1 --damping 0.1)
autoshaper_cli_test(design_nan_frequency 2 "--frequency-hz must be finite and > 0, got nan"
  design --frequency-hz nan --damping 0.1)
autoshaper_cli_test(design_text_frequency 2 "Could not convert: --frequency-hz = abc"
  design --frequency-hz abc --damping 0.1)
autoshaper_cli_test(design_damping_one 2 "--damping must be in \\[0, 1\\), got 1"
  design --frequency-hz 5 --damping 1)
autoshaper_cli_test(design_numeric_paper 0 "0\\.5103[0-9]* +0\\.4519"
  design --numeric --constraints zero-vibration-derivatives:1,0.2,1)
autoshaper_cli_test(design_numeric_two_modes 0 "\"converged\": true"
  design --numeric --constraints zero-derivatives:4,0.02,1 --constraints zero-derivatives:11,0.05,1 --json)
autoshaper_cli_test(design_numeric_bad_block 2 "--constraints 'zero-derivatives:4,x,1': 'x' is not a finite number"
  design --numeric --constraints zero-derivatives:4,x,1)
autoshaper_cli_test(design_numeric_unknown_block 2 "expected zero-derivatives"
  design --numeric --constraints wiggle:4,0.1)
autoshaper_cli_test(design_missing_damping 2 "--damping is required"
  design --frequency-hz 5)
autoshaper_cli_test(design_unknown_shaper 2 "unknown shaper 'zvx'"
  design --shaper zvx --frequency-hz 5 --damping 0.1)
autoshaper_cli_test(design_bad_period 2 "--sample-period-s must be finite and > 0, got 0"
  design --frequency-hz 5 --damping 0.1 --sample-period-s 0)
autoshaper_cli_test(design_unknown_flag 2 "--frobnicate"
  design --frequency-hz 5 --damping 0.1 --frobnicate)
autoshaper_cli_test(no_command 2 "subcommand")
autoshaper_cli_test(help 0 "sensitivity" --help)
autoshaper_cli_test(sensitivity_table 0 "zvd +3 +1\\.02062"
  sensitivity --frequency-hz 1 --damping 0.2)
autoshaper_cli_test(sensitivity_bad_ratio 2 "--to-ratio \\(0\\.5\\) must be above --from-ratio \\(1\\)"
  sensitivity --frequency-hz 1 --damping 0.2 --from-ratio 1 --to-ratio 0.5)
autoshaper_cli_test(sensitivity_bad_plot_name 2 "must end in \\.png or \\.svg"
  sensitivity --frequency-hz 1 --damping 0.2 --plot ${CMAKE_CURRENT_BINARY_DIR}/x.jpg)
autoshaper_cli_test(sensitivity_plot 0 "plot written"
  sensitivity --shaper zv,zvd,ei --frequency-hz 1 --damping 0.2 --plot ${CMAKE_CURRENT_BINARY_DIR}/fig1.png)
autoshaper_cli_test(sensitivity_csv_unwritable 2 "--csv: cannot write"
  sensitivity --frequency-hz 1 --damping 0.2 --csv /nonexistent/dir/x.csv)

add_executable(identify_cli_tests identify_cli_test.cpp)
target_link_libraries(identify_cli_tests PRIVATE GTest::gtest GTest::gtest_main fmt::fmt nlohmann_json::nlohmann_json
  autoshaper::tools_support)
target_compile_definitions(identify_cli_tests PRIVATE AUTOSHAPER_BINARY="$<TARGET_FILE:autoshaper>")
add_dependencies(identify_cli_tests autoshaper)
gtest_discover_tests(identify_cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tools)

# host, virtual-axis, demo: refusals that need no CAN interface, and the demo's JSON.
set(HOST_DATA ${PROJECT_SOURCE_DIR}/tests/host/data)
autoshaper_cli_test(host_corrupt_config 2 "autoshaper host: '.*corrupt_config.json': config: not valid JSON"
  host --iface vcan0 --config ${HOST_DATA}/corrupt_config.json --plugin /nonexistent.so)
autoshaper_cli_test(host_missing_plugin 2 "autoshaper host: cannot load plugin '/nonexistent/plugin.so'"
  host --iface vcan0 --config ${HOST_DATA}/one_axis.json --plugin /nonexistent/plugin.so)
autoshaper_cli_test(host_abi_mismatch 2 "ABI mismatch: it refused ABI major 1"
  host --iface vcan0 --config ${HOST_DATA}/one_axis.json --plugin $<TARGET_FILE:fake_plugin_wrong_abi>)
autoshaper_cli_test(virtual_axis_bad_mode 2 "--mode '4,x': 'x' is not a number"
  virtual-axis --iface vcan0 --mode 4,x)
autoshaper_cli_test(virtual_axis_bad_drift 2 "drift '-30%@later': time 'later' is not a number"
  virtual-axis --iface vcan0 --mode 4,0.02 --drift=-30%@later)
autoshaper_cli_test(demo_abi_mismatch 2 "ABI mismatch"
  demo --moves 1 --plugin $<TARGET_FILE:fake_plugin_wrong_abi>)
if(TARGET autoshaper_plugin)
  autoshaper_cli_test(demo_json 0 "\"payload_change_move\": 2"
    demo --moves 3 --payload-move 2 --json)
endif()

# identify on a log cut mid-line (the gtest IdentifyCommand.ATruncatedLastLine... covers every
# cut with a result): strict names the line, lenient warns for it and goes on.
set(TOOLS_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)
autoshaper_cli_test(identify_truncated_timestamp_strict 2 "truncated_in_timestamp.log: line 4: .*timestamp"
  identify ${TOOLS_DATA}/truncated_in_timestamp.log --strict)
autoshaper_cli_test(identify_truncated_timestamp_lenient 3 "^  line 4: .*timestamp"
  identify ${TOOLS_DATA}/truncated_in_timestamp.log)
autoshaper_cli_test(identify_truncated_data_strict 2 "truncated_in_data.log: line 5: frame 201 has 3 data bytes, the mapping needs 6"
  identify ${TOOLS_DATA}/truncated_in_data.log --strict)
autoshaper_cli_test(identify_truncated_data_lenient 3 "1 frames of the wrong length \\(first at line 5\\)"
  identify ${TOOLS_DATA}/truncated_in_data.log)

# scenario: the realistic scenario library's logs (docs/scenarios.md).
autoshaper_cli_test(scenario_list 0 "everything-together +4 axes"
  scenario --list)
autoshaper_cli_test(scenario_unknown 2 "^autoshaper scenario: unknown scenario 'nope'. known: clean-baseline, "
  scenario nope --out ${CMAKE_CURRENT_BINARY_DIR}/nope.log)
autoshaper_cli_test(scenario_no_out 2 "^autoshaper scenario: --out FILE.log is required$"
  scenario clean-baseline)
autoshaper_cli_test(scenario_no_name 2 "give a scenario NAME"
  scenario --out ${CMAKE_CURRENT_BINARY_DIR}/x.log)
autoshaper_cli_test(scenario_bad_seed 2 "--seed"
  scenario clean-baseline --seed abc --out ${CMAKE_CURRENT_BINARY_DIR}/x.log)
autoshaper_cli_test(scenario_unwritable 2 "--out: cannot write '/nonexistent/dir/x.log'"
  scenario clean-baseline --out /nonexistent/dir/x.log)
autoshaper_cli_test(scenario_writes 0 "clean-baseline \\(seed 4\\): 24\\.5 s, 24502 SYNC cycles, 98008 lines written"
  scenario clean-baseline --seed 4 --out ${CMAKE_CURRENT_BINARY_DIR}/clean4.log
  --truth-json ${CMAKE_CURRENT_BINARY_DIR}/clean4.json)
autoshaper_cli_test(scenario_negative_seed 2 "--seed"
  scenario clean-baseline --seed -3 --out ${CMAKE_CURRENT_BINARY_DIR}/x.log)
# Backlash: refused, and the refusal names the cause (the loud part is a linear mode, the
# whole decay is not), not "residuals are not white" (issue 11, 22 Dec 2026).
autoshaper_cli_test(scenario_backlash_log 0 "backlash-10um \\(seed 1\\)"
  scenario backlash-10um --seed 1 --out ${CMAKE_CURRENT_BINARY_DIR}/backlash1.log)
set_tests_properties(cli.scenario_backlash_log PROPERTIES FIXTURES_SETUP backlash_log)
autoshaper_cli_test(identify_backlash_names_the_cause 3
  "no window holds a confident mode \\(10 windows: ([0-9]+ low_confidence, )?[1-9][0-9]* nonlinear\\).*the ringing changes as it fades \\(backlash"
  identify ${CMAKE_CURRENT_BINARY_DIR}/backlash1.log)
set_tests_properties(cli.identify_backlash_names_the_cause PROPERTIES FIXTURES_REQUIRED backlash_log)

# Issue 15 row 11: design and sensitivity inputs that overflowed, or passed with a useless shaper.
autoshaper_cli_test(design_tiny_frequency 2 "--sample-period-s \\(0\\.001 s\\) must be shorter than half the period"
  design --frequency-hz 1e6 --damping 0.1 --sample-period-s 0.001)
autoshaper_cli_test(design_overflowing_span 2 "samples of 1e-300 s: more than"
  design --frequency-hz 1 --damping 0.1 --sample-period-s 1e-300)
autoshaper_cli_test(design_tiny_frequency_span 2 "samples of 0\\.001 s: more than"
  design --frequency-hz 1e-300 --damping 0.1 --sample-period-s 0.001)
autoshaper_cli_test(design_comma_shaper 2 "unknown shaper ','"
  design --shaper , --damping 0.1)
autoshaper_cli_test(sensitivity_wide_band 2 "--to-ratio must be at most 100"
  sensitivity --frequency-hz 1 --damping 0.2 --to-ratio 1e6)
autoshaper_cli_test(sensitivity_long_period 2 "must be shorter than half the period of the 1 Hz mode"
  sensitivity --frequency-hz 1 --damping 0.2 --sample-period-s 0.7)

# Issue 15 row 12: values past an int or a double (UB casts, bare nlohmann messages).
autoshaper_cli_test(virtual_axis_huge_drift_move 2 "drift '\\+5%@move3e9': move must be a whole number in 1\\.\\.1000000000, got 3000000000"
  virtual-axis --iface vcan0 --mode 4,0.02 --drift=+5%@move3e9)
autoshaper_cli_test(demo_huge_payload_change 2 "--payload-change must be in \\[-90, 300\\] %, got 100000"
  demo --moves 3 --payload-change 1e5)
autoshaper_cli_test(host_huge_number 2 "huge_number_config\\.json': config: not valid JSON: .*number overflow"
  host --iface vcan0 --config ${TOOLS_DATA}/huge_number_config.json --plugin /nonexistent.so)
autoshaper_cli_test(host_huge_node_id 2 "axes\\[0\\]\\.node_id: must be in \\[1, 127\\], got 18446744073709551615"
  host --iface vcan0 --config ${TOOLS_DATA}/huge_node_config.json --plugin /nonexistent.so)

# Issue 12: virtual-axis as a drive that is not the host's own. The drive line is printed
# before the interface is opened, so a missing interface (exit 1) still shows what the flags
# made of the drive.
autoshaper_cli_test(virtual_axis_variant_flags 1
  "drive: node 5, PDO defaults CiA 402 \\(RPDO1 = controlword, TPDO1 = statusword\\), SDO answers after 150 ms, operation enabled 800 ms after enable operation, 0x60C2 absent, 0x60F4 not mappable, 0x1016 present, vendor-ID 0x00001234, product code 0x00000011"
  virtual-axis --iface nosuchcan0 --node 5 --mode 4,0.02 --pdo-defaults cia402 --sdo-latency-ms 150
  --enable-delay-ms 800 --no-60c2 --no-60f4-mapping --vendor-id 0x1234 --product-code 17)
autoshaper_cli_test(virtual_axis_default_drive 1
  "drive: node 1, PDO defaults host layout .*SDO answers after 0 ms, operation enabled 0 ms after enable operation, 0x60C2 present, 0x60F4 mappable, 0x1016 present"
  virtual-axis --iface nosuchcan0 --mode 4,0.02)
autoshaper_cli_test(virtual_axis_no_heartbeat_consumer 1 "0x1016 absent"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --no-1016)
autoshaper_cli_test(virtual_axis_negative_sdo_latency 2
  "^autoshaper virtual-axis: --sdo-latency-ms must be in \\[0, 10000\\] ms, got -5$"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --sdo-latency-ms=-5)
autoshaper_cli_test(virtual_axis_huge_sdo_latency 2 "--sdo-latency-ms must be in \\[0, 10000\\] ms, got 20000"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --sdo-latency-ms 20000)
autoshaper_cli_test(virtual_axis_nan_enable_delay 2 "--enable-delay-ms must be in \\[0, 60000\\] ms, got nan"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --enable-delay-ms nan)
autoshaper_cli_test(virtual_axis_text_enable_delay 2 "Could not convert: --enable-delay-ms = slow"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --enable-delay-ms slow)
autoshaper_cli_test(virtual_axis_unknown_pdo_defaults 2 "--pdo-defaults must be 'host' or 'cia402', got 'ds402'"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --pdo-defaults ds402)
autoshaper_cli_test(virtual_axis_wide_vendor_id 2
  "--vendor-id must be an UNSIGNED32 \\(0\\.\\.4294967295, or 0x hexadecimal\\), got '0x100000000'"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --vendor-id 0x100000000)
autoshaper_cli_test(virtual_axis_text_product_code 2 "--product-code must be an UNSIGNED32 .*got '17x'"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --product-code 17x)
autoshaper_cli_test(virtual_axis_negative_product_code 2 "--product-code must be an UNSIGNED32 .*got '-1'"
  virtual-axis --iface nosuchcan0 --mode 4,0.02 --product-code=-1)
