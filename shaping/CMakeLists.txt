autoshaper_module(shaping
  SOURCES
    src/shaper.cpp
  DEPS Eigen3::Eigen fmt::fmt)
