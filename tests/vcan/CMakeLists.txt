# The vcan tests' own check (tests/vcan/VcanTest.cmake has the machinery, docs/vcan-vm.md the
# story): a GoogleTest binary using raw SocketCAN only, run in the VM with the smoke script.
autoshaper_vcan_test(vcan_smoke_tests SOURCES vcan_smoke_test.cpp)
