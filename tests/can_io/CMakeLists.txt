autoshaper_test(can_io_tests
  SOURCES
    candump_test.cpp
    channel_poller_test.cpp
    frame_test.cpp
    in_process_bus_test.cpp
    options_test.cpp
    sample_clock_test.cpp
    transmit_queue_test.cpp
  LIBS autoshaper::can_io autoshaper::test_allocation_counter
  LABELS can_io
  CONCURRENCY "InProcessBusThreads.*:ChannelPoller.WakesUpWhenAnotherThreadSends")

# Real SocketCAN tests: they need vcan0/vcan1 and can-utils, so they run in a VM through
# autoshaper_vcan_test() (tests/vcan) and are not registered with ctest here.
add_executable(can_io_socketcan_tests socketcan_test.cpp)
target_link_libraries(can_io_socketcan_tests PRIVATE autoshaper::can_io autoshaper::test_allocation_counter
  GTest::gtest)
autoshaper_defaults(can_io_socketcan_tests)
if(COMMAND autoshaper_vcan_test)
  autoshaper_vcan_test(can_io_socketcan_tests)
endif()

autoshaper_test(can_io_cia402_tests
  SOURCES
    canopen_codec_test.cpp
    pdo_test.cpp
    sdo_client_test.cpp
    cia402_drive_test.cpp
    cia402_master_test.cpp
    cia402_channel_test.cpp
    eds_test.cpp
  LIBS autoshaper::can_io
  LABELS can_io)
target_compile_definitions(can_io_cia402_tests PRIVATE
  AUTOSHAPER_VIRTUAL_AXIS_EDS="${PROJECT_SOURCE_DIR}/tools/host/data/autoshaper-virtual-axis.eds"
  AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS="${PROJECT_SOURCE_DIR}/tests/host/data/cia402-default-drive.eds")
autoshaper_test(can_io_cia402_alloc_tests
  SOURCES
    cia402_alloc_test.cpp
  LIBS autoshaper::can_io autoshaper::test_allocation_counter
  LABELS can_io)
