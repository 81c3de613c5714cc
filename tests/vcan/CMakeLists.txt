# The vcan tests' own check (tests/vcan/VcanTest.cmake has the machinery, docs/vcan-vm.md the
# story): a GoogleTest binary using raw SocketCAN only, run in the VM with the smoke script.
autoshaper_vcan_test(vcan_smoke_tests SOURCES vcan_smoke_test.cpp)

# Fault cases of the reference host on a real SocketCAN bus (docs/host.md, "Faults"): a drive
# whose heartbeat stops (SIGSTOP/SIGCONT), EMCY from an independent peer, netem loss /
# duplication / reordering, a flooding peer; and (vendor-eds, issue 12) the bring-up of drives
# from their EDS: one with the CiA 402 default mapping, 150 ms SDO answers and 800 ms to enable,
# and the plain virtual axis. Each script states what must happen and checks it.
# (netem and flood were left out until a script bug was found: wait_for piped into grep -q
# under pipefail and never matched a long candump log; see docs/vcan-vm.md.)
if(TARGET autoshaper AND TARGET autoshaper_plugin)
  foreach(case heartbeat-stop emcy netem flood late-bus vendor-eds every-stage)
    autoshaper_vcan_command(${CMAKE_CURRENT_SOURCE_DIR}/host-faults/${case} "'$<TARGET_FILE:autoshaper>'"
                            "'$<TARGET_FILE:autoshaper_plugin>'")
  endforeach()
endif()
