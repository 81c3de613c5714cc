autoshaper_test(shaping_tests
  SOURCES
    shaper_test.cpp
    design_test.cpp
    discretization_test.cpp
    robust_design_test.cpp
    shortest_design_test.cpp
    design_table_test.cpp
    numerical_design_test.cpp
    grid_design_test.cpp
  LIBS autoshaper::shaping
  LABELS shaping)

# Real-time path tests: a binary of their own, with a counting operator new.
autoshaper_test(shaping_rt_tests
  SOURCES
    streaming_test.cpp
  LIBS autoshaper::shaping autoshaper::test_allocation_counter
  LABELS shaping)
