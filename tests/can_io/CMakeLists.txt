autoshaper_test(can_io_tests
  SOURCES
    alloc_counter.cpp
    candump_test.cpp
    channel_poller_test.cpp
    frame_test.cpp
    in_process_bus_test.cpp
    transmit_queue_test.cpp
  LIBS autoshaper::can_io
  LABELS can_io)
