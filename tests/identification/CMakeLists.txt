autoshaper_test(identification_tests
  SOURCES
    synth.cpp
    pencil_test.cpp
    segmentation_test.cpp
    identify_test.cpp
    crlb_test.cpp
    tracker_test.cpp
    csv_reader_test.cpp
    baselines_test.cpp
    nonlinear_test.cpp
    noise_model_test.cpp
  LIBS autoshaper::identification
  LABELS identification)

autoshaper_test(nonlinear_adversarial_tests
  SOURCES
    synth.cpp
    nonlinear_adversarial_test.cpp
  LIBS autoshaper::identification autoshaper::shaping autoshaper::plugin_core
  LABELS identification)
