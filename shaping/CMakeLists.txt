autoshaper_module(shaping
  SOURCES
    src/shaper.cpp
    src/sensitivity.cpp
    src/designs.cpp
    src/discretization.cpp
    src/streaming.cpp
  DEPS Eigen3::Eigen fmt::fmt)
