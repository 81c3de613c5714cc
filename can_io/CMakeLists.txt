autoshaper_module(can_io
  SOURCES
    src/bus_error.cpp
    src/candump.cpp
    src/channel.cpp
    src/channel_poller.cpp
    src/errors.cpp
    src/frame.cpp
    src/in_process_bus.cpp
    src/socketcan_channel.cpp
    src/transmit_queue.cpp
  DEPS fmt::fmt Threads::Threads)
