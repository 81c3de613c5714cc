autoshaper_test(shaping_tests
  SOURCES
    shaper_test.cpp
    numerical_design_test.cpp
  LIBS autoshaper::shaping
  LABELS shaping)
