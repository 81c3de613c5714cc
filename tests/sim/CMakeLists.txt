autoshaper_test(sim_tests
  SOURCES
    plant_test.cpp
    profile_test.cpp
    drift_test.cpp
  LIBS autoshaper::sim
  LABELS sim)
autoshaper_test(scenarios_tests
  SOURCES
    scenarios_test.cpp
    servo_plant_test.cpp
  LIBS autoshaper::scenarios autoshaper::can_io
  LABELS sim)
