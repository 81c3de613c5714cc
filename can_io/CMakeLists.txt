autoshaper_module(can_io
  SOURCES
    src/canopen.cpp
    src/cia402.cpp
    src/cia402_channel.cpp
    src/cia402_drive.cpp
    src/cia402_master.cpp
    src/pdo.cpp
    src/sdo_client.cpp
  DEPS fmt::fmt)
