autoshaper_test(can_io_cia402_tests
  SOURCES
    canopen_codec_test.cpp
    pdo_test.cpp
    sdo_client_test.cpp
    cia402_drive_test.cpp
    cia402_master_test.cpp
    cia402_channel_test.cpp
  LIBS autoshaper::can_io
  LABELS can_io)
autoshaper_test(can_io_cia402_alloc_tests
  SOURCES
    cia402_alloc_test.cpp
  LIBS autoshaper::can_io
  LABELS can_io)
