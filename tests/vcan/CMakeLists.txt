# The vcan tests' own check (tests/vcan/VcanTest.cmake has the machinery, docs/vcan-vm.md the
# story): a GoogleTest binary using raw SocketCAN only, run in the VM with the smoke script.
autoshaper_vcan_test(vcan_smoke_tests SOURCES vcan_smoke_test.cpp)

# Fault cases of the reference host on a real SocketCAN bus (docs/host.md, "Faults"): a drive
# whose heartbeat stops (SIGSTOP/SIGCONT), EMCY from an independent peer, netem loss /
# duplication / reordering, a flooding peer. Each script states what must happen and checks it.
# Registered: heartbeat-stop and emcy (passed in every run since the host fixes). Not yet:
# netem (1 of 3 runs lost the heartbeat at 1 % loss) and flood (4 of 5 runs lost the heartbeat
# before the flood arrived): on this loaded machine the guest starves the drive for over 1.5 s.
# See docs/vcan-vm.md; run them by hand with tests/vcan/run-in-vm.
if(TARGET autoshaper AND TARGET autoshaper_plugin)
  foreach(case heartbeat-stop emcy)
    autoshaper_vcan_command(${CMAKE_CURRENT_SOURCE_DIR}/host-faults/${case} "'$<TARGET_FILE:autoshaper>'"
                            "'$<TARGET_FILE:autoshaper_plugin>'")
  endforeach()
endif()
