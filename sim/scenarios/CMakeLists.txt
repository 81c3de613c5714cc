autoshaper_module(scenarios
  SOURCES
    src/servo_axis.cpp
    src/servo_plant.cpp
    src/scenario.cpp
    src/truth.cpp
    src/library.cpp
  DEPS autoshaper::sim autoshaper::can_io Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
